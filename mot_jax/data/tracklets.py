"""Ground-truth tracklets, fixed-length training windows and detector-like augmentation.

A *tracklet* is one object's boxes over consecutive frames, (cx, cy, w, h) in pixels, cut at
every gap in its ground truth. Training and evaluation only ever split **by sequence**
(:class:`DataConfig` lists the sequences of each side), so every held-out number comes from
sequences the model never saw.

Sources (``../shared/data``):

* MOT17: gt rows with conf == 1 and class 1 (pedestrians).
* MOT15: gt rows with flag == 1 (all pedestrians). ``KITTI-13`` and ``KITTI-17`` are KITTI
  tracking sequences 0013 (in KITTI ``val.seqmap``) and 0017 (in ``train.seqmap``), so they sit
  on the same side of the split as their KITTI originals.
* KITTI tracking label_02 2D boxes of every type except DontCare and Misc, sequences from
  AB3DMOT's ``train.seqmap`` / ``val.seqmap``.

Windows hold ``L + 1`` true boxes; the model is initialised on box 0 and predicts boxes
1..L (see :func:`mot_jax.motion.lstm.rollout`). Augmentation (:func:`augment`, in JAX so it runs
inside the jitted train step) turns the true boxes into detector-like observations: some
windows stay clean (confidence 1), the rest get a per-step confidence and Gaussian jitter whose
size grows as the confidence falls, and frames are dropped (iid and in runs, like an occlusion),
which the model sees as missed frames and must coast over.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.boxes import xywh_to_cxcywh, xyxy_to_cxcywh
from mot_jax.data import kitti, motchallenge, resolve_data_root
from mot_jax.errors import InputError

# KITTI image sizes vary slightly by sequence (1224..1242 x 370..376); only sequence 0001 has
# PNGs here, so the usual 1242 x 375 is used for every sequence. Deltas are normalised by it,
# so a 1.5 % size error changes normalised deltas by 1.5 %, far below their spread.
KITTI_IMAGE_SIZE = (1242.0, 375.0)
KITTI_SKIP_TYPES = ("DontCare", "Misc")


@dataclasses.dataclass(frozen=True)
class Tracklet:
  """One object's boxes over consecutive frames."""
  boxes: np.ndarray  # [n, 4] float64 cx, cy, w, h (pixels)
  image_size: tuple[float, float]  # (W, H) pixels
  source: str  # dataset name: "mot17", "mot15", "kitti"
  name: str  # "<sequence>:<track id>:<first frame>"


@dataclasses.dataclass(frozen=True)
class Windows:
  """N fixed-length windows of L + 1 boxes (padded at the end with ``valid`` False)."""
  boxes: np.ndarray  # [N, L + 1, 4] float32 cx, cy, w, h (pixels)
  valid: np.ndarray  # [N, L + 1] bool
  image_size: np.ndarray  # [N, 2] float32 (W, H)
  source: np.ndarray  # [N] int32 index into ``sources``
  sources: tuple[str, ...] = ()

  def __len__(self) -> int:
    return len(self.boxes)

  def take(self, idx: np.ndarray) -> dict[str, np.ndarray]:
    return {"boxes": self.boxes[idx], "valid": self.valid[idx],
            "image_size": self.image_size[idx]}


@dataclasses.dataclass(frozen=True)
class DataConfig:
  """Which sequences train and which are held out, window shape, and augmentation."""
  mot17_train: tuple[str, ...] = ("MOT17-02-FRCNN", "MOT17-04-FRCNN", "MOT17-05-FRCNN")
  mot17_val: tuple[str, ...] = ("MOT17-10-FRCNN", "MOT17-13-FRCNN")
  mot15_train: tuple[str, ...] = ("ADL-Rundle-6", "ETH-Bahnhof", "KITTI-17", "PETS09-S2L1",
                                  "Venice-2")
  mot15_val: tuple[str, ...] = ("ETH-Sunnyday", "KITTI-13", "TUD-Campus")
  kitti_train_seqmap: str = "KITTI/tracking/splits/train.seqmap"
  kitti_val_seqmap: str = "KITTI/tracking/splits/val.seqmap"
  # Sampling weight of each source's windows (a source's windows share its weight equally), so
  # the 100k-row MOT17-04 does not drown KITTI.
  source_weights: tuple[tuple[str, float], ...] = (("mot17", 1.0), ("mot15", 0.5),
                                                    ("kitti", 1.0))
  window_len: int = 20  # L predicted steps per window (L + 1 boxes)
  window_stride: int = 5
  min_len: int = 2  # shortest tracklet kept (one prediction)
  # Augmentation (see `augment`).
  p_clean: float = 0.3  # windows left exact, confidence 1
  conf_min: float = 0.3  # noisy windows draw confidence ~ U(conf_min, 1) per step
  jitter: float = 0.1  # jitter std = (jitter_floor + jitter * (1 - conf)) * (w, h, w, h)
  # Jitter std at confidence 1 (fraction of the box size); 0 = exact confident boxes. Real
  # detections are not: matched MOT17 FRCNN boxes with score >= 0.95 are off their gt by
  # std 4 % (cx / w) to 7 % (h / h), MOT15's by 4-24 % (issue 10).
  jitter_floor: float = 0.0
  p_drop: float = 0.05  # iid missed-frame probability
  p_gap: float = 0.25  # probability that a window holds one run of missed frames
  max_gap: int = 8  # longest such run


