"""KITTI ground-truth 3D tracklets, scene windows grouped by frame, and detector-like noise.

A *tracklet* is one object's 3D boxes (x, y, z, h, w, l, ry) over consecutive frames of a
KITTI tracking label_02 file, cut at every gap in its labels; every type with a 3D box is kept
(DontCare has none), with "Person" and "Person_sitting" counted as Pedestrian (:data:`CLASSES`).
Training and evaluation split by sequence (AB3DMOT's ``train.seqmap`` / ``val.seqmap``).

Eq. 9 of the paper penalises overlaps between the predicted boxes of all objects of a frame, so
training data are *scene windows*: L + 1 consecutive frames of one sequence with every
tracklet that has at least two labelled frames inside them, as a fixed [K, L + 1] grid (K
object slots, padded; ``valid`` marks the labelled cells). An object may start or end inside
the window; the model is born on its first observed frame there (see
:func:`mot_jax.motion.bev_lstm.rollout`).

:func:`augment` (JAX, inside the jitted train step) turns the true boxes into detector-like
observations: some windows stay clean, the others get Gaussian jitter of a per-window level on
the centre, the sizes (relative) and the heading, and frames are dropped (iid and in runs) so
that the model learns to coast.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.data import kitti, resolve_data_root
from mot_jax.data.tracklets import split_runs
from mot_jax.errors import InputError

CLASSES = ("Car", "Van", "Truck", "Pedestrian", "Cyclist", "Tram", "Misc")
CLASS_ALIASES = {"Person": "Pedestrian", "Person_sitting": "Pedestrian"}
LABEL_DIR = "KITTI/tracking/training/label_02"


def class_index(kitti_type: str) -> int:
  """Index into :data:`CLASSES` of a KITTI type (ValueError for DontCare / unknown types)."""
  name = CLASS_ALIASES.get(kitti_type, kitti_type)
  if name not in CLASSES:
    raise InputError(f"KITTI type {kitti_type!r} has no 3D class (classes: {CLASSES})")
  return CLASSES.index(name)


@dataclasses.dataclass(frozen=True)
class Tracklet3D:
  """One object's 3D boxes over consecutive frames."""
  boxes: np.ndarray  # [n, 7] float64 (x, y, z, h, w, l, ry)
  cls: int  # index into CLASSES
  seq: str
  track_id: int
  first_frame: int

  @property
  def frames(self) -> np.ndarray:
    return self.first_frame + np.arange(len(self.boxes))


@dataclasses.dataclass(frozen=True)
class SceneWindows:
  """N scene windows of K object slots x (L + 1) frames."""
  boxes: np.ndarray  # [N, K, L + 1, 7] float32 true boxes (padding: a copy of a valid box)
  valid: np.ndarray  # [N, K, L + 1] bool: labelled cells
  cls: np.ndarray  # [N, K] int32
  seq: np.ndarray  # [N] str: sequence of each window
  start: np.ndarray  # [N] int64: its first frame
  # One source for tracklets.WindowSampler (which weighs sources).
  source: np.ndarray = dataclasses.field(default=None)  # [N] int32 zeros
  sources: tuple[str, ...] = ("kitti",)

  def __post_init__(self):
    if self.source is None:
      object.__setattr__(self, "source", np.zeros(len(self.boxes), np.int32))

  def __len__(self) -> int:
    return len(self.boxes)

  def take(self, idx: np.ndarray) -> dict[str, np.ndarray]:
    return {"boxes": self.boxes[idx], "valid": self.valid[idx], "cls": self.cls[idx]}


