"""A newcomer's flow end to end on a video of their own (20 frames cut from TUD-Campus's video):
``mot-jax track VIDEO --detector hog --render`` and ``examples/track_own_video.py`` (the online
API with detections from the user's code) each give a result file and an H.264 video, and the
two give the same tracks."""

from __future__ import annotations

import importlib.util
import warnings

import numpy as np
import pytest

from mot_jax import cli
from mot_jax.data import motchallenge as mc
from mot_jax.eval import metrics
from conftest import REPO

pytestmark = pytest.mark.slow
FRAMES = 20


@pytest.fixture(scope="module")
def clip(data, tmp_path_factory):
  """The first 20 frames of TUD-Campus.mp4 as an H.264 .mp4 of its own (a user's video)."""
  import cv2

  from mot_jax.visualize import write_video
  cap = cv2.VideoCapture(str(data / "MOT15" / "train" / "TUD-Campus" / "TUD-Campus.mp4"))
  try:
    frames = [cap.read()[1] for _ in range(FRAMES)]
  finally:
    cap.release()
  return write_video(tmp_path_factory.mktemp("videos") / "my_clip.mp4", frames, fps=25)


def _video_info(path):
  """(codec, pixel format, [W, H], frame count) as ffmpeg (from imageio-ffmpeg) reads them."""
  import imageio_ffmpeg
  with warnings.catch_warnings():
    warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    n = sum(1 for _ in reader)
  return meta["codec"], meta["pix_fmt"].split("(")[0], list(meta["size"]), n


@pytest.fixture(scope="module")
def cli_run(clip, tmp_path_factory):
  out = tmp_path_factory.mktemp("cli")
  code = cli.main(["track", str(clip), "--detector", "hog", "--out", str(out),
                   "--render", str(out / "tracks.mp4"), "--no-progress"])
  assert code == 0
  return out


def test_cli_hog_track_and_render(cli_run, data):
  out = cli_run
  rows = mc.read_results(out / "my_clip.txt", FRAMES)
  assert len(rows.frame) >= 3 * FRAMES  # TUD-Campus has 5-6 people a frame
  assert len(np.unique(rows.ids)) >= 3
  det = mc.read_det(out / "my_clip" / "det" / "det.txt", FRAMES)
  assert set(det.frame.tolist()) == set(range(1, FRAMES + 1))
  assert np.all((det.scores > 0) & (det.scores < 1))
  assert _video_info(out / "tracks.mp4") == ("h264", "yuv420p", [640, 480], FRAMES)
  # Scored against TUD-Campus's gt cut to these 20 frames, the tracks find people: measured
  # MOTA 10.1, recall 46.8, precision 56.7 (opencv 4.14; the untrimmed HOG windows would give
  # recall ~20, see mot_jax/detectors.py).
  gt = mc.read_gt(data / "MOT15" / "train" / "TUD-Campus" / "gt" / "gt.txt")
  keep = gt.frame <= FRAMES
  gt = mc.GroundTruth(*(getattr(gt, f)[keep] for f in ("frame", "ids", "boxes", "conf", "cls",
                                                        "vis")))
  m = metrics.evaluate_sequence(gt, rows, FRAMES)
  assert m["MOTA"] > 5 and m["recall"] > 40 and m["precision"] > 50


def _example():
  spec = importlib.util.spec_from_file_location("track_own_video",
                                                REPO / "examples" / "track_own_video.py")
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  return mod


def test_example_online_api_equals_cli(clip, cli_run, tmp_path):
  """The example (online API, detections from the user's function) writes a result file and an
  H.264 video, with the same tracks as the command line. Its ``detect`` is given the command
  line's own HOG detections (det.txt) frame by frame: OpenCV's HOG need not return the same
  windows in two runs on a loaded machine (seen once in 4 full test runs), and this test is
  about the API, not the detector (test_cli_hog_track_and_render checks that)."""
  example = _example()
  det = mc.read_det(cli_run / "my_clip" / "det" / "det.txt", FRAMES)
  frames = iter(det.split_by_frame(FRAMES))
  example.detect = lambda frame: next(frames)
  code = example.main([str(clip), "--out", str(tmp_path)])
  assert code == 0
  ours = mc.read_results(tmp_path / "my_clip.txt", FRAMES)
  ref = mc.read_results(cli_run / "my_clip.txt", FRAMES)
  np.testing.assert_array_equal(ours.frame, ref.frame)
  np.testing.assert_array_equal(ours.ids, ref.ids)
  np.testing.assert_allclose(ours.boxes, ref.boxes, rtol=0, atol=0.011)
  assert _video_info(tmp_path / "my_clip.mp4") == ("h264", "yuv420p", [640, 480], FRAMES)