def split_runs(frames: np.ndarray, boxes: np.ndarray, min_len: int) -> list[tuple[int, np.ndarray]]:
  """Cuts one object's rows (sorted by frame) at every frame gap; keeps runs >= min_len."""
  if len(frames) == 0:
    return []
  cuts = np.nonzero(np.diff(frames) != 1)[0] + 1
  starts = np.concatenate([[0], cuts])
  ends = np.concatenate([cuts, [len(frames)]])
  return [(int(frames[s]), boxes[s:e]) for s, e in zip(starts, ends) if e - s >= min_len]


def _group_tracklets(frame, ids, boxes_cxcywh, image_size, source, seq, min_len):
  out = []
  order = np.lexsort((frame, ids))
  frame, ids, boxes_cxcywh = frame[order], ids[order], boxes_cxcywh[order]
  bounds = np.nonzero(np.diff(ids))[0] + 1
  for s, e in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(ids)]])):
    f, b = frame[s:e], boxes_cxcywh[s:e]
    # Duplicate (frame, id) rows would make a zero-length step; keep the first of each.
    keep = np.concatenate([[True], np.diff(f) != 0])
    for first, run in split_runs(f[keep], b[keep], min_len):
      out.append(Tracklet(run.astype(np.float64), image_size, source,
                          f"{seq}:{int(ids[s])}:{first}"))
  return out


def mot_tracklets(seq_dir: str | os.PathLike, source: str, min_len: int = 2) -> list[Tracklet]:
  """Tracklets of one MOTChallenge sequence: evaluated pedestrian rows (conf 1, class 1)."""
  seq = motchallenge.load_sequence(seq_dir, need_det=False, need_gt=True)
  gt = seq.gt
  keep = (gt.conf == 1) & (gt.cls == 1)
  size = (float(seq.info.im_width), float(seq.info.im_height))
  return _group_tracklets(gt.frame[keep], gt.ids[keep], xywh_to_cxcywh(gt.boxes[keep]), size,
                          source, seq.name, min_len)


def kitti_tracklets(label_path: str | os.PathLike, min_len: int = 2) -> list[Tracklet]:
  """Tracklets of one KITTI tracking label_02 file (every type but DontCare and Misc)."""
  labels = kitti.read_labels(label_path)
  keep = ~np.isin(labels.type, KITTI_SKIP_TYPES)
  return _group_tracklets(labels.frame[keep], labels.ids[keep],
                          xyxy_to_cxcywh(labels.box2d[keep]), KITTI_IMAGE_SIZE, "kitti",
                          Path(label_path).stem, min_len)


def load_tracklets(data_root: str | os.PathLike | None, cfg: DataConfig,
                   split: str) -> dict[str, list[Tracklet]]:
  """All tracklets of one side of the split, by source.

  Args:
    data_root: the shared data folder (see :func:`resolve_data_root`).
    cfg: sequence lists.
    split: "train" or "val".

  Returns:
    {"mot17": [...], "mot15": [...], "kitti": [...]} (sources with no sequences are absent).
  """
  if split not in ("train", "val"):
    raise InputError(f"split must be 'train' or 'val', got {split!r}")
  root = resolve_data_root(data_root)
  out: dict[str, list[Tracklet]] = {}
  for source, seqs in (("mot17", getattr(cfg, f"mot17_{split}")),
                       ("mot15", getattr(cfg, f"mot15_{split}"))):
    bench = "MOT17" if source == "mot17" else "MOT15"
    tracks = []
    for seq in seqs:
      tracks += mot_tracklets(root / bench / "train" / seq, source, cfg.min_len)
    if tracks:
      out[source] = tracks
  seqmap = getattr(cfg, f"kitti_{split}_seqmap")
  if seqmap:
    tracks = []
    for seq in kitti.read_seqmap(root / seqmap):
      tracks += kitti_tracklets(root / "KITTI/tracking/training/label_02" / f"{seq}.txt",
                                cfg.min_len)
    if tracks:
      out["kitti"] = tracks
  return out


def make_windows(tracklets: dict[str, list[Tracklet]], window_len: int,
                 stride: int) -> Windows:
  """Cuts tracklets into windows of window_len + 1 boxes, starting every ``stride`` frames.

  A tracklet shorter than a window gives one window padded by repeating its last box
  (``valid`` False there); a longer one also gets a window ending on its last box, so no
  frame is left out.
  """
  n_box = window_len + 1
  boxes, valid, sizes, srcs = [], [], [], []
  sources = tuple(tracklets)
  for si, source in enumerate(sources):
    for tr in tracklets[source]:
      n = len(tr.boxes)
      starts = list(range(0, max(n - n_box, 0) + 1, stride))
      if n > n_box and starts[-1] != n - n_box:
        starts.append(n - n_box)
      for s in starts:
        chunk = tr.boxes[s:s + n_box]
        m = len(chunk)
        pad = np.repeat(chunk[-1:], n_box - m, axis=0)
        boxes.append(np.concatenate([chunk, pad]))
        valid.append(np.arange(n_box) < m)
        sizes.append(tr.image_size)
        srcs.append(si)
  if not boxes:
    raise InputError("no tracklets to cut into windows")
  return Windows(boxes=np.asarray(boxes, np.float32), valid=np.asarray(valid, bool),
                 image_size=np.asarray(sizes, np.float32), source=np.asarray(srcs, np.int32),
                 sources=sources)


