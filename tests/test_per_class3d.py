"""Per-class 3D tracker settings (config.per_class, kitti_runner.build_class_trackers) and the
3D gate's range for GIoU."""

from __future__ import annotations

import numpy as np
import pytest

from mot_jax import boxes3d
from mot_jax import kitti_runner as kr
from mot_jax.config import ClassSettings, class_config, load_config


def test_per_class_override_reaches_that_class_tracker():
  cfg = load_config("kalman3d", ["per_class.pedestrian.max_age=7",
                                 "per_class.cyclist.overlap3d=giou3d",
                                 "per_class.cyclist.iou_gate=1.5"])
  trackers = kr.build_class_trackers(cfg)
  assert set(trackers) == {"Car", "Pedestrian", "Cyclist"}
  base = load_config("kalman3d")
  assert trackers["Pedestrian"].cfg.max_age == 7
  assert trackers["Car"].cfg.max_age == base.tracker.max_age != 7  # the shared value
  assert trackers["Cyclist"].cfg.max_age == base.per_class.cyclist.max_age != 7
  assert trackers["Cyclist"].cfg.iou_gate == 1.5
  assert trackers["Cyclist"].geometry.overlap is boxes3d.giou3d_matrix
  assert trackers["Car"].geometry.overlap is {"iou3d": boxes3d.iou3d_matrix,
                                              "giou3d": boxes3d.giou3d_matrix}[base.overlap3d]
  # Fields not overridden on the command line keep the config's per-class or shared value.
  assert trackers["Pedestrian"].cfg.iou_gate == (base.per_class.pedestrian.iou_gate
                                                 or base.tracker.iou_gate)
  assert trackers["Pedestrian"].cfg.n_init == (base.per_class.pedestrian.n_init
                                               or base.tracker.n_init)
  assert trackers["Car"].cfg.n_init == base.tracker.n_init
  assert trackers["Car"].cfg.cascade == trackers["Pedestrian"].cfg.cascade == base.tracker.cascade
  one = class_config(cfg, "Pedestrian")
  assert one.per_class == type(cfg.per_class)() and one.tracker.max_age == 7


def test_per_class_errors_name_the_key():
  with pytest.raises(ValueError, match="per_class.car"):
    load_config("kalman3d", ["per_class.car.max_age=-1"])
  with pytest.raises(ValueError, match="n_init must be None or an int"):
    load_config("kalman3d", ["per_class.car.n_init=x"])
  with pytest.raises(ValueError, match="overlap3d"):
    load_config("kalman3d", ["per_class.cyclist.overlap3d=giou"])
  with pytest.raises(ValueError, match="unknown config key"):
    load_config("kalman3d", ["per_class.van.max_age=3"])
  with pytest.raises(ValueError, match="per-class trackers are a 3D"):
    load_config("kalman", ["per_class.car.max_age=3"])
  with pytest.raises(ValueError):
    ClassSettings(iou_gate=True)


def test_gate_above_one_only_for_giou():
  # IoU distances stop at 1: a gate above it would admit every disjoint pair.
  with pytest.raises(ValueError, match=r"iou_gate .*\(0, 1.0\] for overlap3d 'iou3d'"):
    load_config("kalman3d", ["overlap3d=iou3d", "tracker.iou_gate=1.2"])
  with pytest.raises(ValueError, match="per_class.pedestrian"):
    load_config("kalman3d", ["overlap3d=giou3d", "tracker.iou_gate=1.2",
                             "per_class.pedestrian.overlap3d=iou3d"])
  with pytest.raises(ValueError, match="2D boxes"):
    load_config("kalman", ["tracker.iou_gate=1.5"])
  with pytest.raises(ValueError, match=r"\(0, 2\]"):
    load_config("kalman3d", ["overlap3d=giou3d", "tracker.iou_gate=2.5"])
  cfg = load_config("kalman3d", ["overlap3d=giou3d", "tracker.iou_gate=1.2"])
  assert cfg.tracker.iou_gate == 1.2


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

  assert len(np.unique(ids(["per_class.car.overlap3d=iou3d", "per_class.car.iou_gate=0.99"]))) == 2
  assert len(np.unique(ids(["per_class.car.overlap3d=giou3d", "per_class.car.iou_gate=1.4"]))) == 1


@pytest.mark.slow
def test_track3d_per_class_override_changes_only_that_class(data, tmp_path):
  root = data / "KITTI"
  out_a, out_b = tmp_path / "a", tmp_path / "b"
  kr.track_command(root, "0012", out_a, "kalman3d", three_d=True, pin=False)
  n_init = load_config("kalman3d").tracker.n_init  # the Car tracker's
  kr.track_command(root, "0012", out_b, "kalman3d", [f"per_class.car.n_init={n_init + 2}"],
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
