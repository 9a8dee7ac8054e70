"""Every key of every named config takes effect or is refused (issue 18).

For each named config, each key that ``mot-jax config show NAME`` lists is changed to another
valid value and the tracker built from the result runs a small scene (a synthetic 2D scene with
two classes and rendered frames; the first frames of a KITTI sequence in 3D). The change must
change the tracker's output, or be refused with a message that says which part would read the
key. The capacities (``tracker.capacity``, ``tracker.min_det_bucket``) are the exception, by
design: they must leave the output exactly as it was. An ablation row equal to its baseline
because a key did nothing is a wrong result; this test is what keeps it from happening.
"""

from __future__ import annotations

import dataclasses
import functools
import shutil

import jax
import numpy as np
import pytest

from mot_jax import kitti_runner as kr
from mot_jax import synthetic
from mot_jax.config import NAMED_CONFIGS, active_keys, build_tracker, class_config, load_config
from mot_jax.errors import ConfigError

NEUTRAL = ("tracker.capacity", "tracker.min_det_bucket")  # capacities grow by doubling
UNREAD = ("is read by", "is only read", "read only", "not read", "has none")
# Crowded and hard on purpose (fast walkers, jitter, misses, false positives), so that settings
# that only matter when tracks compete for detections show it in 50 frames.
SCENE = synthetic.SceneConfig(seed=6, num_frames=50, num_objects=18, width=480, height=270,
                              min_height=30.0, max_height=110.0, walk_speed=(1.0, 2.5),
                              crossing_fraction=0.8, initial_fraction=0.8, jitter_sigma=0.1,
                              miss_base=0.15, false_positives_per_frame=3.0)


@pytest.fixture(scope="module")
def scene2d():
  scene = synthetic.simulate(SCENE)
  images = list(synthetic.render_frames(scene))
  frames = []
  for k in range(1, SCENE.num_frames + 1):
    _, d = scene.frame_slice(k)
    classes = np.maximum(scene.det_gt_id[d], 0) % 2  # two classes for tracker.class_aware
    frames.append((scene.det_box[d], scene.det_score[d], classes, images[k - 1]))
  return frames


@pytest.fixture(scope="module")
def scene3d():
  """Per class, a crowded synthetic ground-plane scene (the 2D scene's walkers on a 24 m x
  13.5 m patch, 20 px to the metre, box footprints from the 2D boxes): KITTI's sequences have
  too few objects of a class in a few dozen frames for the matching rules to compete. Every
  third frame of each object its detection scores 0.4 of its score (below the 2-stage
  configs' 0.5): confirmed tracks then depend on the low-score stage, whose keys must act."""
  per_class = {}
  for c, name in enumerate(kr.CLASSES_3D):
    scene = synthetic.simulate(dataclasses.replace(SCENE, seed=(11, 13, 15)[c], num_frames=30,
                                                   num_objects=12))
    frames = []
    for k in range(1, 31):
      _, d = scene.frame_slice(k)
      b = scene.det_box[d] / 20.0
      n = len(b)
      box7 = np.column_stack([b[:, 0] + b[:, 2] / 2, np.full(n, 1.6), 5.0 + b[:, 1] + b[:, 3] / 2,
                              np.full(n, 1.6), b[:, 2], b[:, 3], np.zeros(n)])
      score, gt = scene.det_score[d].copy(), scene.det_gt_id[d]
      faint = (gt >= 0) & ((gt + k) % 3 == 0)
      score[faint] *= 0.4
      frames.append((box7, score, np.full(n, c)))
    per_class[name] = frames
  return per_class, (SCENE.width, SCENE.height)


