"""Offline gap interpolation (tracker.interpolate_max_gap, mot_jax/tracking/interpolate.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mot_jax.config import build_tracker, load_config
from mot_jax.errors import ConfigError
from mot_jax.tracking import interpolate


def test_a_gap_is_filled_linearly_and_a_longer_one_is_not():
  # track 1: frames 1, 4 (gap 2) and 9 (gap 4); track 2: frames 2, 3 (no gap)
  frame = np.array([1, 4, 9, 2, 3])
  ids = np.array([1, 1, 1, 2, 2])
  boxes = np.array([[0, 0, 10, 20], [30, 6, 16, 20], [0, 0, 1, 1], [5, 5, 5, 5], [6, 6, 6, 6]],
                   float)
  scores = np.array([0.9, 0.6, 0.5, 0.8, 0.8])
  f, i, b, s, c = interpolate.fill_gaps(frame, ids, boxes, scores, max_gap=3)
  assert c is None
  filled = (i == 1) & np.isin(f, [2, 3])
  assert filled.sum() == 2 and not np.isin(f[i == 1], [5, 6, 7, 8]).any()  # gap 4 > 3
  by_frame = {int(k): (b[m][0], s[m][0]) for k in (2, 3) for m in [filled & (f == k)]}
  # a third and two thirds of the way from frame 1's box to frame 4's (by hand)
  np.testing.assert_allclose(by_frame[2][0], [10, 2, 12, 20])
  np.testing.assert_allclose(by_frame[3][0], [20, 4, 14, 20])
  np.testing.assert_allclose([by_frame[2][1], by_frame[3][1]], [0.8, 0.7])
  assert np.all(np.diff(f) >= 0), "sorted by frame"
  # the given rows first within a frame: frame 2 holds track 2's given row, then track 1's
  assert list(i[f == 2]) == [2, 1]
  # max_gap 4 fills frames 5-8 too; 0 is the identity
  assert len(interpolate.fill_gaps(frame, ids, boxes, scores, 4)[0]) == 5 + 2 + 4
  f0, i0, b0, s0, _ = interpolate.fill_gaps(frame, ids, boxes, scores, 0)
  order = np.argsort(frame, kind="stable")
  np.testing.assert_array_equal(f0, frame[order])
  np.testing.assert_array_equal(b0, boxes[order])


def test_a_filled_row_keeps_its_class_and_bad_input_is_refused():
  f, i, b, s, c = interpolate.fill_gaps([1, 3], [7, 7], [[0, 0, 1, 1], [2, 2, 1, 1]],
                                        [1.0, 1.0], 1, classes=[2, 2])
  assert list(f) == [1, 2, 3] and list(c) == [2, 2, 2]
  with pytest.raises(ValueError, match="track 7 is reported twice in frame 1"):
    interpolate.fill_gaps([1, 1], [7, 7], np.zeros((2, 4)), [1.0, 1.0], 2)
  with pytest.raises(ValueError, match="max_gap must be >= 0"):
    interpolate.fill_gaps([1], [7], np.zeros((1, 4)), [1.0], -1)


def test_fill_rows_takes_motchallenge_rows():
  rows = np.array([[1, 3, 0, 0, 10, 10, 0.5], [3, 3, 4, 0, 10, 10, 0.7]])
  out = interpolate.fill_rows(rows, 5)
  np.testing.assert_allclose(out[1], [2, 3, 2, 0, 10, 10, 0.6])
  for gap in (0, 5):  # a tracker that reported nothing (a class absent from a sequence)
    assert interpolate.fill_rows(np.zeros((0, 7)), gap).shape == (0, 7)
    f, i, b, s, c = interpolate.fill_gaps([], [], np.zeros((0, 4)), [], gap, classes=[])
    assert b.shape == (0, 4) and len(f) == len(c) == 0


def _walker(gap_frames):
  """One box walking right 4 px a frame for 12 frames, undetected in ``gap_frames``."""
  frames = []
  for k in range(1, 13):
    box = np.array([[100.0 + 4 * k, 50.0, 30.0, 60.0]])
    frames.append((box[:0], np.zeros(0)) if k in gap_frames else (box, np.array([0.9])))
  return frames


def test_tracker_run_fills_the_gap_the_online_steps_leave():
  frames = _walker({7, 8})
  online = build_tracker(load_config("kalman")).run(frames, (640, 480))
  offline = build_tracker(load_config("kalman", ["tracker.interpolate_max_gap=2"])).run(
      frames, (640, 480))
  assert not np.isin(online.frame, [7, 8]).any()
  assert set(offline.frame) == set(online.frame) | {7, 8}
  assert len(set(offline.ids)) == 1
  keep = ~np.isin(offline.frame, [7, 8])
  np.testing.assert_array_equal(offline.boxes[keep], online.boxes)
  a, b = online.boxes[online.frame == 6][0], online.boxes[online.frame == 9][0]
  np.testing.assert_allclose(offline.boxes[offline.frame == 7][0], a + (b - a) / 3)
  np.testing.assert_allclose(offline.boxes[offline.frame == 8][0], a + 2 * (b - a) / 3)
  # a gap longer than the setting stays a gap
  short = build_tracker(load_config("kalman", ["tracker.interpolate_max_gap=1"])).run(
      frames, (640, 480))
  assert not np.isin(short.frame, [7, 8]).any()


def test_the_setting_is_refused_where_unread_or_invalid():
  with pytest.raises(ConfigError, match="interpolate_max_gap is not read in 3D"):
    load_config("kalman3d", ["tracker.interpolate_max_gap=20"])
  with pytest.raises(ConfigError, match="interpolate_max_gap must be an int >= 0"):
    load_config("kalman", ["tracker.interpolate_max_gap=-1"])
