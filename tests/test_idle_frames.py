"""Idle frames (no live track, no detection that could start one) skip the device step:
the same tracks, frame for frame, as running it (Tracker.step)."""

from __future__ import annotations

import numpy as np
import pytest

from mot_jax import make_tracker


def _scene_2d():
  """Two people, then nothing until their tracks are deleted, then a low-score detection only
  (it starts no track), then a new person; (boxes x, y, w, h, scores) per frame."""
  frames = []
  for k in range(6):
    frames.append((np.array([[100 + 5 * k, 100, 40, 90], [300, 120 - 2 * k, 42, 95]]),
                   np.array([0.9, 0.8])))
  frames += [(np.zeros((0, 4)), np.zeros(0))] * 8
  frames += [(np.array([[500.0, 200, 40, 90]]), np.array([0.05]))] * 3
  for k in range(6):
    frames.append((np.array([[200 + 4 * k, 150, 38, 88]]), np.array([0.95])))
  return frames


def _scene_3d():
  frames = []
  for k in range(5):
    frames.append((np.array([[1.0 + 0.5 * k, 1.6, 20.0, 1.5, 1.6, 3.9, 0.1]]), np.array([0.9])))
  frames += [(np.zeros((0, 7)), np.zeros(0))] * 6
  for k in range(5):
    frames.append((np.array([[-3.0, 1.6, 15.0 + 0.4 * k, 1.5, 1.6, 3.9, 1.2],
                             [4.0, 1.7, 30.0, 1.5, 1.6, 4.1, -0.3]]), np.array([0.9, 0.7])))
  return frames


def _run(tracker, frames, size, skip: bool):
  tracker._skip_idle = skip
  calls = [0]
  step = tracker._step

  def counted(*a):
    calls[0] += 1
    return step(*a)

  tracker._step = counted
  try:
    state = tracker.init(image_size=size)
    out = []
    for boxes, scores in frames:
      state, tracks = tracker.step(state, boxes, scores)
      out.append(tracks)
    return out, state, calls[0]
  finally:
    tracker._step = step


def _cyclist_3d():
  from mot_jax import kitti_runner as kr
  from mot_jax.config import load_config
  return kr.build_class_trackers(load_config("kalman3d"), ("Cyclist",))["Cyclist"]


@pytest.mark.parametrize("build,scene,size", [
    (lambda: make_tracker("kalman", ("tracker.max_age=3",)), _scene_2d, (640, 480)),
    (_cyclist_3d, _scene_3d, (1242, 375)),  # the 3D class with the most idle frames on KITTI
], ids=["kalman", "kalman3d-cyclist"])
def test_idle_frames_skip_the_device_step_with_the_same_tracks(build, scene, size):
  frames = scene()
  tracker = build()
  full, full_state, full_calls = _run(tracker, frames, size, skip=False)
  fast, fast_state, fast_calls = _run(tracker, frames, size, skip=True)
  assert full_calls == len(frames)
  assert fast_calls < full_calls  # the idle frames were skipped
  for k, (a, b) in enumerate(zip(full, fast)):
    for name, x, y in zip(a._fields, a, b):
      assert x.dtype == y.dtype and x.shape == y.shape, (k, name)
      np.testing.assert_array_equal(x, y, err_msg=f"frame {k}: {name}")
  assert sum(len(t.ids) for t in fast) > 0
  assert fast_state.frame == full_state.frame == len(frames)
  assert fast_state.next_id == full_state.next_id


def test_idle_frame_needs_no_live_track_and_no_high_detection():
  tracker = make_tracker("kalman", ("tracker.max_age=3",))
  frames = _scene_2d()
  _, _, calls = _run(tracker, frames, (640, 480), skip=True)
  # Frames 0-5 have tracks; after the last detection (frame 5) the tracks live through
  # max_age misses; the low-score-only frames and the empty ones before them are idle.
  live_after = 3 + 1  # tick then delete after more than max_age misses
  idle = (8 - live_after) + 3
  assert calls == len(frames) - idle
  # The returned empty tracks are read-only (shared by every skipped frame).
  state = tracker.init(image_size=(640, 480))
  _, tracks = tracker.step(state, np.zeros((0, 4)), np.zeros(0))
  with pytest.raises(ValueError):
    tracks.ids[...] = 1