@pytest.fixture(scope="module")
def other_weights(tmp_path_factory):
  """Valid weights files other than the defaults, for the ``*.weights`` keys."""
  from mot_jax.appearance import mobilenet, siamese
  from mot_jax.motion import bev_lstm, lstm
  out = tmp_path_factory.mktemp("weights")
  rng = np.random.default_rng(7)

  def other(params):  # the committed weights, each perturbed (no network init to compile)
    return jax.tree.map(lambda x: np.asarray(x) + 0.3 * rng.standard_normal(np.shape(x))
                        .astype(np.asarray(x).dtype), params)
  params, cfg = lstm.load_weights(lstm.DEFAULT_WEIGHTS)
  lstm.save_weights(out / "lstm", other(params), cfg)
  params, cfg = bev_lstm.load_weights(bev_lstm.DEFAULT_WEIGHTS)
  bev_lstm.save_weights(out / "bev_lstm", other(params), cfg)
  params, cfg = siamese.load_default()
  siamese.save_weights(out / "siamese", other(params), cfg)
  path = mobilenet.default_weights_path()
  mine = out / path.name
  if path.is_file():  # the first convolution negated: other features
    arrays = dict(np.load(path))
    first = sorted(k for k in arrays if arrays[k].ndim == 4)[0]
    arrays[first] = -arrays[first]
    np.savez(mine, **arrays)
  else:
    shutil.copy(path, mine)  # missing: the config is refused before this is read
  return {"lstm.weights": str(out / "lstm"), "bev_lstm.weights": str(out / "bev_lstm"),
          "siamese.weights": str(out / "siamese"), "mobilenet.weights": str(mine)}


def alternative(key: str, value, weights: dict):
  """Another valid value for ``key`` (whose current value is ``value``)."""
  field = key.rsplit(".", 1)[-1]
  table = {
      "geometry": {"box2d": "box3d", "box3d": "box2d"},
      "motion": {"kalman": "lstm", "lstm": "kalman", "kalman3d": "bev_lstm",
                 "bev_lstm": "kalman3d", "kalman_xyxy": "kalman"},
      "output": {"posterior": "detection", "detection": "fused", "fused": "posterior"},
      "matching": {"deepsort": "max_matches", "max_matches": "deepsort"},
      "matcher": {"cascade": "hungarian", "hungarian": "cascade", "greedy": "hungarian"},
      "detections": {"high": "all", "low": "high", "all": "high"},
      "tracks": {"confirmed": "all", "all": "confirmed", "tentative": "confirmed"},
      "update_mode": {"occlusion": "replace", "replace": "occlusion", "fixed": "occlusion"},
      "occluders": {"detections": "detections+coasting", "detections+coasting": "detections"},
      "crop_interpolation": {"area": "linear", "linear": "area"},
      "crop_window": {"pad": "clip", "clip": "pad"},
      # camera-motion compensation: either estimator must change the tracks (the scene's
      # camera is fixed, so what changes them is the estimate's noise)
      "cmc.method": {"none": ["detections", "frames"], "detections": "none", "frames": "none"},
  }
  if field == "matcher" and value == "hungarian":
    return ["cascade", "greedy"]
  if key in weights or field == "weights":
    return weights[key.split(".", 2)[-1] if key.startswith("per_class.") else key]
  if key in table:
    return table[key][value]
  if field in table:
    return table[field][value]
  if field == "cost":
    return {"iou": "mahalanobis", "mahalanobis": "iou", "siamese": "iou", "mobilenet": "iou",
            "iou3d": "giou3d", "giou3d": "iou3d", "centre3d": "giou3d"}[value]
  if field == "gates":
    return ()
  if isinstance(value, bool):
    return not value
  special = {
      "tracker.det_score_threshold": lambda v: 0.8 if v < 0.5 else 0.2,
      "tracker.max_age": lambda v: 2 if v > 2 else v + 4,
      "max_since_update": lambda v: 0 if v else 1,
      "max_cost": lambda v: 0.3,
      "min_height": lambda v: 300.0,
      "min_size": lambda v: 300.0,
      "iou.gate": lambda v: 0.3,
      "spread_scale": lambda v: 3.0,
      "mahalanobis.gate": lambda v: 1.0,
      "amplitude": lambda v: v * 4,
      "rate": lambda v: v * 0.25,
      "siamese.max_cost": lambda v: 0.05,
      "mobilenet.max_cost": lambda v: 0.1,
      "max_cosine_distance": lambda v: 0.05,
      "iou_weight": lambda v: 0.5 if v == 0 else 0.0,
      "gallery_size": lambda v: 1 if v > 1 else 4,
      "crop_height": lambda v: 64 if v > 64 else 128,
      "crop_width": lambda v: 32 if v > 32 else 64,
      "num_blocks": lambda v: 17,
      "stripes": lambda v: 2,
      "fixed_gamma": lambda v: 0.9,
      "confirm_score": lambda v: 0.5 if v is None else None,
      # the scenes' 25 fps read as a tenth of the counts (max_age 30 -> 3 frames), or as ten
      # times them (counts of 1, which cannot shrink: kalman3d's Car, max_age 1 -> 10)
      "reference_fps": lambda v: [250.0, 2.5] if v is None else None,
      "coast_score_decay": lambda v: 0.5 if v == 0 else 0.0,
      "low_score_threshold": lambda v: 0.3 if v < 0.3 else 0.0,
      # fewer frames reported while missed (more than max_age would report nothing more)
      "output_max_misses": lambda v: v - 1 if v > 0 else 1,
      "gate": lambda v: v * 0.5,
  }
  for name in (key, ".".join(key.split(".")[-2:]), field):
    if name in special:
      return special[name](value)
  if isinstance(value, int):
    return value + 2
  if isinstance(value, float):
    return value * 100.0 if value < 1 else value * 0.01
  raise AssertionError(f"no alternative value for {key}={value!r}")


