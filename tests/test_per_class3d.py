"""Per-class 3D tracker settings (config.per_class, kitti_runner.build_class_trackers) and the
3D gates' ranges."""

from __future__ import annotations

import numpy as np
import pytest

from mot_jax import kitti_runner as kr
from mot_jax.config import build_tracker, class_config, load_config
from mot_jax.errors import ConfigError


def test_per_class_override_reaches_that_class_tracker():
  cfg = load_config("kalman3d", ["per_class.pedestrian.tracker.max_age=7",
                                 "per_class.cyclist.giou3d.gate=1.5"])
  trackers = kr.build_class_trackers(cfg)
  assert set(trackers) == {"Car", "Pedestrian", "Cyclist"}
  base = load_config("kalman3d")
  cyclist = class_config(base, "cyclist")
  assert trackers["Pedestrian"].cfg.max_age == 7
  assert trackers["Car"].cfg.max_age == base.tracker.max_age != 7  # the shared value
  assert trackers["Cyclist"].cfg.max_age == cyclist.tracker.max_age != 7
  assert trackers["Cyclist"].costs["giou3d"].gate == 1.5
  assert set(trackers["Cyclist"].costs) == {"giou3d"}
  assert set(trackers["Car"].costs) == {"iou3d"}  # the shared metric
  # Keys not overridden on the command line keep the config's per-class or shared value.
  pedestrian = class_config(base, "pedestrian")
  assert trackers["Pedestrian"].costs["giou3d"].gate == pedestrian.settings("giou3d").gate
  assert (trackers["Pedestrian"].cfg.output_max_misses == pedestrian.tracker.output_max_misses
          != base.tracker.output_max_misses)
  assert trackers["Car"].cfg.output_max_misses == base.tracker.output_max_misses
  one = class_config(cfg, "Pedestrian")
  assert one.per_class == () and one.tracker.max_age == 7


def test_per_class_errors_name_the_key():
  with pytest.raises(ConfigError, match="per_class.car: tracker.max_age must be >= 0"):
    load_config("kalman3d", ["per_class.car.tracker.max_age=-1"])
  with pytest.raises(ConfigError, match="per_class.car: tracker.n_init: expected an int"):
    load_config("kalman3d", ["per_class.car.tracker.n_init=x"])
  with pytest.raises(ConfigError, match="per_class.cyclist: no cost part named 'giou'"):
    load_config("kalman3d", ["per_class.cyclist.stages.main.cost=giou"])
  with pytest.raises(ConfigError, match="per_class takes the classes car, pedestrian, cyclist"):
    load_config("kalman3d", ["per_class.van.tracker.max_age=3"])
  # 2D: KITTI tracking honours it (tests/test_per_class2d.py); one tracker for all classes
  # refuses it, naming the key.
  with pytest.raises(ConfigError, match="per_class.car.tracker.max_age: per-class settings"):
    build_tracker(load_config("kalman", ["per_class.car.tracker.max_age=3"]))
  # A key no part of that class reads: the car tracker gates on iou3d, not giou3d.
  with pytest.raises(ConfigError, match="per_class.car: giou3d.gate is read by the cost part"):
    load_config("kalman3d", ["per_class.car.giou3d.gate=1.5"])
  # A shared key read by no class at all.
  with pytest.raises(ConfigError, match="giou3d.gate is read by the cost part 'giou3d'"):
    load_config("bev_lstm", ["per_class.pedestrian.stages.main.cost=iou3d",
                             "per_class.pedestrian.stages.main.gates=iou3d",
                             "per_class.pedestrian.stages.tentative.cost=iou3d",
                             "per_class.pedestrian.stages.tentative.gates=iou3d",
                             "per_class.cyclist.stages.main.cost=iou3d",
                             "per_class.cyclist.stages.main.gates=iou3d",
                             "per_class.cyclist.stages.tentative.cost=iou3d",
                             "per_class.cyclist.stages.tentative.gates=iou3d", "giou3d.gate=1.0"])


def test_gate_above_one_only_for_giou():
  # IoU distances stop at 1: a gate above it would admit every disjoint pair.
  with pytest.raises(ConfigError, match=r"iou3d.gate must be in \(0, 1\]"):
    load_config("kalman3d", ["iou3d.gate=1.2"])
  with pytest.raises(ConfigError, match=r"iou.gate must be in \(0, 1\]"):
    load_config("kalman", ["iou.gate=1.5"])
  with pytest.raises(ConfigError, match=r"per_class.pedestrian: giou3d.gate must be in \(0, 2\]"):
    load_config("kalman3d", ["per_class.pedestrian.giou3d.gate=2.5"])
  cfg = load_config("kalman3d", ["per_class.pedestrian.giou3d.gate=1.9"])
  assert class_config(cfg, "pedestrian").settings("giou3d").gate == 1.9


@pytest.mark.slow
def test_giou_gate_admits_a_near_miss_that_iou_cannot():
  """A track whose detection jumps 1 m ahead of its prediction (disjoint boxes, IoU 0): the IoU
  tracker loses it and starts a second identity; the GIoU gate (AB3DMOT's) keeps one."""
  x = 0.3 * np.arange(8) + np.where(np.arange(8) >= 4, 1.0, 0.0)
  frames = [(np.array([[xk, 1.6, 20.0, 1.7, 0.6, 0.8, 0.0]]), np.array([0.9]), np.array([0]))
            for xk in x]

  def ids(overrides):
    cfg = load_config("kalman3d", overrides)
    tracker = kr.build_class_trackers(cfg, ("Car",))["Car"]
    return tracker.run(frames, image_size=(1242, 375)).ids

  # the Car tracker confirms at birth (n_init=1): its one read stage is 'main'
  giou = [f"per_class.car.stages.main.{f}=giou3d" for f in ("cost", "gates")] + [
      "per_class.car.giou3d.gate=1.4"]
  assert len(np.unique(ids(["per_class.car.iou3d.gate=0.99"]))) == 2
  assert len(np.unique(ids(giou))) == 1


@pytest.mark.slow
def test_track3d_per_class_override_changes_only_that_class(data, tmp_path):
  root = data / "KITTI"
  out_a, out_b = tmp_path / "a", tmp_path / "b"
  kr.track_command(root, "0012", out_a, "kalman3d", three_d=True, pin=False)
  n_init = load_config("kalman3d").tracker.n_init  # the Car tracker's
  kr.track_command(root, "0012", out_b, "kalman3d", [f"per_class.car.tracker.n_init={n_init + 2}"],
                   three_d=True, pin=False)
  from mot_jax.eval.kitti import read_kitti_results
  a, b = read_kitti_results(out_a / "0012.txt"), read_kitti_results(out_b / "0012.txt")
  for res in (a, b):  # ids unique across the per-class trackers
    for i in np.unique(res.ids):
      assert len(set(res.type[res.ids == i])) == 1, i

  def rows(res, cls):
    m = res.type == cls
    return np.column_stack([res.frame[m], res.loc[m], res.score[m]])

  assert np.sum(b.type == "car") < np.sum(a.type == "car")  # later confirmation, fewer rows
  for cls in ("pedestrian", "cyclist"):
    np.testing.assert_array_equal(rows(a, cls), rows(b, cls))
