"""The built-in HOG people detector, its NMS, and turning a video into a detections folder."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mot_jax import detectors
from mot_jax.data import motchallenge as mc
from mot_jax.errors import ConfigError, DataFormatError, InputError
from mot_jax.eval.metrics import box_iou


def _random_boxes(rng, n):
  xy = rng.uniform(0, 200, (n, 2))
  wh = rng.uniform(10, 80, (n, 2))
  return np.column_stack([xy, wh])


@pytest.mark.parametrize("iou", [0.3, 0.5, 0.7])
def test_nms_matches_opencv(iou):
  """The same kept set as OpenCV's independent implementation (cv2.dnn.NMSBoxes)."""
  rng = np.random.default_rng(int(iou * 10))
  for _ in range(20):
    boxes = _random_boxes(rng, 40)
    scores = rng.permutation(40) / 40 + 0.01  # distinct: no ties to break differently
    ours = detectors.nms(boxes, scores, iou)
    ref = np.asarray(cv2.dnn.NMSBoxes(boxes.tolist(), scores.tolist(), 0.0, iou)).reshape(-1)
    assert sorted(ours.tolist()) == sorted(ref.tolist())
    assert np.all(np.diff(scores[ours]) < 0)  # highest score first


def test_nms_properties():
  """Kept boxes overlap each other by at most iou; each dropped box overlaps a kept,
  higher-scored one by more."""
  rng = np.random.default_rng(0)
  boxes = _random_boxes(rng, 60)
  scores = rng.uniform(size=60)
  keep = detectors.nms(boxes, scores, 0.4)
  pair = box_iou(boxes[keep], boxes[keep])
  np.fill_diagonal(pair, 0)
  assert pair.max() <= 0.4
  dropped = np.setdiff1d(np.arange(60), keep)
  over = box_iou(boxes[dropped], boxes[keep])
  higher = scores[keep][None, :] >= scores[dropped][:, None]
  assert np.all(((over > 0.4) & higher).any(axis=1))
  assert detectors.nms(np.zeros((0, 4)), np.zeros(0), 0.5).shape == (0,)


@pytest.fixture(scope="module")
def tud_frame(data):
  """TUD-Campus frame 1 (BGR) and its evaluated gt boxes."""
  seq = mc.load_sequence(data / "MOT15" / "train" / "TUD-Campus", need_gt=True)
  source = seq.frames()
  try:
    image = source.read(1)
  finally:
    source.close()
  gt = seq.gt
  sel = (gt.frame == 1) & (gt.conf > 0)
  return image, gt.boxes[sel]


@pytest.fixture(scope="module")
def hog():
  return detectors.make_detector("hog")


def test_hog_finds_people(tud_frame, hog):
  """On TUD-Campus frame 1 (6 evaluated people), the 7 boxes scored >= 0.5 find 3 of them at
  IoU >= 0.5 with 4 false boxes (measured with opencv 4.14; the untrimmed windows find 1);
  shapes, ranges and order hold."""
  image, gt = tud_frame
  boxes, scores = hog(image)
  assert boxes.shape == (len(scores), 4) and boxes.dtype == np.float64
  assert np.all((scores > 0) & (scores < 1)) and np.all(np.diff(scores) <= 0)
  assert scores.min() >= 1 / (1 + np.exp(0.5))  # min_margin=-0.5
  confident = boxes[scores >= 0.5]
  iou = box_iou(gt, confident)
  found = (iou >= 0.5).any(axis=1).sum()
  assert len(gt) == 6 and found >= 3
  assert len(confident) - (iou >= 0.5).any(axis=0).sum() <= 4
  # The trimmed box has the person's shape, width / height 0.5 * 64 / (0.75 * 128) = 1/3 (the
  # untrimmed window's is 1/2), up to OpenCV's rounding of each pyramid level's image to whole
  # pixels, which makes the level's x and y scales differ by a few percent (measured <= 3.1%).
  np.testing.assert_allclose(boxes[:, 2] / boxes[:, 3], 1 / 3, rtol=0.04)


