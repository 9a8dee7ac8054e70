"""The online API (mot_jax.make_tracker, Tracker.init/step) against `mot-jax track`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import mot_jax
from mot_jax import runner
from mot_jax.data import motchallenge as mc


def _my_detector(seq_dir):
  """Stands in for a user's detector: yields (boxes_xywh, scores) per frame as numpy."""
  seq = mc.load_sequence(seq_dir)
  for boxes, scores in seq.det.split_by_frame(seq.info.seq_length):
    yield np.array(boxes), np.array(scores)


def _online_rows(config, overrides, seq_dir):
  seq = mc.load_sequence(seq_dir)
  tracker = mot_jax.make_tracker(config, overrides=overrides)
  state = tracker.init(image_size=(seq.info.im_width, seq.info.im_height))
  rows = []
  for k, (boxes_xywh, scores) in enumerate(_my_detector(seq_dir), start=1):
    state, tracks = tracker.step(state, boxes_xywh, scores)
    r = tracks.rows()
    assert r.shape[1] == 6  # id, x, y, w, h, score
    rows.append(np.column_stack([np.full(len(r), k), r]))
  return np.concatenate(rows)


def _assert_same_as_track(config, overrides, seq_dir, tmp_path):
  online = _online_rows(config, overrides, seq_dir)
  runner.track_many([seq_dir], tmp_path, config, overrides, progress=False)
  written = mc.read_results(tmp_path / f"{mc.read_seqinfo(seq_dir).name}.txt")
  # The result file holds two decimals: compare at that precision, ids exactly.
  order = np.lexsort((online[:, 1], online[:, 0]))
  online = online[order]
  np.testing.assert_array_equal(online[:, 0], written.frame)
  np.testing.assert_array_equal(online[:, 1], written.ids)
  np.testing.assert_allclose(online[:, 2:6], written.boxes, atol=0.0051)


@pytest.mark.slow
def test_readme_example_runs_as_written(synthetic_seq):
  my_detector = lambda video: _my_detector(synthetic_seq)  # noqa: E731
  video = None
  # --- the README's example, verbatim -----------------------------------------------------
  import mot_jax
  tracker = mot_jax.make_tracker("kalman", overrides=["tracker.max_age=50"])
  state = tracker.init(image_size=(1920, 1080))
  for boxes_xywh, scores in my_detector(video):
    state, tracks = tracker.step(state, boxes_xywh, scores)
    # tracks.rows(): this frame's tracks as numpy rows (id, x, y, w, h, score)
  # -------------------------------------------------------------------------------------------
  assert tracker.cfg.max_age == 50 and state.frame == 60
  assert tracks.rows().shape[1] == 6 and len(tracks.ids) > 0


@pytest.mark.parametrize("config", ["kalman", "lstm"])
@pytest.mark.slow
def test_online_equals_track_on_synthetic(config, synthetic_seq, tmp_path):
  _assert_same_as_track(config, [], synthetic_seq, tmp_path)


@pytest.mark.parametrize("config,seq", [("kalman", "MOT17/train/MOT17-05-FRCNN"),
                                        ("lstm", "MOT15/train/TUD-Campus")])
@pytest.mark.slow
def test_online_equals_track_on_real_sequences(config, seq, data, tmp_path):
  _assert_same_as_track(config, [], data / seq, tmp_path)


def test_step_returns_the_frames_own_tracks():
  """With n_init=1 a detection is reported in the very call that took its frame."""
  tracker = mot_jax.make_tracker("kalman", ["tracker.n_init=1"])
  state = tracker.init(image_size=(640, 480))
  state, tracks = tracker.step(state, np.array([[10.0, 20, 30, 60]]), np.array([0.9]))
  np.testing.assert_allclose(tracks.rows(), [[1, 10, 20, 30, 60, 0.9]], atol=1e-4)
  state, tracks = tracker.step(state, np.array([[14.0, 20, 30, 60]]), np.array([0.8]))
  assert tracks.ids.tolist() == [1] and abs(tracks.boxes[0, 0] - 14.0) < 2.0


