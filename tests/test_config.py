"""Parts chosen by name, and every setting takes effect or is refused (issue 18).

* A part registered from this file alone (a toy cost term with its settings) is found by name,
  shows its keys in ``config show`` and changes the association: no edit to the loop, the
  builders or the command line.
* The keys the issue found silently ignored are now read (their change changes the output) or
  refused with the part that would read them.
* ``tests/test_every_key.py`` goes over every key of every named config.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import cli, registry
from mot_jax import kitti_runner as kr
from mot_jax.config import (NAMED_CONFIGS, active_keys, build_tracker, config_lines,
                            load_config, non_default_keys, stage_summary)
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError


# ------------------------------------------------------------------ a part from a test file
@dataclasses.dataclass(frozen=True)
class _CentreSettings:
  scale: float = 100.0  # pixels at which the distance reaches 1
  gate: float = 0.5  # admit pairs closer than gate * scale


def _centre_term(settings: _CentreSettings, ctx) -> CostTerm:
  def fn(params, inputs):
    del params
    d = inputs.pred[:, None, :2] - inputs.dets.boxes[None, :, :2]
    return jnp.sqrt(jnp.sum(d * d, axis=-1)) / settings.scale

  return CostTerm("toy_centre", None, fn, accept=1.0, gate=settings.gate, strict=True)


@pytest.fixture(scope="module")
def toy_part():
  spec = registry.register(registry.PartSpec(
      kind="cost", name="toy_centre", build=_centre_term, settings=_CentreSettings,
      geometries=("box2d",), doc="centre distance in units of toy_centre.scale"))
  yield spec
  registry._REGISTRY.pop(("cost", "toy_centre"))


def _walk(n=12, jump=6):
  """One box walking right; at frame ``jump`` it moves 45 px: IoU 0 with the prediction,
  45 px from it."""
  xs = 50.0 + 5.0 * np.arange(n) + np.where(np.arange(n) >= jump, 45.0, 0.0)
  return [(np.array([[x, 100.0, 30.0, 60.0]]), np.array([0.9])) for x in xs]


def test_a_part_registered_from_a_test_file_plugs_in(toy_part):
  # n_init=1 confirms at birth, so the cascade sees every track and the tentative-only
  # stage 'iou' is unread (and refused if set)
  over = ["tracker.n_init=1", "stages.cascade.cost=toy_centre",
          "stages.cascade.gates=toy_centre"]
  cfg = load_config("kalman", over)
  lines = config_lines(cfg)
  assert "toy_centre.scale=100.0" in lines and "toy_centre.gate=0.5" in lines
  assert not any(k.startswith("iou.") for k in lines)  # no stage reads the IoU term any more
  ids = lambda c: np.unique(build_tracker(c).run(_walk(), (640, 480)).ids)
  assert len(ids(load_config("kalman", ["tracker.n_init=1"]))) == 2  # IoU loses the jump
  assert len(ids(cfg)) == 1  # the centre distance (45 px < 50) keeps it
  assert len(ids(load_config("kalman", over + ["toy_centre.gate=0.3"]))) == 2
  with pytest.raises(ConfigError, match="toy_centre.gate is read by the cost part 'toy_centre'"):
    load_config("kalman", ["toy_centre.gate=0.3"])


# ------------------------------------------------------------------ refused keys
@pytest.mark.parametrize("config, override, message", [
    ("kalman", "siamese.gallery_size=4", "read by the cost part 'siamese'"),
    ("kalman", "mobilenet.stripes=2", "read by the cost part 'mobilenet'"),
    ("kalman_appearance", "mobilenet.crop_height=64", "read by the cost part 'mobilenet'"),
    ("kalman_mobilenet", "siamese.rate=2.0", "read by the cost part 'siamese'"),
    ("kalman_mobilenet", "mobilenet.occluders=detections+coasting",
     "only read with mobilenet.update_mode='occlusion'"),
    ("kalman_appearance", "siamese.fixed_gamma=0.3", "only read with siamese.update_mode='fixed'"),
    ("kalman", "mahalanobis.gate=5.0", "read by the cost part 'mahalanobis'"),
    ("kalman", "tracker.gating_constant=1e4", "only with tracker.matching='max_matches'"),
    ("kalman", "tracker.low_score_threshold=0.2", "stages with detections 'low' or 'all'"),
    ("kalman", "fused.det_noise=0.1", "read by the output part 'fused'"),
    ("kalman", "iou3d.gate=0.5", "read by the cost part 'iou3d'"),
    ("kalman", "kalman3d.process_var=2.0", "read by the motion part 'kalman3d'"),
    ("kalman", "lstm.weights=x", "read by the motion part 'lstm'"),
    ("kalman3d", "kalman.std_aspect=0.1", "read by the motion part 'kalman'"),
    ("kalman3d", "iou.gate=0.5", "read by the cost part 'iou'"),
    ("kalman3d", "stages.main.cost=siamese", "works with geometry box2d"),
    ("bev_lstm", "output=posterior", "has none"),
    ("kalman", "stages.cascade.cost=iou3d", "works with geometry box3d"),
])
def test_keys_no_chosen_part_reads_are_refused(config, override, message):
  with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
    cfg = load_config(config, [override])
    # 3D configs carry per_class settings: built as track3d builds them, one tracker per class
    # (build_tracker refuses per_class)
    kr.build_class_trackers(cfg) if cfg.geometry == "box3d" else build_tracker(cfg)


def test_keys_that_were_silently_ignored_now_take_effect(synthetic_seq):
  """The LSTM's own Kalman filter reads kalman.*; the 3D filter reads kalman3d.* (the stage keys:
  tests/test_every_key.py)."""
  from mot_jax.data import motchallenge as mc
  seq = mc.load_sequence(synthetic_seq)
  size = (seq.info.im_width, seq.info.im_height)

  def rows(name, *over):
    return build_tracker(load_config(name, list(over))).run(seq.iter_frames(), size).rows()

  base = rows("lstm")
  assert not np.array_equal(base, rows("lstm", "kalman.std_weight_position=0.5"))
  assert not np.array_equal(base, rows("lstm", "kalman.min_height=300"))


def test_kalman3d_filter_reads_its_settings():
  frames = [(np.array([[0.3 * k, 1.6, 20.0, 1.7, 0.6, 0.8, 0.0]]), np.array([0.9]),
             np.array([0])) for k in range(8)]

  def rows(*over):
    tracker = kr.build_class_trackers(load_config("kalman3d", list(over)), ("Car",))["Car"]
    return tracker.run(frames, image_size=(1242, 375)).rows()

  assert not np.array_equal(rows(), rows("kalman3d.measurement_var=10.0"))


@pytest.mark.parametrize("name", NAMED_CONFIGS)
def test_every_setting_a_named_config_makes_is_read(name):
  """A named config sets no part setting that its own parts do not read."""
  cfg = load_config(name)
  from mot_jax.config import _base
  unread = [k for k in non_default_keys(_base(name)) if k not in active_keys(cfg)]
  assert not unread, unread


def test_config_show_lists_the_keys_and_the_stages(capsys):
  assert cli.main(["config", "show", "kalman_deepsort"]) == 0
  out = capsys.readouterr().out
  assert "stages.cascade.gates=('mahalanobis',)" in out and "mahalanobis.gate=9.4877" in out
  assert "siamese." not in out and "tracker.gating_constant" not in out
  assert "# stages" in out and "cascade: confirmed tracks" in out
  summary = stage_summary(load_config("kalman"))
  assert summary[0].startswith("cascade: confirmed tracks x high-score detections, cost iou")
  assert summary[1].startswith("iou: tentative tracks x high-score detections, cost iou")


def test_unknown_key_lists_close_matches_not_every_key():
  with pytest.raises(ConfigError) as e:
    load_config("kalman", ["tracker.max_agee=3"])
  text = str(e.value)
  assert "did you mean 'tracker.max_age'" in text and "mot-jax config show kalman" in text
  assert len(text) < 400


def test_a_config_file_that_raises_is_one_line(tmp_path):
  p = tmp_path / "bad.py"
  p.write_text("import no_such_module_here\n")
  with pytest.raises(ConfigError, match=r"bad.py:1: importing the config raised "
                     r"ModuleNotFoundError"):
    load_config(str(p))
  q = tmp_path / "raises.py"
  q.write_text("def get_config():\n  raise RuntimeError('boom')\n")
  with pytest.raises(ConfigError, match=r"raises.py: get_config\(\) raised RuntimeError: boom"):
    load_config(str(q))