def test_hog_min_height_scales_boxes(tud_frame, hog):
  """min_height resizes the frame by 96 / min_height and maps the boxes back: on a frame
  upscaled 2x (nearest), min_height=192 downscales it back to the original pixels exactly
  (INTER_AREA of 2x2 equal pixels), so it must find the default's boxes, doubled."""
  image, _ = tud_frame
  big = cv2.resize(image, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
  boxes, scores = hog(image)
  big_boxes, big_scores = detectors.make_detector("hog", ["min_height=192.0"])(big)
  np.testing.assert_allclose(big_boxes, 2 * boxes, rtol=0, atol=1e-9)
  np.testing.assert_allclose(big_scores, scores, rtol=0, atol=1e-12)


def test_hog_min_margin_is_the_score_floor(tud_frame):
  image, _ = tud_frame
  _, scores = detectors.make_detector("hog", ["min_margin=0.0"])(image)
  assert len(scores) and scores.min() >= 0.5


def test_hog_rejects_bad_input_and_settings(hog):
  with pytest.raises(InputError, match="uint8"):
    hog(np.zeros((64, 64, 3), np.float32))
  with pytest.raises(ConfigError, match="min_height"):
    detectors.make_detector("hog", ["min_height=0.0"])
  with pytest.raises(ConfigError, match="win_stride"):
    detectors.make_detector("hog", ["win_stride=4"])
  with pytest.raises(ConfigError):
    detectors.make_detector("hog", ["no_such_key=1"])
  with pytest.raises(ConfigError, match="unknown detector 'yolo'"):
    detectors.make_detector("yolo")
  assert detectors.make_detector("hog", ["min_height=64.0"]).cfg.min_height == 64.0


def _gray_video(path, n=5, size=(96, 64)):
  """An H.264 video whose frame k (from 1) is uniformly grey level 40 * k."""
  from mot_jax.visualize import write_video
  frames = [np.full((size[1], size[0], 3), 40 * k, np.uint8) for k in range(1, n + 1)]
  return write_video(path, frames, fps=12)


def _level_detector(image):
  """A stand-in detector: one box whose x is the frame's grey level / 40 (frame number)."""
  k = round(float(image.mean()) / 40)
  return np.array([[k, 2.0, 10.0, 20.0]]), np.array([0.75])


def test_detect_sequence_from_video(tmp_path):
  video = _gray_video(tmp_path / "in" / "clip.mp4")
  dest = detectors.detect_sequence(video, tmp_path / "out" / "clip", _level_detector)
  seq = mc.load_sequence(dest)
  assert (seq.info.name, seq.info.seq_length, seq.info.im_width, seq.info.im_height,
          seq.info.frame_rate) == ("clip", 5, 96, 64, 12.0)
  np.testing.assert_array_equal(seq.det.frame, np.arange(1, 6))
  np.testing.assert_array_equal(seq.det.boxes[:, 0], np.arange(1, 6))  # frame k -> x = k
  np.testing.assert_allclose(seq.det.scores, 0.75)
  assert seq.frames().read(3).mean() == pytest.approx(120, abs=3)  # frames through the link
  # A rerun overwrites its own folder ...
  detectors.detect_sequence(video, dest, _level_detector)
  # ... but never a sequence folder it did not write, nor the source folder itself.
  with pytest.raises(ValueError, match="did not write"):
    detectors.check_destination(video, _user_sequence(tmp_path / "mine"))
  with pytest.raises(ValueError, match="sequence folder itself"):
    detectors.check_destination(dest, dest)


def _user_sequence(root):
  root.mkdir(parents=True)
  (root / "seqinfo.ini").write_text("[Sequence]\nname=mine\nframeRate=10\nseqLength=1\n"
                                    "imWidth=8\nimHeight=8\n")
  return root


def test_detect_sequence_from_folder(tmp_path):
  """A sequence folder's frames (its video here) are detected; its own det.txt is ignored."""
  src = tmp_path / "seq"
  _gray_video(src / "seq.mp4", n=4)
  (src / "seqinfo.ini").write_text("[Sequence]\nname=seq\nframeRate=12\nseqLength=4\n"
                                   "imWidth=96\nimHeight=64\n")
  dest = detectors.detect_sequence(src, tmp_path / "out" / "seq", _level_detector)
  seq = mc.load_sequence(dest)
  assert seq.info.seq_length == 4 and seq.frames().video is not None
  np.testing.assert_array_equal(seq.det.boxes[:, 0], np.arange(1, 5))


def test_detect_sequence_rejects_non_video(tmp_path):
  (tmp_path / "notes.txt").write_text("x")
  with pytest.raises(DataFormatError, match="expected a video file"):
    detectors.detect_sequence(tmp_path / "notes.txt", tmp_path / "out", _level_detector)
