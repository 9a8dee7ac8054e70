"""Built-in detectors: people boxes from frames, for tracking a video without a detector of one's own.

The one detector here is OpenCV's HOG people detector: Dalal and Triggs' linear SVM on
histograms of oriented gradients in a 64x128 window, with the coefficients OpenCV ships as
``cv2.HOGDescriptor_getDefaultPeopleDetector()`` (trained on INRIA Person). It needs no
download: the coefficients are inside the ``opencv-python-headless`` wheel (OpenCV < 5; OpenCV 5
moved HOG to its contrib build, see pyproject.toml). It is a fallback: far weaker than a modern
CNN detector (the README gives its measured precision, recall and tracking scores).

A detector is a callable ``image -> (boxes, scores)``:
  image: [H, W, 3] uint8, BGR (OpenCV's order, what ``FrameSource.read`` returns).
  boxes: [n, 4] float64 top-left x, y, width, height in pixels (det.txt's columns 3-6).
  scores: [n] float64 in [0, 1].

How HOG's boxes and scores are made (:class:`HogDetector`):

* Every window of the image pyramid whose SVM margin m (the signed distance to the SVM's
  decision plane, in the SVM's output units) is at least ``min_margin`` is a candidate; OpenCV's
  own grouping is off, and greedy non-maximum suppression (:func:`nms`, IoU ``nms_iou``) keeps
  the highest-margin window of each cluster.
* The score is the logistic sigmoid(m) = 1 / (1 + exp(-m)): monotone in the margin, with 0.5 at
  the SVM's own decision boundary (m = 0, OpenCV's default ``hitThreshold``), so the tracker's
  default ``tracker.det_score_threshold=0.5`` keeps exactly the windows the SVM calls people and
  the ones down to ``min_margin`` are there for a lower threshold. It is NOT a calibrated
  probability (nothing was fitted): read the measured precision per score in the README.
* The window holds about 16 pixels of margin around the person on every side (Dalal and Triggs,
  section 6.1), so the reported box is the window less 16/64 of its width on the left and right
  and 16/128 of its height at the top and bottom (width/height 0.33, close to the 0.36-0.39 of
  MOT15's pedestrian boxes); an untrimmed window has IoU < 0.5 with a tight box of the person.
* People shorter than about 96 pixels do not fill the 64x128 window: ``min_height`` resizes the
  frame by 96 / min_height before detection (2x for ``min_height=48``; slower by its square),
  and the boxes are scaled back.

Example::

  from mot_jax.detectors import make_detector
  detect = make_detector("hog", ["min_height=64"])
  boxes, scores = detect(frame_bgr)          # [n, 4] x, y, w, h and [n] in [0, 1]

Command line: ``mot-jax track VIDEO.mp4 --detector hog --out OUT`` (see
:func:`mot_jax.runner.detect_track_command`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from mot_jax import errors
from mot_jax.config_utils import apply_overrides
from mot_jax.data import motchallenge as mc
from mot_jax.errors import ConfigError, DataFormatError, InputError

#: Height in pixels of a person that fills HOG's 64x128 window (16 px margins top and bottom).
HOG_PERSON_HEIGHT = 96.0
# Fractions of the window's width and height that are margin on each side (16/64, 16/128).
_HOG_MARGIN_X, _HOG_MARGIN_Y = 16 / 64, 16 / 128

#: First line of the seqinfo.ini that :func:`detect_sequence` writes: marks a folder as made by
#: it, so that a rerun may overwrite it and a folder of the user's own data is never touched.
MADE_BY = "; written by mot-jax track --detector"


@dataclasses.dataclass(frozen=True)
class HogConfig:
  """Settings of :class:`HogDetector` (``--detector-set key=value`` on the command line)."""
  min_height: float = HOG_PERSON_HEIGHT  # px: frames are resized by 96 / min_height
  min_margin: float = -0.5  # lowest SVM margin kept (score sigmoid(-0.5) = 0.38)
  nms_iou: float = 0.4  # a window overlapping a higher-scored one by more is suppressed
  win_stride: int = 8  # px between windows (a multiple of HOG's 8 px block stride)
  padding: int = 16  # px of border added around the image, so people at its edge are seen
  pyramid_scale: float = 1.05  # size ratio of successive pyramid levels

  def __post_init__(self):
    checks = [("min_height", self.min_height > 0, "> 0"),
              ("nms_iou", 0 < self.nms_iou <= 1, "in (0, 1]"),
              ("win_stride", self.win_stride > 0 and self.win_stride % 8 == 0,
               "a positive multiple of 8"),
              ("padding", self.padding >= 0, ">= 0"),
              ("pyramid_scale", self.pyramid_scale > 1, "> 1"),
              ("min_margin", np.isfinite(self.min_margin), "finite")]
    for key, ok, valid in checks:
      if not ok:
        raise ConfigError(f"hog.{key} must be {valid}, got {getattr(self, key)!r}")


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
  """Greedy non-maximum suppression.

  Args:
    boxes: [n, 4] x, y, w, h.
    scores: [n].
    iou: a box whose IoU with a kept, higher-scored box exceeds this is dropped.

  Returns:
    [k] int64 indices of the kept boxes, highest score first (ties: the earlier box).
  """
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
  x0, y0 = boxes[:, 0], boxes[:, 1]
  x1, y1 = x0 + boxes[:, 2], y0 + boxes[:, 3]
  area = boxes[:, 2] * boxes[:, 3]
  keep = []
  while len(order):
    i, rest = order[0], order[1:]
    keep.append(i)
    iw = np.clip(np.minimum(x1[i], x1[rest]) - np.maximum(x0[i], x0[rest]), 0, None)
    ih = np.clip(np.minimum(y1[i], y1[rest]) - np.maximum(y0[i], y0[rest]), 0, None)
    inter = iw * ih
    union = area[i] + area[rest] - inter
    overlap = np.where(union > 0, inter / np.where(union > 0, union, 1), 0)
    order = rest[overlap <= iou]
  return np.asarray(keep, np.int64)


class HogDetector:
  """OpenCV's HOG people detector with NMS and scores in [0, 1] (module docstring)."""

  name = "hog"

  def __init__(self, cfg: HogConfig = HogConfig()):
    import cv2
    if not hasattr(cv2, "HOGDescriptor"):
      raise errors.RunError(
          f"OpenCV {cv2.__version__} has no cv2.HOGDescriptor (OpenCV 5 moved it to its "
          f"contrib build): install opencv-python-headless < 5 (make venv does)")
    self.cfg = cfg
    self._hog = cv2.HOGDescriptor()
    self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

  def __call__(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Detects people in one frame.

    Args:
      image: [H, W, 3] (or [H, W]) uint8, BGR.

    Returns:
      boxes [n, 4] float64 x, y, w, h (pixels of ``image``), scores [n] float64 in [0, 1],
      highest score first.
    """
    import cv2
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (
        image.ndim == 3 and image.shape[2] not in (1, 3)):
      raise InputError(f"expected a [H, W, 3] uint8 BGR image, got {image.dtype} "
                       f"{list(image.shape)}")
    cfg = self.cfg
    factor = HOG_PERSON_HEIGHT / cfg.min_height
    small = image if factor == 1 else cv2.resize(
        image, None, fx=factor, fy=factor,
        interpolation=cv2.INTER_LINEAR if factor > 1 else cv2.INTER_AREA)
    stride, pad = (cfg.win_stride,) * 2, (cfg.padding,) * 2
    rects, margins = self._hog.detectMultiScale(
        small, hitThreshold=cfg.min_margin, winStride=stride, padding=pad,
        scale=cfg.pyramid_scale, groupThreshold=0)
    if len(rects) == 0:
      return np.zeros((0, 4)), np.zeros(0)
    windows = np.asarray(rects, np.float64).reshape(-1, 4) / factor
    margins = np.asarray(margins, np.float64).reshape(-1)
    keep = nms(windows, margins, cfg.nms_iou)
    windows, margins = windows[keep], margins[keep]
    w, h = windows[:, 2], windows[:, 3]
    boxes = np.column_stack([windows[:, 0] + _HOG_MARGIN_X * w, windows[:, 1] + _HOG_MARGIN_Y * h,
                             (1 - 2 * _HOG_MARGIN_X) * w, (1 - 2 * _HOG_MARGIN_Y) * h])
    return boxes, 1.0 / (1.0 + np.exp(-margins))


#: The built-in detectors by name: (config class, detector class).
DETECTORS = {"hog": (HogConfig, HogDetector)}


def make_detector(name: str, overrides: Sequence[str] = ()) -> Callable:
  """A built-in detector by name with ``key=value`` overrides of its config.

  Raises:
    ConfigError: unknown name, or a bad override (unknown key, wrong type, out of range).
  """
  if name not in DETECTORS:
    raise ConfigError(f"unknown detector {name!r}; built in: {', '.join(sorted(DETECTORS))}")
  cfg_cls, det_cls = DETECTORS[name]
  cfg = apply_overrides(cfg_cls(), overrides)
  return det_cls(cfg)


# ----------------------------------------------------------------------------- sequences

def source_name(source: str | os.PathLike) -> str:
  """The sequence name of a video file (its stem) or a sequence folder (its seqinfo name)."""
  source = Path(source)
  if source.is_file() and source.suffix.lower() in mc.VIDEO_EXTS:
    return source.stem
  return mc.read_seqinfo(source).name


def _video_frames(video: Path) -> tuple[float, Iterator[np.ndarray]]:
  """(frame rate, BGR frames) of a video file, decoded in order."""
  import cv2
  cap = cv2.VideoCapture(str(video))
  if not cap.isOpened():
    raise DataFormatError(video, None, "expected a readable video file")
  fps = cap.get(cv2.CAP_PROP_FPS)

  def frames():
    try:
      while True:
        ok, img = cap.read()
        if not ok:
          return
        yield img
    finally:
      cap.release()

  return (float(fps) if np.isfinite(fps) and fps > 0 else 25.0), frames()


def _link(target: Path, link: Path) -> None:
  """``link`` -> ``target`` as a symbolic link (a copy where links are not allowed)."""
  if link.is_symlink() or link.is_file():
    link.unlink()
  elif link.is_dir():
    raise InputError(f"{link}: expected a link to {target}, found a folder; remove it")
  try:
    link.symlink_to(target.resolve(), target_is_directory=target.is_dir())
  except OSError:
    import shutil
    (shutil.copytree if target.is_dir() else shutil.copy2)(target, link)


def check_destination(source: str | os.PathLike, dest: str | os.PathLike) -> Path:
  """Checks that :func:`detect_sequence` may write ``dest`` (nothing is written).

  Raises:
    ValueError: ``dest`` is the source itself, or a sequence folder it did not make (its
      det/det.txt would be overwritten).
  """
  source, dest = Path(source), Path(dest)
  if dest.exists() and source.exists() and dest.resolve() == source.resolve():
    raise InputError(f"{dest}: the detections folder would be the sequence folder itself "
                     f"(its det/det.txt would be overwritten): choose another --out")
  ini = dest / "seqinfo.ini"
  if ini.is_file() and not ini.read_text(errors="replace").startswith(MADE_BY):
    raise InputError(f"{dest}: a sequence folder that mot-jax track --detector did not write "
                     f"(its det/det.txt would be overwritten): choose another --out")
  if dest.exists() and not dest.is_dir():
    raise InputError(f"{dest}: expected a folder for the detections, got a file")
  return dest


def detect_sequence(source: str | os.PathLike, dest: str | os.PathLike, detector: Callable, *,
                    progress: Callable[[int], None] | None = None) -> Path:
  """Runs a detector on every frame of a video file or sequence folder and writes ``dest`` as a
  MOTChallenge sequence folder that ``mot-jax track``, ``eval`` (with the source's gt) and
  ``render`` read.

  ``dest`` gets ``seqinfo.ini`` (for a video: its name, frame rate, size and decoded frame
  count), ``det/det.txt`` (frame,-1,x,y,w,h,score,-1,-1,-1) and a link to the frames (the
  video file, or the source folder's image folder).

  Args:
    source: a video file (.mp4, .avi, .mkv, .mov) or a sequence folder (its ``img1/`` or video
      is read; its own det/det.txt is ignored).
    dest: the folder to write (see :func:`check_destination`).
    detector: ``image -> (boxes [n, 4] x, y, w, h, scores [n])`` (:func:`make_detector`).
    progress: called with 1 after each frame.

  Returns:
    ``dest`` as a Path.

  Raises:
    DataFormatError: unreadable video or frame, or a video without frames.
    ValueError: see :func:`check_destination`.
  """
  source, dest = Path(source), check_destination(source, dest)
  if source.is_file() and source.suffix.lower() in mc.VIDEO_EXTS:
    rate, frames = _video_frames(source)
    name, frames_at, info = source.stem, source, None
  elif source.is_file():
    raise DataFormatError(source, None, f"expected a video file ({', '.join(mc.VIDEO_EXTS)}) "
                          f"or a sequence folder")
  else:
    info = mc.read_seqinfo(source)
    reader = mc.FrameSource(source, info)
    frames = (reader.read(k) for k in range(1, info.seq_length + 1))
    name, rate = info.name, info.frame_rate
    frames_at = reader.video or reader.image_dir
  lines, size, n = [], None, 0
  for n, image in enumerate(frames, start=1):
    size = size or (image.shape[1], image.shape[0])
    boxes, scores = detector(image)
    lines += [f"{n},-1,{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.5f},-1,-1,-1\n"
              for b, s in zip(np.asarray(boxes).tolist(), np.asarray(scores).tolist())]
    if progress is not None:
      progress(1)
  if n == 0:
    raise DataFormatError(source, None, "expected at least one frame, the video has none")
  dest.mkdir(parents=True, exist_ok=True)
  link = dest / (frames_at.name if info is None or frames_at.is_file() else info.im_dir)
  _link(frames_at, link)
  mc.write_atomic(dest / "det" / "det.txt", "".join(lines))
  im_ext = info.im_ext if info is not None else ".jpg"
  mc.write_atomic(dest / "seqinfo.ini", (
      f"{MADE_BY} {detector_label(detector)} from {source.resolve()}\n[Sequence]\nname={name}\n"
      f"imDir={link.name if link.is_dir() else 'img1'}\nframeRate={rate:g}\nseqLength={n}\n"
      f"imWidth={size[0]}\nimHeight={size[1]}\nimExt={im_ext}\n"))
  return dest


def detector_label(detector: Callable) -> str:
  """``hog min_height=64 ...``: the detector's name and the settings that differ from its
  defaults (written into the seqinfo.ini of :func:`detect_sequence`)."""
  cfg = getattr(detector, "cfg", None)
  name = getattr(detector, "name", type(detector).__name__)
  if cfg is None or not dataclasses.is_dataclass(cfg):
    return name
  default = type(cfg)()
  changed = [f"{f.name}={getattr(cfg, f.name)!r}" for f in dataclasses.fields(cfg)
             if getattr(cfg, f.name) != getattr(default, f.name)]
  return " ".join([name] + changed)
