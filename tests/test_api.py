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