def true_deltas(windows: Windows, norm: str = "image") -> np.ndarray:
  """Normalised per-frame deltas of valid steps -> [M, 4].

  ``norm`` "image": (d cx / W, d cy / H, d w / W, d h / H); "box": divided by (w, h, w, h) of
  the step's first box instead (``LSTMConfig.delta_norm``).
  """
  if norm not in ("image", "box"):
    raise InputError(f"model.delta_norm must be 'image' or 'box', got {norm!r}")
  if norm == "image":
    d = np.diff(windows.boxes, axis=1) / np.tile(windows.image_size, 2)[:, None, :]
  else:
    wh = np.maximum(windows.boxes[:, :-1, 2:], 1.0)
    d = np.diff(windows.boxes, axis=1) / np.concatenate([wh, wh], axis=-1)
  ok = windows.valid[:, 1:] & windows.valid[:, :-1]
  return d[ok]


class WindowSampler:
  """Draws batches of window indices; batch ``step`` depends only on (seed, step).

  Each source gets the probability mass of its weight in ``DataConfig.source_weights``, shared
  equally by its windows. A deterministic batch per step makes a resumed run draw exactly the
  batches the uninterrupted run would have drawn.
  """

  def __init__(self, windows: Windows, weights: tuple[tuple[str, float], ...], seed: int):
    w = dict(weights)
    unknown = set(windows.sources) - set(w)
    if unknown:
      raise InputError(f"no sampling weight for sources {sorted(unknown)}; "
                       f"data.source_weights has {sorted(w)}")
    counts = np.bincount(windows.source, minlength=len(windows.sources))
    per_source = np.asarray([w[s] for s in windows.sources], np.float64)
    p = per_source[windows.source] / counts[windows.source]
    if not p.sum() > 0:
      raise InputError("data.source_weights gives every window zero weight")
    self.cdf = np.cumsum(p / p.sum())
    self.windows = windows
    self.seed = seed

  def indices(self, step: int, batch_size: int) -> np.ndarray:
    """The window indices [batch_size] of training step ``step``."""
    return self.draw(np.random.default_rng([self.seed, step]), batch_size)

  def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
    idx = np.searchsorted(self.cdf, rng.random(n) * self.cdf[-1], side="right")
    return np.minimum(idx, len(self.cdf) - 1)

  def batch(self, step: int, batch_size: int) -> dict[str, np.ndarray]:
    return self.windows.take(self.indices(step, batch_size))


def augment(key: jax.Array, boxes: jax.Array, cfg: DataConfig):
  """Detector-like observations of a batch of windows.

  Args:
    key: PRNG key.
    boxes: [B, L + 1, 4] true boxes cx, cy, w, h (pixels).
    cfg: augmentation settings.

  Returns:
    (obs [B, L + 1, 4] observed boxes, conf [B, L + 1] detection confidence in [0, 1],
    missed [B, L + 1] bool; missed[:, 0] is always False: a track starts on a detection).
  """
  b, n, _ = boxes.shape
  k_clean, k_conf, k_noise, k_drop, k_gap, k_start, k_len = jax.random.split(key, 7)
  clean = jax.random.uniform(k_clean, (b, 1)) < cfg.p_clean
  conf = jnp.where(clean, 1.0, jax.random.uniform(k_conf, (b, n), minval=cfg.conf_min,
                                                  maxval=1.0))
  size = jnp.concatenate([boxes[..., 2:], boxes[..., 2:]], axis=-1)
  normal = jax.random.normal(k_noise, boxes.shape)
  if cfg.jitter_floor:
    noise = normal * (cfg.jitter_floor + cfg.jitter * (1.0 - conf))[..., None] * size
  else:  # the expression as it always was (bit for bit)
    noise = normal * cfg.jitter * (1.0 - conf)[..., None] * size
  obs = boxes + noise
  obs = obs.at[..., 2:].set(jnp.maximum(obs[..., 2:], 1.0))
  t = jnp.arange(n)[None, :]
  drop = jax.random.uniform(k_drop, (b, n)) < cfg.p_drop
  has_gap = jax.random.uniform(k_gap, (b, 1)) < cfg.p_gap
  start = jax.random.randint(k_start, (b, 1), 1, max(n, 2))
  length = jax.random.randint(k_len, (b, 1), 1, cfg.max_gap + 1)
  gap = has_gap & (t >= start) & (t < start + length)
  missed = (drop | gap) & (t > 0)
  return obs, conf, missed