def _frames_out(tracker, frames, size):
  """The tracker's output frame by frame (rounded rows), lazily: a comparison stops at the
  first frame that differs, so a key that takes effect costs a few frames, not the scene."""
  state = tracker.init(size, frame_rate=SCENE.frame_rate)  # (read by tracker.reference_fps)
  for f in frames:
    state, tracks = tracker.step(state, *f)
    yield np.round(tracks.rows(), 3)


def _run2d(cfg, frames):
  size = (SCENE.width, SCENE.height)
  if cfg.tracker.interpolate_max_gap:  # offline: the whole sequence, then frame by frame
    res = build_tracker(cfg).run(frames, size, frame_rate=SCENE.frame_rate)
    rows = np.column_stack([res.ids, res.boxes, res.scores])
    for k in range(1, len(frames) + 1):
      yield np.round(rows[res.frame == k], 3)
    return
  yield from _frames_out(build_tracker(cfg), frames, size)


def _run3d(cfg, scene, base=None):
  """The class trackers' outputs, one class after the other (later ones only if needed); a
  class whose tracker config equals ``base``'s (the config of that class, its output) gives
  ``base``'s output without running (a per_class key changes one class only)."""
  per_class, size = scene
  for c, f in per_class.items():
    one = class_config(cfg, c)
    if base is not None and base[c][0] == one:
      yield from base[c][1]
    else:
      # The overlap terms' full matrices: the same outputs as the pre-gated ones
      # (tests/test_boxes3d.py), half the compile time of each of these trackers.
      yield from _frames_out(kr.build_class_trackers(cfg, (c,), pregate=False)[c], f,
                             size)


def _same(base: list, got) -> bool:
  """Whether the lazily produced output ``got`` equals ``base`` (stops at the first change)."""
  n = 0
  for a, b in zip(base, got):
    if a.shape != b.shape or not np.array_equal(a, b):
      return False
    n += 1
  return n == len(base)


def _keys(cfg):
  """The config's keys, and per class in 3D the class configs' own keys as per_class.C.KEY."""
  keys = dict(active_keys(cfg))
  if cfg.per_class:
    for c in ("car", "pedestrian", "cyclist"):
      one = class_config(cfg, c)
      for k, v in active_keys(one).items():
        if active_keys(cfg).get(k, object()) != v or k in NEUTRAL:
          continue
        keys.setdefault(f"per_class.{c}.{k}", v)
  return keys


# Cheapest first. A key is tried on the first config that has it with its value: the configs
# share parts (kalman.* reads the same in kalman and kalman_deepsort), and trying each
# (key, value) once keeps this test to minutes; the unread rules stay per config (active_keys).
ORDER_2D = ("kalman", "lstm", "kalman_appearance", "lstm_appearance", "kalman_mobilenet",
            "lstm_mobilenet", "kalman_deepsort", "kitti2d")
ORDER_3D = ("kalman3d", "bev_lstm", "ab3dmot")


@functools.cache
def _plan(order):
  seen, plan = set(), {}
  for name in order:
    keys = _keys(load_config(name))
    plan[name] = {k: v for k, v in keys.items() if (k, repr(v)) not in seen}
    seen |= {(k, repr(v)) for k, v in keys.items()}
  return plan


def test_the_key_plan_covers_every_named_config():
  assert set(ORDER_2D) | set(ORDER_3D) == set(NAMED_CONFIGS)
  for order in (ORDER_2D, ORDER_3D):
    plan = _plan(order)
    tried = {(k, repr(v)) for keys in plan.values() for k, v in keys.items()}
    for name in order:
      assert {(k, repr(v)) for k, v in _keys(load_config(name)).items()} <= tried, name


