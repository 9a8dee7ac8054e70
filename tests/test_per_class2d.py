"""Per-class 2D tracker settings on KITTI (config.per_class with a box2d config,
kitti_runner.kitti_tracker): one tracker per class when a 2D config has per_class settings, a
refusal naming the key where they cannot be honoured."""

from __future__ import annotations

import numpy as np
import pytest

import mot_jax
from mot_jax import kitti_runner as kr
from mot_jax.config import active_keys, build_tracker, class_config, config_lines, load_config
from mot_jax.errors import ConfigError
from mot_jax.tracking.tracker import Tracker

PED_N_INIT = "per_class.pedestrian.tracker.n_init=3"


def test_2d_per_class_reaches_only_that_class_tracker():
  cfg = kr.kitti_config("kitti2d", [PED_N_INIT], three_d=False)
  trackers = kr.kitti_tracker(cfg, three_d=False)
  assert set(trackers) == {"Car", "Pedestrian"}
  assert class_config(cfg, "pedestrian").tracker.n_init == 3
  car = class_config(cfg, "car")
  assert car == class_config(kr.kitti_config("kitti2d", [], three_d=False), "car")
  assert car.tracker.n_init == 2 and car.per_class == ()
  # mot-jax config show lists the per-class key with its (typed) value
  assert active_keys(cfg)["per_class.pedestrian.tracker.n_init"] == 3
  assert "per_class.pedestrian.tracker.n_init=3" in config_lines(cfg)


def test_2d_without_per_class_keeps_one_class_aware_tracker():
  cfg = kr.kitti_config("kitti2d", [], three_d=False)
  tracker = kr.kitti_tracker(cfg, three_d=False)
  assert isinstance(tracker, Tracker) and tracker.cfg.class_aware


def test_per_class_refused_where_one_tracker_runs():
  """MOTChallenge tracking and the online API build one tracker: per_class is refused, naming
  the key, never ignored."""
  with pytest.raises(ConfigError, match="per_class.pedestrian.tracker.n_init: per-class"):
    build_tracker(load_config("kalman", [PED_N_INIT]))
  with pytest.raises(ConfigError, match="per_class.pedestrian.tracker.n_init: per-class"):
    mot_jax.make_tracker("kitti2d", [PED_N_INIT])
  with pytest.raises(ConfigError, match="per_class.car.tracker.max_age.*mot-jax track3d"):
    build_tracker(load_config("kalman3d", ["per_class.car.tracker.max_age=3"]))


def test_mot_track_refuses_per_class(tmp_path, synthetic_seq):
  from mot_jax.runner import track_many
  with pytest.raises(ConfigError, match="per_class.car.tracker.max_age"):
    track_many([synthetic_seq], tmp_path / "out", "kalman", ["per_class.car.tracker.max_age=5"])
  assert not (tmp_path / "out").exists()


def test_2d_kitti_refuses_what_per_class_trackers_cannot_honour():
  # RRC has no cyclist detections: a cyclist setting would do nothing
  with pytest.raises(ConfigError, match="per_class.cyclist.tracker.n_init: 2D KITTI .*no "
                                        "cyclist"):
    kr.kitti_config("kitti2d", ["per_class.cyclist.tracker.n_init=3"], three_d=False)
  # one tracker per class never lets classes share tracks
  with pytest.raises(ConfigError, match="tracker.class_aware=False"):
    kr.kitti_config("kitti2d", [PED_N_INIT, "tracker.class_aware=false"], three_d=False)
  # without per_class, class_aware=False is one tracker for both classes, as before
  assert not kr.kitti_config("kitti2d", ["tracker.class_aware=false"],
                             three_d=False).tracker.class_aware
  # a key that the class's tracker does not read is refused with the class named
  with pytest.raises(ConfigError, match="per_class.pedestrian: tracker.low_score_threshold"):
    kr.kitti_config("kitti2d", ["per_class.pedestrian.tracker.low_score_threshold=0.2"],
                    three_d=False)


def _rows(path):
  from mot_jax.eval.kitti import read_kitti_results
  res = read_kitti_results(path)
  for i in np.unique(res.ids):  # ids unique across the per-class trackers
    assert len(set(res.type[res.ids == i])) == 1, i
  return res


def _by_class(res, cls):
  m = res.type == cls
  rows = np.column_stack([res.frame[m], res.box2d[m], res.score[m]])
  order = np.lexsort(rows.T[::-1])
  return rows[order], res.ids[m][order]


def _same_tracks(a, b, cls):
  """The same rows, and the same partition of them into tracks (ids may differ)."""
  (ra, ia), (rb, ib) = _by_class(a, cls), _by_class(b, cls)
  np.testing.assert_array_equal(ra, rb)
  pairs = set(zip(ia.tolist(), ib.tolist()))
  assert len(pairs) == len(set(ia.tolist())) == len(set(ib.tolist()))


@pytest.mark.slow
def test_kitti_2d_per_class_changes_only_that_class(data, tmp_path):
  root = data / "KITTI"
  outs = {k: tmp_path / k for k in ("one", "noop", "ped")}
  kr.track_command(root, "0012", outs["one"], "kitti2d", three_d=False, pin=False)
  # kitti2d's own value as a per-class setting: per-class trackers, the same tracks
  kr.track_command(root, "0012", outs["noop"], "kitti2d",
                   ["per_class.pedestrian.tracker.n_init=2"], three_d=False, pin=False)
  kr.track_command(root, "0012", outs["ped"], "kitti2d", [PED_N_INIT], three_d=False,
                   pin=False)
  one, noop, ped = (_rows(outs[k] / "0012.txt") for k in ("one", "noop", "ped"))
  for cls in ("car", "pedestrian"):
    _same_tracks(one, noop, cls)
  _same_tracks(one, ped, "car")
  assert np.sum(ped.type == "pedestrian") < np.sum(one.type == "pedestrian")  # later births
