"""Fast-tier checks that keep every mot_jax module exercised by a fast test (see
``--module-coverage`` in tests/conftest.py): modules whose own tests are all slow-marked."""

from __future__ import annotations

import pytest

from conftest import REPO


@pytest.mark.parametrize("name", sorted(p.stem for p in (REPO / "mot_jax" / "configs").glob("*.py")
                                        if p.stem != "__init__"))
def test_every_named_config_loads(name):
  """Each shipped config resolves (what `mot-jax config show NAME` prints), under its name."""
  from mot_jax.config import config_lines, load_config
  cfg = load_config(name)
  lines = config_lines(cfg)
  assert cfg.name == name and lines[0].startswith("geometry=") and len(lines) > 10


def test_train_bev_builds_its_model_config_from_windows():
  """The first step of the BEV training smoke run (tests/test_bev_model.py, slow): anchors and
  scales resolved from scene windows."""
  from test_bev_model import _synthetic_tracklets

  from mot_jax.data import tracklets3d
  from mot_jax.losses.bev import BEVLossConfig
  from mot_jax.motion import bev_lstm
  from mot_jax.training import train_bev
  windows = tracklets3d.make_scene_windows(_synthetic_tracklets(), window_len=5, stride=3)
  cfg = train_bev.BEVTrainConfig(
      model=bev_lstm.BEVLSTMConfig(hidden_size=8, head_hidden=4, num_anchors=3),
      loss=BEVLossConfig(num_classes=len(tracklets3d.CLASSES), pair_budget=4))
  model_cfg = train_bev.build_model_config(cfg, windows)
  assert model_cfg.resolved and len(model_cfg.anchor_table) == 3


def test_run_sweep_refuses_a_sequence_that_matches_nothing_before_any_work(tmp_path):
  """The sweep entry point (its cells run in tests/test_sweep.py, slow): a definition whose
  sequences match nothing is refused before a folder is made."""
  from mot_jax import sweep
  from mot_jax.errors import MotJaxError
  definition = sweep.Sweep(name="empty", kind="mot", sequences=("MOT17/train/nothing-*",),
                           entries=(sweep.Entry("kalman", config="kalman"),))
  with pytest.raises(MotJaxError, match="nothing-"):
    sweep.run_sweep(definition, tmp_path / "w", tmp_path / "o", data_root=tmp_path)
  assert not (tmp_path / "o").exists() and not (tmp_path / "w").exists()
