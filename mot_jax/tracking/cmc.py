"""Camera-motion compensation (CMC): the camera's motion between two frames, applied to every
track's motion state before the prediction (BoT-SORT's GMC, its ``multi_gmc``).

A warp is the 2x3 matrix ``M = [[a, -b, tx], [b, a, ty]]`` of a similarity (rotation, uniform
scale, translation) taking a pixel of frame k-1 to frame k: ``p_k = M[:, :2] @ p_{k-1} +
M[:, 2]``. The host estimates it (NumPy / OpenCV), the jitted step takes it as one [2, 3] input
and calls the motion model's ``warp`` on every slot before ``predict``
(:mod:`mot_jax.contracts`); with ``cmc.method="none"`` the step has no such input and its
compiled code is what it was without CMC.

Two estimators, chosen by ``cmc.method``:

* ``detections`` (every sequence here: MOT17 ships 6 images per sequence): how last frame's
  reported tracks and this frame's confident detections line up, found without the motion
  prior. Each track box is paired with every detection within ``cmc.max_shift`` of the image
  width whose height is within a factor 1.3 of its own; each pair contributes its box's
  top-centre and bottom-centre points, and OpenCV's RANSAC similarity fit
  (``cv2.estimateAffinePartial2D``, its fixed-seed RNG: deterministic) keeps the consensus,
  with a tolerance of ``cmc.inlier_threshold`` median track heights. Wrong pairs are outliers
  (each box has one right partner, or none); the fit is kept only if at least
  ``cmc.min_inliers`` tracks have an inlier pair and the scale changes by less than 15 %
  (and, with ``cmc.prefer_identity``, if the identity lines up fewer tracks within the same
  tolerance), else the warp is the identity (also before the first tracks are reported).
* ``frames`` (a user's video, a sequence with every frame): BoT-SORT's sparse optical flow:
  corners (``cv2.goodFeaturesToTrack``) of frame k-1 downscaled by ``cmc.downscale`` and
  masked outside the detections (the people move, the background is the camera), tracked
  into frame k (``cv2.calcOpticalFlowPyrLK``), then the same RANSAC similarity fit. The
  command line computes it once per sequence before tracking and caches it as a small text
  file (BoT-SORT's GMC files: one row per frame, ``frame m00 m01 m02 m10 m11 m12``) keyed by
  the frames' and detections' paths, sizes and mtimes and the settings: see
  :func:`sequence_warps`.

Why a similarity and not a full affine: the Kalman filter's covariance (motion/kalman.py) keeps
equal, uncorrelated blocks for cx and cy; a similarity maps ``p I`` to ``s^2 p I``, so the warped
state is exact in that layout, where a general affine would couple cx and cy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mot_jax.errors import ConfigError, InputError

METHODS = ("none", "detections", "frames")
IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.float32)
# A track box and a detection can be the same object only if their heights differ by less
# than this factor (detector jitter plus one frame of zoom).
_MAX_HEIGHT_RATIO = 1.3
# A fit that scales by more than this between two frames is taken for a wrong consensus.
_MAX_SCALE_CHANGE = 0.15
# Optical flow: fewer tracked corners than this gives the identity (BoT-SORT needs > 4).
_MIN_FLOW_POINTS = 8
_FLOW_RANSAC_PX = 3.0  # OpenCV's default reprojection threshold, in downscaled pixels
_CACHE_VERSION = "cmc-frames-1"
CACHE_DIR_ENV = "MOT_JAX_CMC_CACHE"

_DETECTION_KEYS = ("max_shift", "inlier_threshold", "min_inliers", "prefer_identity")
_FRAME_KEYS = ("downscale", "max_features")


@dataclasses.dataclass(frozen=True)
class CMCConfig:
  """Camera-motion compensation settings (``cmc.*``; read only with a 2D motion model that has a
  warp, the Kalman filter). The detection estimator's defaults (tolerance 0.05, prefer the
  identity) are what leave-one-sequence-out selection chose in 12 of the 13 folds of
  experiments/sweeps/cmc_2d.py (docs/results/motchallenge.md)."""
  method: str = "none"  # "none", "detections" or "frames" (module docstring)
  # detections: the largest camera shift between two frames, a fraction of the image width
  # (the radius within which a detection may be a track box's partner)
  max_shift: float = 0.1
  # detections: RANSAC's tolerance, a fraction of the median track box height
  inlier_threshold: float = 0.05
  min_inliers: int = 4  # detections: fewer tracks agreeing with the fit give the identity
  # detections: keep the identity unless the fit lines up more tracks than the identity does
  # (a fixed camera's people may move together; the fit would take them for the camera)
  prefer_identity: bool = True
  downscale: int = 2  # frames: the flow runs on the grey frame shrunk by this factor
  max_features: int = 1000  # frames: corners tracked per frame

  def __post_init__(self):
    def need(ok, key, valid):
      if not ok:
        raise ConfigError(f"cmc.{key} must be {valid}, got {getattr(self, key)!r}")

    need(self.method in METHODS, "method", f"one of {METHODS}")
    need(0.0 < self.max_shift <= 1.0, "max_shift", "in (0, 1] (a fraction of the image width)")
    need(self.inlier_threshold > 0, "inlier_threshold", "> 0 (a fraction of a box height)")
    need(self.min_inliers >= 2, "min_inliers", ">= 2 (a similarity needs two boxes' worth)")
    need(self.downscale >= 1, "downscale", ">= 1")
    need(self.max_features >= _MIN_FLOW_POINTS, "max_features", f">= {_MIN_FLOW_POINTS}")


def unread(cfg: CMCConfig) -> dict[str, str]:
  """The ``cmc.*`` fields these settings leave unread, with why."""
  out = {}
  if cfg.method != "detections":
    out.update(dict.fromkeys(_DETECTION_KEYS, "only read with cmc.method='detections'"))
  if cfg.method != "frames":
    out.update(dict.fromkeys(_FRAME_KEYS, "only read with cmc.method='frames'"))
  return out


# ------------------------------------------------------------------------------ estimators

def _fit(src: np.ndarray, dst: np.ndarray, threshold: float):
  """RANSAC similarity fit of points src -> dst [N, 2]: (M [2, 3] float64 or None, inlier
  mask [N] bool)."""
  import cv2
  m, inl = cv2.estimateAffinePartial2D(src.astype(np.float32), dst.astype(np.float32),
                                       method=cv2.RANSAC, ransacReprojThreshold=float(threshold),
                                       maxIters=2000, confidence=0.995, refineIters=10)
  if m is None or inl is None or not np.isfinite(m).all():
    return None, np.zeros(len(src), bool)
  return m, inl.ravel().astype(bool)


def _plausible(m: np.ndarray) -> bool:
  scale = float(np.sqrt(abs(np.linalg.det(m[:, :2]))))
  return abs(scale - 1.0) < _MAX_SCALE_CHANGE


def estimate_from_boxes(prev: np.ndarray, cur: np.ndarray, image_width: float,
                        cfg: CMCConfig) -> tuple[np.ndarray, int]:
  """The warp frame k-1 -> k from how boxes of k-1 and boxes of k line up (no motion prior).

  Args:
    prev: [m, 4] x, y, w, h boxes in frame k-1 (last frame's reported tracks).
    cur: [n, 4] x, y, w, h boxes in frame k (this frame's confident detections).
    image_width: pixels; ``cfg.max_shift`` is a fraction of it.
    cfg: the settings (``max_shift``, ``inlier_threshold``, ``min_inliers``).
  Returns:
    (warp [2, 3] float32, the number of prev boxes with an inlier partner; 0 for the identity).
  """
  prev = np.asarray(prev, np.float64).reshape(-1, 4)
  cur = np.asarray(cur, np.float64).reshape(-1, 4)
  if min(len(prev), len(cur)) < cfg.min_inliers:
    return IDENTITY, 0
  pc = prev[:, :2] + prev[:, 2:] / 2
  cc = cur[:, :2] + cur[:, 2:] / 2
  dist = np.linalg.norm(cc[None] - pc[:, None], axis=2)  # [m, n]
  ratio = np.abs(np.log(cur[None, :, 3] / prev[:, None, 3]))
  i, j = np.nonzero((dist <= cfg.max_shift * image_width) & (ratio <= np.log(_MAX_HEIGHT_RATIO)))
  if len(np.unique(i)) < cfg.min_inliers:
    return IDENTITY, 0
  # Two points per candidate pair: the top and bottom centres (a pair alone fixes translation
  # and scale; its rotation is 0, an axis-aligned box has no other).
  def ends(c, h):
    return np.concatenate([c - np.stack([np.zeros_like(h), h / 2], 1),
                           c + np.stack([np.zeros_like(h), h / 2], 1)])
  src, dst = ends(pc[i], prev[i, 3]), ends(cc[j], cur[j, 3])
  tol = cfg.inlier_threshold * float(np.median(prev[:, 3]))
  m, inl = _fit(src, dst, tol)
  if m is None:
    return IDENTITY, 0
  k = len(i)
  both = inl[:k] & inl[k:]
  agree = len(np.unique(i[both]))
  if agree < cfg.min_inliers or not _plausible(m):
    return IDENTITY, 0
  if cfg.prefer_identity:
    still = np.linalg.norm(dst - src, axis=1) <= tol
    if len(np.unique(i[still[:k] & still[k:]])) >= agree:
      return IDENTITY, 0
  return m.astype(np.float32), agree


def grey_frame(image: np.ndarray, downscale: int) -> np.ndarray:
  """The grey frame the flow runs on, shrunk by ``downscale`` (area interpolation)."""
  import cv2
  grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
  if downscale > 1:
    h, w = grey.shape
    grey = cv2.resize(grey, (max(1, w // downscale), max(1, h // downscale)),
                      interpolation=cv2.INTER_AREA)
  return grey


def background_mask(shape, boxes: np.ndarray, downscale: int) -> np.ndarray:
  """[h, w] uint8 mask of the downscaled frame: 255 outside the boxes (x, y, w, h in full-size
  pixels) and a 2 % border, 0 on them."""
  h, w = shape
  mask = np.zeros((h, w), np.uint8)
  mask[int(0.02 * h):int(0.98 * h), int(0.02 * w):int(0.98 * w)] = 255
  for x, y, bw, bh in np.asarray(boxes, np.float64).reshape(-1, 4) / downscale:
    y0, y1 = max(0, int(y)), max(0, int(np.ceil(y + bh)))
    x0, x1 = max(0, int(x)), max(0, int(np.ceil(x + bw)))
    mask[y0:y1, x0:x1] = 0
  return mask


def estimate_from_frames(prev_grey: np.ndarray, prev_boxes: np.ndarray, grey: np.ndarray,
                         cfg: CMCConfig) -> tuple[np.ndarray, int]:
  """The warp frame k-1 -> k by sparse optical flow (BoT-SORT's ``sparseOptFlow``).

  Args:
    prev_grey, grey: frames k-1 and k from :func:`grey_frame` (same ``cfg.downscale``).
    prev_boxes: [m, 4] x, y, w, h full-size boxes of frame k-1 (its detections): masked out.
  Returns:
    (warp [2, 3] float32 in full-size pixels, the number of inlier corners; 0: the identity).
  """
  import cv2
  if prev_grey.shape != grey.shape:
    raise InputError(f"image: {grey.shape[::-1]} after downscaling, the previous frame was "
                     f"{prev_grey.shape[::-1]}: every frame of a sequence has one size")
  mask = background_mask(prev_grey.shape, prev_boxes, cfg.downscale)
  pts = cv2.goodFeaturesToTrack(prev_grey, maxCorners=cfg.max_features, qualityLevel=0.01,
                                minDistance=1, blockSize=3, mask=mask)
  if pts is None or len(pts) < _MIN_FLOW_POINTS:
    return IDENTITY, 0
  nxt, status, _ = cv2.calcOpticalFlowPyrLK(prev_grey, grey, pts, None)
  good = status.ravel() == 1
  if good.sum() < _MIN_FLOW_POINTS:
    return IDENTITY, 0
  m, inl = _fit(pts.reshape(-1, 2)[good], nxt.reshape(-1, 2)[good], _FLOW_RANSAC_PX)
  if m is None or inl.sum() < _MIN_FLOW_POINTS or not _plausible(m):
    return IDENTITY, 0
  m = m.copy()
  m[:, 2] *= cfg.downscale  # the translation back in full-size pixels
  return m.astype(np.float32), int(inl.sum())


# ------------------------------------------------------------------------------ in the tracker

@dataclasses.dataclass(frozen=True)
class Compensator:
  """The host side of CMC in :meth:`Tracker.step`: what a frame leaves for the next one, and the
  next one's warp.

  Attributes:
    method: ``detections`` or ``frames``.
    needs_image: ``estimate`` reads the frame's pixels.
    estimate: ``(memory, boxes [n, 4] user, scores [n], image or None, image_width) -> warp
      [2, 3] float32``; ``memory`` is None on a sequence's first frame (the identity).
    remember: ``(boxes [n, 4], scores [n], track_boxes [t, 4], image or None) -> memory`` for the
      next frame (detections: the reported tracks; frames: the grey frame and its boxes).
  """
  method: str
  needs_image: bool
  estimate: Callable
  remember: Callable


def make_compensator(cfg: CMCConfig, det_score_threshold: float) -> Compensator | None:
  """The compensator ``cfg`` describes (None for ``method="none"``)."""
  if cfg.method == "none":
    return None
  if cfg.method == "detections":
    def estimate(memory, boxes, scores, image, width):
      del image
      if memory is None:
        return IDENTITY
      confident = np.asarray(scores) >= det_score_threshold
      return estimate_from_boxes(memory, np.asarray(boxes)[confident], width, cfg)[0]

    def remember(boxes, scores, track_boxes, image):
      del boxes, scores, image
      return np.asarray(track_boxes, np.float64).reshape(-1, 4)

    return Compensator("detections", False, estimate, remember)

  def estimate_frames(memory, boxes, scores, image, width):
    del boxes, scores, width
    if memory is None:
      return IDENTITY
    return estimate_from_frames(memory[0], memory[1], grey_frame(image, cfg.downscale), cfg)[0]

  def remember_frames(boxes, scores, track_boxes, image):
    del scores, track_boxes
    return grey_frame(image, cfg.downscale), np.asarray(boxes, np.float64).reshape(-1, 4)

  return Compensator("frames", True, estimate_frames, remember_frames)


# ------------------------------------------------------------------------------ per sequence

def cache_dir() -> Path:
  """``$MOT_JAX_CMC_CACHE``, else ``$XDG_CACHE_HOME/mot_jax/cmc`` (``~/.cache``)."""
  if os.environ.get(CACHE_DIR_ENV):
    return Path(os.environ[CACHE_DIR_ENV])
  base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
  return Path(base) / "mot_jax" / "cmc"


def _stamp(path: Path) -> str:
  st = path.stat()
  return f"{path.resolve()}|{st.st_size}|{st.st_mtime_ns}"


def frame_files(source) -> list[Path]:
  """The files a :class:`~mot_jax.data.motchallenge.FrameSource` decodes (a video, or one image
  per frame)."""
  if source.video is not None:
    return [source.video]
  return [source._image_path(k) for k in range(1, source.info.seq_length + 1)]


def check_frames(seq) -> None:
  """A sequence has an image for every frame, or a ConfigError says how many it has."""
  source = seq.frames()
  missing = [k for k in range(1, seq.info.seq_length + 1) if not source.has_frame(k)]
  if missing:
    have = seq.info.seq_length - len(missing)
    raise ConfigError(f"{seq.root}: cmc.method='frames' reads every frame, and this sequence "
                      f"has images for {have} of its {seq.info.seq_length} frames (first "
                      f"missing: {missing[0]}); use cmc.method=detections")


def sequence_warps(seq, cfg: CMCConfig, *, cache: Path | None = None) -> tuple[np.ndarray, dict]:
  """The frame-based warps of a whole MOTChallenge sequence, computed once and cached.

  Frame k's warp (frames 1..N; frame 1's is the identity) maps frame k-1 to k, masking
  frame k-1's detections (every det.txt row of that frame). The cache file
  ``<cache>/<name>-<key>.txt`` holds one row per frame (``frame m00 m01 m02 m10 m11 m12``);
  the key hashes the frame files' and det.txt's paths, sizes and mtimes and the frame
  settings, so a changed file or setting recomputes it.

  Returns:
    (warps [N, 2, 3] float32, {"path": the cache file, "cached": whether it was read,
    "seconds": the estimation time (0 when read), "frames": N}).
  Raises:
    ConfigError: the sequence lacks images (:func:`check_frames`).
  """
  import time
  check_frames(seq)
  source = seq.frames()
  files = frame_files(source)
  key = hashlib.sha1("\n".join(
      [_CACHE_VERSION, f"downscale={cfg.downscale}", f"max_features={cfg.max_features}"]
      + [_stamp(Path(seq.det.path))] + [_stamp(p) for p in files]).encode()).hexdigest()[:16]
  path = (cache or cache_dir()) / f"{seq.name}-{key}.txt"
  n = seq.info.seq_length
  if path.is_file():
    try:
      rows = np.loadtxt(path, ndmin=2)
    except ValueError:
      rows = np.zeros((0, 7))
    if rows.shape == (n, 7) and np.array_equal(rows[:, 0], np.arange(1, n + 1)):
      return rows[:, 1:].reshape(n, 2, 3).astype(np.float32), {
          "path": path, "cached": True, "seconds": 0.0, "frames": n}
  bounds = np.searchsorted(seq.det.frame, np.arange(1, n + 2))
  warps = np.tile(IDENTITY, (n, 1, 1))
  t0 = time.perf_counter()
  prev = None
  try:
    for k in range(1, n + 1):
      grey = grey_frame(source.read(k), cfg.downscale)
      if prev is not None:
        warps[k - 1] = estimate_from_frames(prev[0], prev[1], grey, cfg)[0]
      prev = (grey, seq.det.boxes[bounds[k - 1]:bounds[k]])
  finally:
    source.close()
  seconds = time.perf_counter() - t0
  from mot_jax.data.motchallenge import write_atomic
  text = "".join(f"{k} " + " ".join(f"{v:.9g}" for v in warps[k - 1].ravel()) + "\n"
                 for k in range(1, n + 1))
  write_atomic(path, text)
  return warps, {"path": path, "cached": False, "seconds": seconds, "frames": n}


def with_warps(frames, warps: np.ndarray):
  """The frames of ``Sequence.iter_frames`` with each frame's warp attached
  (:class:`~mot_jax.tracking.types.Frame`'s ``warp``)."""
  from mot_jax.tracking.types import Frame
  for k, f in enumerate(frames):
    f = f if isinstance(f, Frame) else Frame(*f)
    yield f._replace(warp=warps[k])


def as_warp(warp: Any) -> np.ndarray:
  """A user's warp as a finite [2, 3] float32 array, or an InputError."""
  m = np.asarray(warp, np.float32)
  if m.shape != (2, 3) or not np.isfinite(m).all():
    raise InputError(f"warp: expected a finite [2, 3] matrix (frame k-1 -> k pixels), got "
                     f"{list(m.shape)}" + ("" if m.shape != (2, 3) else " with non-finite values"))
  return m