@dataclasses.dataclass(frozen=True)
class Data3DConfig:
  """Sequences, window shape and augmentation of the BEV LSTM's training data."""
  train_seqmap: str = "KITTI/tracking/splits/train.seqmap"
  val_seqmap: str = "KITTI/tracking/splits/val.seqmap"
  window_len: int = 10  # L predicted steps per window (L + 1 frames)
  window_stride: int = 5
  min_len: int = 2  # shortest tracklet kept
  max_objects: int = 0  # K object slots; 0 = the most objects of any window (nothing dropped)
  # Augmentation (see `augment`); noise std = level x these, level ~ U(0, 1) per window.
  p_clean: float = 0.3
  jitter_position: float = 0.3  # metres (x, y, z)
  jitter_size: float = 0.05  # relative (h, w, l)
  jitter_heading: float = 0.1  # radians
  p_drop: float = 0.05  # iid missed-frame probability
  p_gap: float = 0.25  # probability that a window holds one run of missed frames per object
  max_gap: int = 4

  def __post_init__(self):
    if self.window_len < 1 or self.window_stride < 1:
      raise InputError(f"data.window_len and data.window_stride must be >= 1, got "
                       f"{self.window_len}, {self.window_stride}")
    if self.min_len < 2:
      raise InputError(f"data.min_len must be >= 2 (one prediction), got {self.min_len}")
    for name in ("p_clean", "p_drop", "p_gap"):
      if not 0 <= getattr(self, name) <= 1:
        raise InputError(f"data.{name} must be in [0, 1], got {getattr(self, name)}")


def kitti_tracklets3d(label_path: str | os.PathLike, min_len: int = 2) -> list[Tracklet3D]:
  """Tracklets of one KITTI label_02 file: every type with a 3D box, cut at label gaps."""
  labels = kitti.read_labels(label_path)
  labels = labels.select(labels.type != "DontCare")
  seq = Path(label_path).stem
  boxes = np.concatenate([labels.loc, labels.dims, labels.rot_y[:, None]], axis=1)
  out = []
  for tid in np.unique(labels.ids):
    rows = np.nonzero(labels.ids == tid)[0]
    rows = rows[np.argsort(labels.frame[rows], kind="stable")]
    frames = labels.frame[rows]
    keep = np.concatenate([[True], np.diff(frames) != 0])  # duplicate (frame, id): the first
    rows, frames = rows[keep], frames[keep]
    # A track keeps one type; take its most frequent one.
    types, counts = np.unique(labels.type[rows], return_counts=True)
    cls = class_index(str(types[np.argmax(counts)]))
    for first, run in split_runs(frames, boxes[rows], min_len):
      out.append(Tracklet3D(run.astype(np.float64), cls, seq, int(tid), first))
  return out


def load_tracklets3d(data_root: str | os.PathLike | None, seqmap: str,
                     min_len: int = 2) -> list[Tracklet3D]:
  """All tracklets of the sequences in ``<data_root>/<seqmap>``."""
  root = resolve_data_root(data_root)
  out = []
  for seq in kitti.read_seqmap(root / seqmap):
    out += kitti_tracklets3d(root / LABEL_DIR / f"{seq}.txt", min_len)
  return out


def make_scene_windows(tracklets: list[Tracklet3D], window_len: int, stride: int,
                       max_objects: int = 0) -> SceneWindows:
  """Cuts each sequence into windows of window_len + 1 frames, starting every ``stride``.

  Every tracklet with at least two frames inside a window is one object slot of it; a
  sequence's last window ends on its last labelled frame.

  Args:
    tracklets: tracklets of any number of sequences.
    window_len: L (predicted steps per window).
    stride: frames between window starts.
    max_objects: K; 0 = the largest object count of any window.

  Raises:
    ValueError: no windows, or a window with more than ``max_objects`` objects.
  """
  n_frames = window_len + 1
  by_seq: dict[str, list[Tracklet3D]] = {}
  for tr in tracklets:
    by_seq.setdefault(tr.seq, []).append(tr)
  windows = []  # (seq, start, [(tracklet, offset into the tracklet, first slot frame)])
  for seq in sorted(by_seq):
    trs = by_seq[seq]
    last = max(t.first_frame + len(t.boxes) - 1 for t in trs)
    starts = list(range(0, max(last - window_len, 0) + 1, stride))
    if starts[-1] + window_len < last:
      starts.append(last - window_len)
    for s in starts:
      objs = []
      for tr in trs:
        lo = max(s, tr.first_frame)
        hi = min(s + window_len, tr.first_frame + len(tr.boxes) - 1)
        if hi - lo + 1 >= 2:
          objs.append((tr, lo, hi))
      if objs:
        windows.append((seq, s, objs))
  if not windows:
    raise InputError("no tracklets to cut into scene windows")
  most = max(len(o) for _, _, o in windows)
  k = max_objects or most
  if most > k:
    raise InputError(f"a window holds {most} objects, more than data.max_objects={k} "
                     "(0 = size to the data)")
  n = len(windows)
  boxes = np.zeros((n, k, n_frames, 7), np.float32)
  valid = np.zeros((n, k, n_frames), bool)
  cls = np.zeros((n, k), np.int32)
  for w, (seq, s, objs) in enumerate(windows):
    for j, (tr, lo, hi) in enumerate(objs):
      seg = tr.boxes[lo - tr.first_frame:hi - tr.first_frame + 1]
      a, b = lo - s, hi - s + 1
      boxes[w, j, a:b] = seg
      boxes[w, j, :a] = seg[0]  # padding keeps every cell a finite, sensible box
      boxes[w, j, b:] = seg[-1]
      valid[w, j, a:b] = True
      cls[w, j] = tr.cls
    for j in range(len(objs), k):
      boxes[w, j] = _PAD_BOX
  return SceneWindows(boxes=boxes, valid=valid, cls=cls,
                      seq=np.asarray([w[0] for w in windows]),
                      start=np.asarray([w[1] for w in windows], np.int64))


