"""The lifecycle's frame counts in time units: ``tracker.reference_fps`` (issue 21, item 5).

Constructed inputs: the resolved counts at 7, 14 and 30 fps for a 30 fps reference; a track
missed for k frames dies exactly when the scaled ``max_age`` says (and is re-identified up to
it, past the unscaled cascade depth); the key unset gives today's output byte for byte (rows
recorded by the code before the key existed, tests/data/frame_rate_golden.npz); the online
API refuses to read scaled counts without a frame rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mot_jax
from mot_jax import synthetic
from mot_jax.config import load_config
from mot_jax.errors import ConfigError, InputError
from mot_jax.tracking.tracker import FrameAges, TrackerConfig, frame_ages, scale_frames

# The rows recorded before the key (byte for byte, rounded to 3 decimals) are those of users' runs,
# compiled with XLA's optimisations on: at the suite's -O0 one coordinate rounds the other way.
pytestmark = pytest.mark.optimized

GOLDEN = Path(__file__).parent / "data" / "frame_rate_golden.npz"
# The scene and variants tests/data/frame_rate_golden.npz was recorded with (at commit
# bc4a6b6, before tracker.reference_fps): ``kalman`` as is, and with all three frame counts set.
SCENE = synthetic.SceneConfig(seed=3, num_frames=60, num_objects=10, width=640, height=360,
                              miss_base=0.2, false_positives_per_frame=1.0)
VARIANTS = {"kalman": (), "ages": ("tracker.max_age=5", "tracker.output_max_misses=2",
                                  "tracker.interpolate_max_gap=4")}
BOX = np.array([[200.0, 100.0, 40.0, 80.0]])


@pytest.mark.parametrize("fps, want", [(7, 7), (14, 14), (30, 30)])
def test_resolved_ages_for_a_30_fps_reference(fps, want):
  cfg = TrackerConfig(max_age=30, output_max_misses=3, interpolate_max_gap=20, reference_fps=30)
  assert frame_ages(cfg, fps) == FrameAges(want, max(1, round(3 * fps / 30)),
                                           round(20 * fps / 30))
  assert frame_ages(cfg, fps) == (want, {7: 1, 14: 1, 30: 3}[fps], {7: 5, 14: 9, 30: 20}[fps])


def test_scale_rounds_half_up_keeps_zero_and_at_least_one():
  assert scale_frames(30, 25, 20) == 38  # 37.5
  assert scale_frames(5, 30, 20) == 8  # 7.5
  assert scale_frames(1, 7, 30) == 1  # 0.23: at least one frame
  assert scale_frames(0, 7, 30) == 0  # 0 (off, or "at the first miss") stays 0
  assert scale_frames(30, 10, 14) == 21  # KITTI's 10 fps for a 14 fps reference


def test_unset_reads_frames_whatever_the_rate():
  cfg = TrackerConfig(max_age=30, output_max_misses=2, interpolate_max_gap=4)
  for fps in (None, 7, 30):
    assert frame_ages(cfg, fps) == FrameAges(30, 2, 4)


def test_reference_fps_must_be_a_positive_rate():
  for bad in ("0", "-5", "true", "'fast'"):
    with pytest.raises(ConfigError, match="tracker.reference_fps must be"):
      load_config("kalman", [f"tracker.reference_fps={bad}"])
  assert load_config("kalman", ["tracker.reference_fps=12.5"]).tracker.reference_fps == 12.5


def test_online_api_refuses_scaled_counts_without_a_frame_rate():
  tracker = mot_jax.make_tracker("kalman", ["tracker.reference_fps=30"])
  with pytest.raises(InputError, match=r"tracker.reference_fps=30 .*frame_rate=FPS"):
    tracker.init(image_size=(640, 480))
  with pytest.raises(InputError, match=r"frame_rate=FPS"):
    tracker.run([(BOX, np.array([0.9]))], (640, 480))
  for bad in (0, -1.0, float("nan"), "30"):
    with pytest.raises(InputError, match="frame_rate: expected frames per second > 0"):
      tracker.init(image_size=(640, 480), frame_rate=bad)
  assert tracker.init(image_size=(640, 480), frame_rate=7).ages == FrameAges(7, 0, 0)


def _life(tracker, frame_rate, misses: int) -> tuple[bool, bool]:
  """A still object seen 5 frames, missed ``misses`` frames, then seen again: (its track still
  alive after the misses, the same id when it comes back)."""
  state = tracker.init(image_size=(640, 480), frame_rate=frame_rate)
  seen, none = (BOX, np.array([0.9])), (np.zeros((0, 4)), np.zeros(0))
  for _ in range(5):
    state, tracks = tracker.step(state, *seen)
  first = tracks.ids.tolist()
  assert first == [1]
  for _ in range(misses):
    state, _ = tracker.step(state, *none)
  alive = bool(state.table.alive.any())
  for _ in range(3):  # n_init frames: a new track would be confirmed (and reported) by then
    state, tracks = tracker.step(state, *seen)
  return alive, tracks.ids.tolist() == first


@pytest.mark.parametrize("reference, fps, max_age", [(30, 7, 7), (30, 14, 14), (30, 30, 30),
                                                     (14, 30, 64), (None, 7, 30)])
def test_a_missed_track_dies_when_the_scaled_max_age_says(reference, fps, max_age):
  over = ["tracker.max_age=30"] + ([f"tracker.reference_fps={reference}"] if reference else [])
  tracker = mot_jax.make_tracker("kalman", over)
  # Deep SORT: deleted after more than max_age consecutive misses; its cascade matches tracks
  # last matched up to max_age frames ago, so one missed max_age - 1 frames comes back (max_age
  # 64 > the unscaled cascade depth of 30: the depth follows the scaling), one missed max_age
  # frames is still alive but too old to match, and one missed max_age + 1 frames is gone.
  assert _life(tracker, fps, max_age - 1) == (True, True)
  assert _life(tracker, fps, max_age) == (True, False)
  assert _life(tracker, fps, max_age + 1) == (False, False)
  assert tracker.compile_count == 1  # the counts are host-side: one step for every rate


def _scene_frames():
  return synthetic.simulate(SCENE).detection_frames()


def _rows(tracker, frames, **kw):
  res = tracker.run(frames, (SCENE.width, SCENE.height), **kw)
  return np.round(np.column_stack([res.frame, res.ids, res.boxes, res.scores]), 3)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_unset_key_gives_todays_output_byte_for_byte(variant):
  golden = np.load(GOLDEN)[variant]
  frames = _scene_frames()
  over = list(VARIANTS[variant])
  unset = mot_jax.make_tracker("kalman", over)
  np.testing.assert_array_equal(_rows(unset, frames), golden)
  np.testing.assert_array_equal(_rows(unset, frames, frame_rate=7), golden)  # read only if set
  # A reference equal to the sequence's rate scales by 1.
  same = mot_jax.make_tracker("kalman", over + [f"tracker.reference_fps={SCENE.frame_rate}"])
  np.testing.assert_array_equal(_rows(same, frames, frame_rate=SCENE.frame_rate), golden)
  # ... and another one changes the output (the key acts).
  other = mot_jax.make_tracker("kalman", over + ["tracker.reference_fps=250"])
  assert not np.array_equal(_rows(other, frames, frame_rate=SCENE.frame_rate), golden)


def test_no_rate_recompiles_the_step():
  tracker = mot_jax.make_tracker("kalman", ["tracker.reference_fps=30"])
  frames = _scene_frames()[:10]
  for fps in (7, 14, 30, 60):
    state = tracker.init((SCENE.width, SCENE.height), frame_rate=fps)
    for boxes, scores in frames:
      state, _ = tracker.step(state, boxes, scores)
    assert state.ages.max_age == round(30 * fps / 30)
  assert tracker.compile_count == 1  # the counts and the stage plans are host-side
  assert sorted(tracker._plans) == [7, 14, 30, 60]  # one plan per resolved max_age
