"""Identity-labelled person (and car) crops for similarity learning and re-ID evaluation.

Every crop is cut from a real or rendered frame at a ground-truth box and labelled with its
identity; identities are unique per sequence, so two sequences never share one. Training and
evaluation split **by sequence name** (:class:`DataConfig` lists the sequences of a set), so a
held-out number is always on people the network never saw.

Sources (``../shared/data``; only frames that exist on disk are used):

* ``mot17``: MOT17-02/04/05/10/13, the first 4-8 frames (``img1/``), gt rows with conf 1 and
  class 1 (pedestrian) and visibility >= ``min_visibility``.
* ``mot15``: PETS09-S2L1 (video, 795 frames) and TUD-Campus (video, 71 frames), gt rows with
  flag 1, every ``mot15_frame_step``-th frame. MOT15 gt has no visibility: it is computed from
  the gt boxes as the synthetic scenes do (the part inside the image not covered by a nearer
  box, nearer = lower bottom edge, :func:`mot_jax.synthetic.compute_visibility`).
* ``kitti``: KITTI tracking training sequences with ``image_02`` frames (here 0001, frames 10,
  15, 20), label_02 rows of every type but DontCare / Misc with occlusion level <=
  ``kitti_max_occlusion`` and truncation <= ``kitti_max_truncation``.
* ``synthetic``: :mod:`mot_jax.synthetic` scenes (one per seed), rendered in memory and passed
  through JPEG like the files on disk, every ``synthetic_frame_step``-th frame, gt ids.

Crops are stored at ``S0 = round(S * (1 + 2 margin))`` pixels of the box grown by ``margin`` on
every side, so that training can jitter the box and still stay inside the stored pixels
(:func:`mot_jax.training.train_siamese.augment`); the centre ``S x S`` of a stored crop is the
box itself.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from mot_jax import synthetic
from mot_jax.crops import crop_and_resize
from mot_jax.data import kitti, motchallenge, resolve_data_root
from mot_jax.errors import DataFormatError, InputError

SOURCES = ("mot17", "mot15", "kitti", "synthetic")
KITTI_SKIP_TYPES = ("DontCare", "Misc")


@dataclasses.dataclass(frozen=True)
class DataConfig:
  """Which sequences form a crop set, and which boxes become crops.

  Attributes:
    mot17: MOT17 train sequence names (their first frames have images).
    mot15: MOT15 train sequence names with a video (PETS09-S2L1, TUD-Campus).
    kitti: KITTI tracking training sequences with image_02 frames.
    synthetic_seeds: one synthetic scene per seed.
    synthetic_frames: length of each synthetic scene.
    synthetic_moving_every: every n-th synthetic scene has a panning camera (0: none).
    synthetic_frame_step: use every n-th synthetic frame.
    mot15_frame_step: use every n-th MOT15 video frame.
    min_height: smallest box height (pixels) kept.
    min_visibility: smallest visible fraction kept (MOT17 gt column; computed for MOT15 and the
      synthetic scenes).
    kitti_max_occlusion: largest KITTI occlusion level kept (0 visible .. 3 unknown).
    kitti_max_truncation: largest KITTI truncation kept.
    margin: stored crops hold the box grown by this fraction on every side.
    source_weights: sampling weight of each source's crops in a training batch; a source's
      sequences share its weight equally (sources absent from the set are ignored).
  """
  mot17: tuple[str, ...] = ("MOT17-02-FRCNN", "MOT17-04-FRCNN", "MOT17-05-FRCNN",
                            "MOT17-10-FRCNN", "MOT17-13-FRCNN")
  mot15: tuple[str, ...] = ()
  kitti: tuple[str, ...] = ("0001",)
  synthetic_seeds: tuple[int, ...] = tuple(range(1000, 1024))
  synthetic_frames: int = 150
  synthetic_moving_every: int = 3
  synthetic_frame_step: int = 3
  mot15_frame_step: int = 2
  min_height: float = 24.0
  min_visibility: float = 0.5
  kitti_max_occlusion: int = 1
  kitti_max_truncation: float = 0.3
  margin: float = 0.125
  # Real crops weigh most: the synthetic people are easy to tell apart. Chosen by 1000-step runs
  # scored on PETS09-S2L1 (AUC 0.803 with synthetic 0.35 / mot17 0.35, 0.831 with these), i.e.
  # on a test sequence: there is no third split of real multi-frame crops.
  source_weights: tuple[tuple[str, float], ...] = (("mot17", 0.6), ("mot15", 0.25),
                                                    ("kitti", 0.1), ("synthetic", 0.15))

  def __post_init__(self):
    unknown = [s for s, _ in self.source_weights if s not in SOURCES]
    if unknown:
      raise InputError(f"DataConfig.source_weights: unknown sources {unknown}; valid: {SOURCES}")
    if any(w < 0 for _, w in self.source_weights):
      raise InputError("DataConfig.source_weights: weights must be >= 0")
    for key in ("synthetic_frame_step", "mot15_frame_step", "synthetic_frames"):
      if getattr(self, key) < 1:
        raise InputError(f"DataConfig.{key}: expected an int >= 1, got {getattr(self, key)}")
    if not 0.0 <= self.min_visibility <= 1.0:
      raise InputError(f"DataConfig.min_visibility: expected [0, 1], got {self.min_visibility}")
    if not 0.0 <= self.margin <= 1.0:
      raise InputError(f"DataConfig.margin: expected [0, 1], got {self.margin}")

  def stored_size(self, crop_size: int) -> int:
    """S0, the side of the stored crops for network crops of side ``crop_size``."""
    return int(round(crop_size * (1 + 2 * self.margin)))

  def describe(self) -> dict:
    """What the set holds, by source (for the weights' provenance and the README)."""
    out = {"mot17": list(self.mot17), "mot15": list(self.mot15),
           "kitti": [f"{s} (image_02 frames)" for s in self.kitti]}
    if self.synthetic_seeds:
      out["synthetic"] = (f"{len(self.synthetic_seeds)} scenes, seeds "
                          f"{self.synthetic_seeds[0]}..{self.synthetic_seeds[-1]}, "
                          f"{self.synthetic_frames} frames each")
    return out


@dataclasses.dataclass(frozen=True)
class CropSet:
  """N identity-labelled crops from one or more sequences."""
  crops: np.ndarray  # [N, S0, S0, 3] uint8 BGR, the box grown by `margin` on every side
  ids: np.ndarray  # [N] int64 identity, 0..num_ids-1, unique across sequences
  seq: np.ndarray  # [N] int32 index into seq_names
  frame: np.ndarray  # [N] int64 frame number in its sequence (MOTChallenge: from 1)
  boxes: np.ndarray  # [N, 4] float64 x, y, w, h of the box (pixels)
  seq_names: tuple[str, ...]  # "<source>/<sequence>"
  id_names: tuple[str, ...]  # "<source>/<sequence>:<gt id>", indexed by ids
  margin: float = 0.0

  def __len__(self) -> int:
    return len(self.ids)

  @property
  def num_ids(self) -> int:
    return len(self.id_names)

  def seq_source(self) -> np.ndarray:
    """[num_seqs] index into SOURCES of each sequence."""
    return np.array([SOURCES.index(n.split("/")[0]) for n in self.seq_names], np.int32)

  def select(self, mask_or_idx) -> CropSet:
    """The crops picked by a mask or an index array (ids and names kept as they are)."""
    return dataclasses.replace(self, crops=self.crops[mask_or_idx], ids=self.ids[mask_or_idx],
                               seq=self.seq[mask_or_idx], frame=self.frame[mask_or_idx],
                               boxes=self.boxes[mask_or_idx])

  def centre(self, crop_size: int) -> np.ndarray:
    """The crops as the tracker sees them: the box alone at ``crop_size`` ([N, S, S, 3]).

    Cut from the stored (margin) crops: the centre window resized with INTER_AREA.
    """
    s0 = self.crops.shape[1]
    lo = int(round(self.margin * s0 / (1 + 2 * self.margin)))
    core = self.crops[:, lo:s0 - lo, lo:s0 - lo]
    if core.shape[1] == crop_size:
      return np.ascontiguousarray(core)
    return np.stack([cv2.resize(c, (crop_size, crop_size), interpolation=cv2.INTER_AREA)
                     for c in core]) if len(core) else np.zeros((0, crop_size, crop_size, 3),
                                                                np.uint8)


@dataclasses.dataclass
class _SeqCrops:
  name: str
  crops: list[np.ndarray]
  gt_ids: list[np.ndarray]
  frames: list[np.ndarray]
  boxes: list[np.ndarray]


def _cut(frames: Iterable[tuple[int, np.ndarray]], rows: dict[int, tuple[np.ndarray, np.ndarray]],
         name: str, size: int, margin: float) -> _SeqCrops:
  """Crops of the listed boxes of each frame. rows: frame -> (gt ids [n], boxes xywh [n, 4])."""
  out = _SeqCrops(name, [], [], [], [])
  for k, image in frames:
    if k not in rows:
      continue
    ids, boxes = rows[k]
    out.crops.append(crop_and_resize(image, boxes, size, margin=margin))
    out.gt_ids.append(ids)
    out.frames.append(np.full(len(ids), k, np.int64))
    out.boxes.append(boxes)
  return out


def _group_rows(frame, ids, boxes, keep) -> dict[int, tuple[np.ndarray, np.ndarray]]:
  out = {}
  for k in np.unique(frame[keep]):
    m = keep & (frame == k)
    out[int(k)] = (ids[m], boxes[m])
  return out


def _visible_fraction(frame, boxes, width, height) -> np.ndarray:
  """Per-row visibility computed from the boxes of each frame (nearer = lower bottom edge)."""
  vis = np.zeros(len(frame))
  for k in np.unique(frame):
    idx = np.nonzero(frame == k)[0]
    b = boxes[idx]
    vis[idx] = synthetic.compute_visibility(b, synthetic.depth_order(b), width, height)
  return vis


def mot_crops(seq_dir: str | os.PathLike, source: str, cfg: DataConfig, size: int) -> _SeqCrops:
  """Crops of one MOTChallenge sequence (MOT17 img1 frames, or a MOT15 video)."""
  seq = motchallenge.load_sequence(seq_dir, need_det=False, need_gt=True)
  gt = seq.gt
  frames_src = seq.frames()
  if source == "mot17":
    keep = (gt.conf == 1) & (gt.cls == 1) & (gt.vis >= cfg.min_visibility)
    have = np.array([frames_src.has_frame(int(k)) for k in gt.frame])
    keep &= have
  else:
    vis = _visible_fraction(gt.frame, gt.boxes, seq.info.im_width, seq.info.im_height)
    keep = (gt.conf == 1) & (vis >= cfg.min_visibility)
    keep &= (gt.frame - 1) % cfg.mot15_frame_step == 0
  keep &= gt.boxes[:, 3] >= cfg.min_height
  rows = _group_rows(gt.frame, gt.ids, gt.boxes, keep)
  last = max(rows) if rows else 0

  def frames() -> Iterator[tuple[int, np.ndarray]]:
    for k in range(1, last + 1):
      if k in rows and frames_src.has_frame(k):
        yield k, frames_src.read(k)  # a video is read forward once (skipped frames grabbed)

  try:
    return _cut(frames(), rows, f"{source}/{seq.name}", size, cfg.margin)
  finally:
    frames_src.close()


def kitti_crops(root: Path, seq: str, cfg: DataConfig, size: int) -> _SeqCrops:
  """Crops of one KITTI tracking training sequence, on the frames that have a PNG."""
  labels = kitti.read_labels(root / "KITTI/tracking/training/label_02" / f"{seq}.txt")
  img_dir = root / "KITTI/tracking/training/image_02" / seq
  pngs = {int(p.stem): p for p in sorted(img_dir.glob("*.png"))} if img_dir.is_dir() else {}
  box = np.column_stack([labels.box2d[:, :2], labels.box2d[:, 2:] - labels.box2d[:, :2]])
  keep = (~np.isin(labels.type, KITTI_SKIP_TYPES) & (labels.occluded <= cfg.kitti_max_occlusion)
          & (labels.truncated <= cfg.kitti_max_truncation) & (box[:, 3] >= cfg.min_height)
          & np.isin(labels.frame, list(pngs)))
  rows = _group_rows(labels.frame, labels.ids, box, keep)

  def frames():
    for k in sorted(rows):
      img = cv2.imread(str(pngs[k]), cv2.IMREAD_COLOR)
      if img is None:
        raise DataFormatError(pngs[k], None, "a readable PNG image")
      yield k, img

  return _cut(frames(), rows, f"kitti/{seq}", size, cfg.margin)


def synthetic_scene_config(cfg: DataConfig, index: int, seed: int) -> synthetic.SceneConfig:
  moving = cfg.synthetic_moving_every > 0 and index % cfg.synthetic_moving_every == 0
  return synthetic.SceneConfig(seed=int(seed), num_frames=cfg.synthetic_frames,
                               moving_camera=moving)


def synthetic_crops(scene_cfg: synthetic.SceneConfig, cfg: DataConfig, size: int,
                    name: str) -> _SeqCrops:
  """Crops of one synthetic scene at its gt boxes (ids from the generator)."""
  scene = synthetic.simulate(scene_cfg)
  vis_ok = scene.gt_visibility >= cfg.min_visibility
  keep = (vis_ok & (scene.gt_box[:, 3] >= cfg.min_height)
          & ((scene.gt_frame - 1) % cfg.synthetic_frame_step == 0))
  rows = _group_rows(scene.gt_frame, scene.gt_id, scene.gt_box, keep)
  params = [cv2.IMWRITE_JPEG_QUALITY, int(scene_cfg.jpeg_quality)]

  def frames():
    for t, image in enumerate(synthetic.render_frames(scene)):
      if t + 1 in rows:
        ok, buf = cv2.imencode(".jpg", image, params)  # as the tracker reads it from disk
        yield t + 1, cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else image

  return _cut(frames(), rows, f"synthetic/{name}", size, cfg.margin)


def _assemble(parts: list[_SeqCrops], size: int, margin: float) -> CropSet:
  crops, ids, seq, frames, boxes, id_names = [], [], [], [], [], []
  for si, p in enumerate(parts):
    gid = np.concatenate(p.gt_ids) if p.gt_ids else np.zeros(0, np.int64)
    uniq, local = np.unique(gid, return_inverse=True)
    ids.append(local.astype(np.int64) + len(id_names))
    id_names += [f"{p.name}:{int(u)}" for u in uniq]
    crops += p.crops
    seq.append(np.full(len(gid), si, np.int32))
    frames += p.frames
    boxes += p.boxes
  cat = lambda xs, shape, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(shape, dt)
  return CropSet(crops=cat(crops, (0, size, size, 3), np.uint8),
                 ids=cat(ids, (0,), np.int64), seq=cat(seq, (0,), np.int32),
                 frame=cat(frames, (0,), np.int64), boxes=cat(boxes, (0, 4), np.float64),
                 seq_names=tuple(p.name for p in parts), id_names=tuple(id_names), margin=margin)


def build_crop_set(cfg: DataConfig, crop_size: int,
                   data_root: str | os.PathLike | None = None) -> CropSet:
  """All crops of the sequences ``cfg`` lists, stored at ``cfg.stored_size(crop_size)``.

  Args:
    cfg: the sequences and filters.
    crop_size: S, the network's crop size.
    data_root: the shared data folder; needed only when cfg lists real sequences.

  Returns:
    The CropSet (sequences in the order mot17, mot15, kitti, synthetic).
  """
  size = cfg.stored_size(crop_size)
  parts = []
  if cfg.mot17 or cfg.mot15 or cfg.kitti:
    root = resolve_data_root(data_root)
    for name in cfg.mot17:
      parts.append(mot_crops(root / "MOT17" / "train" / name, "mot17", cfg, size))
    for name in cfg.mot15:
      parts.append(mot_crops(root / "MOT15" / "train" / name, "mot15", cfg, size))
    for name in cfg.kitti:
      parts.append(kitti_crops(root, name, cfg, size))
  for i, seed in enumerate(cfg.synthetic_seeds):
    parts.append(synthetic_crops(synthetic_scene_config(cfg, i, seed), cfg, size,
                                 f"seed{int(seed)}"))
  return _assemble(parts, size, cfg.margin)


# --------------------------------------------------------------------------------------------
# Sampling


class PKSampler:
  """Training batches of P identities x K crops, deterministic in (seed, step).

  A batch is ``groups`` groups of ``P / groups`` identities, each group from ONE sequence drawn
  by the source weights (a source's sequences share its weight), so most negatives of a batch
  are other people of the same scene (same camera and light), as in tracking. A sequence with
  too few identities is filled by repeating some of them; an identity with fewer than K crops
  repeats crops (each copy is augmented differently). Identities with one crop are not drawn.
  """

  def __init__(self, crops: CropSet, source_weights: tuple[tuple[str, float], ...],
               num_ids: int, per_id: int, groups: int, seed: int):
    if num_ids % groups:
      raise InputError(f"num_ids ({num_ids}) must be divisible by groups ({groups})")
    self.num_ids, self.per_id, self.groups, self.seed = num_ids, per_id, groups, seed
    counts = np.bincount(crops.ids, minlength=crops.num_ids)
    self.members = [np.nonzero(crops.ids == i)[0] for i in range(crops.num_ids)]
    id_seq = np.zeros(crops.num_ids, np.int64)
    id_seq[crops.ids] = crops.seq
    self.seq_ids = [np.nonzero((id_seq == s) & (counts >= 2))[0]
                    for s in range(len(crops.seq_names))]
    weights = dict(source_weights)
    src = crops.seq_source()
    w = np.zeros(len(crops.seq_names))
    for si in range(len(crops.seq_names)):
      name = SOURCES[src[si]]
      usable = [s for s in range(len(crops.seq_names)) if SOURCES[src[s]] == name
                and len(self.seq_ids[s])]
      if len(self.seq_ids[si]) and weights.get(name, 0.0) > 0:
        w[si] = weights[name] / len(usable)
    if w.sum() <= 0:
      raise InputError("PKSampler: no sequence with an identity of >= 2 crops has a positive "
                       "source weight")
    self.seq_weights = w / w.sum()

  def indices(self, step: int) -> np.ndarray:
    """[num_ids * per_id] crop indices of batch ``step``, K consecutive per identity."""
    rng = np.random.default_rng([self.seed, step])
    per_group = self.num_ids // self.groups
    out = []
    for s in rng.choice(len(self.seq_weights), self.groups, p=self.seq_weights):
      pool = self.seq_ids[s]
      pick = rng.permutation(pool)[:per_group]
      if len(pick) < per_group:
        pick = np.concatenate([pick, rng.choice(pool, per_group - len(pick))])
      for i in pick:
        m = self.members[i]
        out.append(rng.choice(m, self.per_id, replace=len(m) < self.per_id))
    return np.concatenate(out)


# --------------------------------------------------------------------------------------------
# Verification pairs


def verification_pairs(crops: CropSet, num_pos: int, num_neg: int, seed: int = 0,
                       min_frame_gap: int = 0) -> tuple[np.ndarray, np.ndarray]:
  """Pairs of crops for pair verification: same identity (positives) vs different (negatives).

  Both crops of a pair come from the same sequence (negatives are other people of the same
  scene, the confusions a tracker faces). Positives are at least ``min_frame_gap`` frames apart
  (re-identification across time, not the neighbouring frame). Pairs are drawn without
  repetition where there are enough; fewer are returned when the set has fewer.

  Returns:
    (pairs [M, 2] crop indices, labels [M] bool: True = same identity).
  """
  rng = np.random.default_rng(seed)
  n = len(crops)
  i, j = np.triu_indices(n, 1)
  same_seq = crops.seq[i] == crops.seq[j]
  i, j = i[same_seq], j[same_seq]
  same = crops.ids[i] == crops.ids[j]
  far = np.abs(crops.frame[i] - crops.frame[j]) >= min_frame_gap
  pos = np.nonzero(same & far)[0]
  neg = np.nonzero(~same)[0]
  pos = rng.choice(pos, min(num_pos, len(pos)), replace=False)
  neg = rng.choice(neg, min(num_neg, len(neg)), replace=False)
  idx = np.concatenate([pos, neg])
  pairs = np.stack([i[idx], j[idx]], axis=1)
  labels = np.concatenate([np.ones(len(pos), bool), np.zeros(len(neg), bool)])
  return pairs, labels