def _n_init(cfg, key: str) -> int:
  """tracker.n_init of the tracker that reads ``key`` (a class's in 3D)."""
  if key.startswith("per_class."):
    cfg = class_config(cfg, key.split(".")[1])
  return cfg.tracker.n_init


def check_every_key(name, run, keys):
  base_cfg = load_config(name)
  base = list(run(base_cfg))
  assert sum(len(r) for r in base) > 20, name
  problems = []
  for key, value in keys.items():
    if key.endswith(".enabled") and value is False:
      continue
    if key.endswith(".tracks") and value == "tentative" and _n_init(base_cfg, key) == 1:
      # The switch of a stage that cannot match (no tentative tracks under n_init=1): what it
      # does once switched depends on the stage's other keys, each checked on its own.
      continue
    alts = run.alternative(key, value)
    neutral = key in NEUTRAL or key.split(".", 2)[-1] in NEUTRAL
    tried = []
    for alt in alts if isinstance(alts, list) else [alts]:
      over = f"{key}={alt!r}" if not isinstance(alt, str) else f"{key}={alt}"
      try:
        cfg = load_config(name, [over])
        got = run(cfg)
        same = _same(base, got)
      except ConfigError as e:
        text = str(e)
        if key == "geometry" and "works with geometry" in text or any(u in text for u in UNREAD):
          break  # refused: no part of this config reads it
        if "no matcher part named" in text:
          continue  # an alternative this checkout does not have
        if key.split(".")[-2] in text or key in text:
          break  # refused, saying why (a setting this value contradicts)
        problems.append(f"{over}: refused for another reason: {text}")
        break
      if neutral:
        if not same:
          problems.append(f"{over}: a capacity changed the output")
        break
      if not same:
        break
      tried.append(over)
    else:
      if tried:
        problems.append(f"{' / '.join(tried)}: the output did not change")
  assert not problems, f"config {name}:\n  " + "\n  ".join(problems)


# The MobileNetV2 configs (the slowest: 224x224 crops on CPU) run from
# tests/test_every_key_mobilenet.py and the 3D ones from tests/test_every_key_3d.py, so that
# the test workers (pytest-xdist, one file each) share the load.
MOBILENET_2D = ("kalman_mobilenet", "lstm_mobilenet", "kalman_deepsort")


def check_2d(name, scene2d, other_weights):
  def run(cfg):
    return _run2d(cfg, scene2d)

  run.alternative = lambda key, value: alternative(key, value, other_weights)
  check_every_key(name, run, _plan(ORDER_2D)[name])


def check_3d(name, scene3d, other_weights, shard=(0, 1)):
  """check_every_key for a 3D config; ``shard=(i, n)``: only every n-th key from the i-th (the
  test files split the longest config's keys so that the test workers share them)."""
  base_cfg = load_config(name)
  base = {c: (class_config(base_cfg, c), list(_run3d(class_config(base_cfg, c), (
      {c: frames}, scene3d[1])))) for c, frames in scene3d[0].items()}

  def run(cfg):
    return _run3d(cfg, scene3d, base)

  run.alternative = lambda key, value: alternative(key, value, other_weights)
  keys = _plan(ORDER_3D)[name]
  i, n = shard
  check_every_key(name, run, dict(list(keys.items())[i::n]))


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in ORDER_2D if n not in MOBILENET_2D])
def test_every_key_of_a_2d_config_changes_the_output_or_is_refused(name, scene2d,
                                                                   other_weights):
  check_2d(name, scene2d, other_weights)


def test_every_part_key_of_another_part_is_refused_on_each_config():
  """The inverse: a key of a part the config does not use is refused, naming that part."""
  from mot_jax import registry
  for name in NAMED_CONFIGS:
    cfg = load_config(name)
    used = {k.split(".")[0] for k in active_keys(cfg)}
    for spec in registry.all_parts():
      if spec.settings is None or spec.name in used:
        continue
      field = dataclasses.fields(spec.settings)[0]
      default = getattr(spec.settings(), field.name)
      value = "x" if isinstance(default, str) else default
      with pytest.raises(ConfigError, match=f"read by the {spec.kind} part '{spec.name}'|"
                                            f"every class tracker that reads it sets its own"):
        load_config(name, [f"{spec.name}.{field.name}={value!r}"])