# An empty slot: a small box far behind the camera (overlaps nothing, finite everywhere).
_PAD_BOX = np.array([0.0, 0.0, -1000.0, 1.5, 1.6, 3.9, 0.0], np.float32)


def wrap_angle(theta, xp=np):
  """theta mapped to [-pi, pi)."""
  return xp.mod(theta + np.pi, 2 * np.pi) - np.pi


def true_deltas(windows: SceneWindows) -> np.ndarray:
  """Per-frame deltas (heading wrapped) of consecutive labelled cells -> [M, 7]."""
  d = np.diff(windows.boxes.astype(np.float64), axis=2)
  d[..., 6] = wrap_angle(d[..., 6])
  ok = windows.valid[..., 1:] & windows.valid[..., :-1]
  return d[ok]


def augment(key: jax.Array, boxes: jax.Array, valid: jax.Array, cfg: Data3DConfig):
  """Detector-like observations of a batch of scene windows.

  Args:
    key: PRNG key.
    boxes: [B, K, L + 1, 7] true boxes.
    valid: [B, K, L + 1] labelled cells.
    cfg: augmentation settings.

  Returns:
    (obs [B, K, L + 1, 7] observed boxes, seen [B, K, L + 1] bool: labelled and not dropped).
  """
  b, k, n, _ = boxes.shape
  keys = jax.random.split(key, 7)
  clean = jax.random.uniform(keys[0], (b, 1, 1, 1)) < cfg.p_clean
  level = jnp.where(clean, 0.0, jax.random.uniform(keys[1], (b, 1, 1, 1)))
  std = jnp.concatenate([jnp.full(3, cfg.jitter_position), cfg.jitter_size * jnp.ones(3),
                         jnp.full(1, cfg.jitter_heading)])
  noise = jax.random.normal(keys[2], boxes.shape) * level * std
  size_noise = boxes[..., 3:6] * noise[..., 3:6]  # relative
  noisy = jnp.concatenate([boxes[..., :3] + noise[..., :3],
                           jnp.maximum(boxes[..., 3:6] + size_noise, 0.1),
                           wrap_angle(boxes[..., 6:] + noise[..., 6:], jnp)], axis=-1)
  obs = jnp.where(clean, boxes, noisy)  # clean windows: the exact boxes
  t = jnp.arange(n)
  drop = jax.random.uniform(keys[3], (b, k, n)) < cfg.p_drop
  has_gap = jax.random.uniform(keys[4], (b, k, 1)) < cfg.p_gap
  start = jax.random.randint(keys[5], (b, k, 1), 1, max(n, 2))
  length = jax.random.randint(keys[6], (b, k, 1), 1, cfg.max_gap + 1)
  gap = has_gap & (t >= start) & (t < start + length)
  return obs, valid & ~(drop | gap)