@pytest.mark.slow
def test_import_mot_jax_imports_no_experiment_code():
  code = ("import sys, mot_jax; mot_jax.make_tracker('kalman'); "
          "bad = [m for m in sys.modules if m.split('.')[0] in ('experiments', 'external', "
          "'trackers', 'supervision')]; print(bad); sys.exit(1 if bad else 0)")
  r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
  assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_inline_cpu_dispatch_only_before_jax_starts():
  import jax.numpy as jnp
  from mot_jax.cpu_affinity import inline_cpu_dispatch
  jnp.zeros(1).block_until_ready()  # this process's backend has started
  assert inline_cpu_dispatch() is False
  code = ("from mot_jax.cpu_affinity import inline_cpu_dispatch; import jax; "
          "assert inline_cpu_dispatch(); "
          "assert jax.config.values['jax_cpu_enable_async_dispatch'] is False; "
          "import jax.numpy as jnp; assert float(jnp.ones(2).sum()) == 2.0")
  r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
  assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("boxes, scores, first_line", [
    (np.ones((4, 3)), np.ones(3), "boxes: expected shape [n, 4] (x, y, w, h per row), got [4, 3]"),
    (np.ones((2, 5)), np.ones(2), "boxes: expected shape [n, 4] (x, y, w, h per row), got [2, 5]"),
    (np.ones((2, 4)), np.ones(3), "boxes has 2 rows but scores has 3 entries"),
    (np.ones((2, 4)), np.ones((2, 1)), "scores: expected shape [n], got [2, 1]"),
    ([[1, 2, np.nan, 4]], [0.9], "detection 0: box [1.0, 2.0, nan, 4.0] / score 0.9 is not finite"),
    ([[1, 2, 3, 4]], [np.inf], "detection 0: box [1.0, 2.0, 3.0, 4.0] / score inf is not finite"),
    ([[1, 2, 3, 4], [1, 2, -3, 4]], [0.9, 0.9],
     "detection 1: box [1.0, 2.0, -3.0, 4.0] has a size (w, h) <= 0"),
])
def test_step_checks_its_inputs(boxes, scores, first_line):
  """Tracker.step refuses wrong shapes, non-finite values and empty boxes with the project's
  InputError (never a silent reshape or a dropped row)."""
  from mot_jax.errors import InputError
  tracker = mot_jax.make_tracker("kalman")
  state = tracker.init(image_size=(640, 480))
  state, _ = tracker.step(state, np.zeros((0, 4)), np.zeros(0))  # empty frames are fine
  state, _ = tracker.step(state, [], [])
  with pytest.raises(InputError) as e:
    tracker.step(state, boxes, scores)
  assert str(e.value).startswith(first_line), str(e.value)


@pytest.mark.slow
def test_step_checks_the_image_of_an_appearance_tracker():
  from mot_jax.errors import InputError
  tracker = mot_jax.make_tracker("kalman_appearance")
  state = tracker.init(image_size=(64, 48))
  boxes, scores = np.array([[10, 10, 8, 16.0]]), np.array([0.9])
  state, _ = tracker.step(state, boxes, scores, image=np.zeros((48, 64, 3), np.uint8))
  for image, first in [(np.zeros((10, 10, 3), np.uint8),
                        "image: 10x10 pixels, but the tracker was set up with init(image_size=(64, 48))"),
                       (np.zeros((48, 64, 3), np.float32),
                        "image: expected an [H, W, 3] uint8 BGR array, got ndarray [48, 64, 3] float32"),
                       (np.zeros((48, 64), np.uint8),
                        "image: expected an [H, W, 3] uint8 BGR array, got ndarray [48, 64] uint8")]:
    with pytest.raises(InputError) as e:
      tracker.step(state, boxes, scores, image=image)
    assert str(e.value) == first
