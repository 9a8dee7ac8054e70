"""KITTI 2D tracking evaluation as TrackEval 1.3.0's ``Kitti2DBox`` does it, and the KITTI
tracking result-file reader shared with the 3D evaluation (:mod:`mot_jax.eval.kitti3d`).

Reference: PyPI ``trackeval`` 1.3.0, ``datasets/kitti_2d_box.py`` (loading and preprocessing)
and ``metrics/{clear,identity,hota}.py`` (the metrics). The metrics are the ones of
:mod:`mot_jax.eval.metrics` (TrackEval-equal, golden-tested), applied per class to the frames
this module preprocesses; ``tests/test_eval_kitti.py`` checks the counts against TrackEval run
on the same files.

Per class (``car`` or ``pedestrian``; evaluated separately), per frame, as TrackEval does:

1. Ground truth taking part: rows of the class and of its *neighbouring* (distractor) class,
   ``Van`` for ``car`` and ``Person`` for ``pedestrian`` (the tracking labels spell a sitting
   person ``Person``), whatever their truncation or occlusion. ``DontCare`` rows are ignore
   regions; other gt rows with a negative id are dropped. Tracker rows taking part: those whose
   type is the class (case-insensitive), with id >= 0; a tracker box typed ``Van`` is never
   scored for ``car``.
2. Tracker and gt boxes are matched one-to-one (Hungarian on 2D IoU, pairs below IoU 0.5
   excluded). A tracker box matched to a distractor gt, or to a gt with occlusion > 2 or
   truncation > 0 (both read as integers), is removed.
3. An unmatched tracker box is removed when its height y2 - y1 is <= 25 px, or when more than
   half of its area lies inside one DontCare region (intersection over the tracker box's area
   > 0.5).
4. Only gt of the class itself with occlusion <= 2 and truncation 0 is kept. Small gt boxes are
   *not* removed (TrackEval keeps them; the original KITTI devkit differs here).

Then CLEAR (MOTA, MOTP, MT/PT/ML, IDsw, Frag; IoU 0.5), Identity (IDF1) and HOTA are computed
per sequence and combined over sequences by summing counts, as TrackEval does. Beyond
TrackEval (whose KITTI dataset has no class combination), ``combined["all"]`` sums the counts of
all evaluated classes (TrackEval's detection-averaged class combination rule).

Conventions are :mod:`mot_jax.eval.metrics`': percentages, MOTP is the mean IoU of the CLEAR
matches in %, MT/PT/ML are counts and MTR/PTR/MLR their ratios (the KITTI tables, and the
paper's Table II, give MT and ML as percentages: :func:`format_kitti_table` prints MTR/MLR).

Files: ``KITTI_ROOT/tracking/training/label_02/NNNN.txt`` (gt) and ``RESULTS/NNNN.txt`` in the
KITTI tracking result format, one file for all classes, frames from 0::

  frame id type truncated occluded alpha x1 y1 x2 y2 h w l x y z ry [score]

The sequence length is the 4th column of a seqmap in ``KITTI_ROOT/tracking/splits`` listing the
sequence (TrackEval reads it from its seqmap), else the last gt frame + 1.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from mot_jax.data.kitti import KittiLabels, read_labels
from mot_jax.data.table import read_lines, split_fields
from mot_jax.errors import DataFormatError, InputError
from mot_jax.eval import metrics as _metrics

EVALUATOR_NAME = "mot_jax.eval.kitti (follows TrackEval 1.3.0 Kitti2DBox)"

CLASSES = ("car", "pedestrian")
DISTRACTORS = {"car": ("van",), "pedestrian": ("person",)}
IOU_THRESHOLD = 0.5
MAX_OCCLUSION = 2
MAX_TRUNCATION = 0
MIN_HEIGHT = 25.0  # px; unmatched tracker boxes of this height or less are removed
DONTCARE_IOA = 0.5  # unmatched tracker boxes more than this fraction inside a DontCare are removed

# Object types a result row may carry (compared lower-case). TrackEval's reader knows these
# (it fails on anything else); "person_sitting" is the object benchmark's spelling of "person".
RESULT_TYPES = ("car", "van", "truck", "pedestrian", "person", "person_sitting", "cyclist",
                "tram", "misc", "dontcare")
RESULT_FORMAT = "frame id type truncated occluded alpha x1 y1 x2 y2 h w l x y z ry [score]"

_EPS = np.finfo(np.float64).eps


# ----------------------------------------------------------------------------- files

@dataclasses.dataclass(frozen=True)
class KittiResults:
  """All rows of one KITTI tracking result file (N rows, file order)."""
  frame: np.ndarray  # [N] int64, from 0
  ids: np.ndarray  # [N] int64 (>= -1; -1 rows are dropped by both evaluators)
  type: np.ndarray  # [N] str, lower-case
  truncated: np.ndarray  # [N] float64
  occluded: np.ndarray  # [N] float64
  alpha: np.ndarray  # [N] float64
  box2d: np.ndarray  # [N, 4] float64 x1, y1, x2, y2 (pixels)
  dims: np.ndarray  # [N, 3] float64 h, w, l (metres; -1 when only 2D is given)
  loc: np.ndarray  # [N, 3] float64 x, y, z camera coordinates (bottom centre)
  rot_y: np.ndarray  # [N] float64
  score: np.ndarray  # [N] float64, NaN on rows of 17 columns (no score)
  line: np.ndarray  # [N] int64, 1-based line number of each row
  path: str = ""

  def select(self, mask: np.ndarray) -> KittiResults:
    return dataclasses.replace(self, **{f.name: getattr(self, f.name)[mask]
                                        for f in dataclasses.fields(self) if f.name != "path"})


def read_kitti_results(path: str | os.PathLike, num_frames: int | None = None) -> KittiResults:
  """Reads a KITTI tracking result file (17 or 18 whitespace-separated columns per row).

  Args:
    path: the file; an empty file is a tracker that output nothing.
    num_frames: the sequence length; frames must lie in 0..num_frames-1 when given.

  Returns:
    The rows in file order.

  Raises:
    DataFormatError: naming the file, the line and what was expected, for a wrong column count,
      an unknown type, a non-numeric or non-finite field, a non-integer frame or id, a frame
      outside the sequence, an id below -1, or a 2D box with x2 < x1 or y2 < y1.
  """
  lines = read_lines(path)
  n = len(lines)
  types = np.empty(n, object)
  nums = np.full((n, 17), np.nan)  # 16 numbers + score
  linenos = np.zeros(n, np.int64)
  for r, (lineno, text) in enumerate(lines):
    fields = split_fields(text, None)
    if len(fields) not in (17, 18):
      raise DataFormatError(path, lineno, f"expected 17 or 18 columns ({RESULT_FORMAT}), got "
                            f"{len(fields)}")
    kind = fields[2].lower()
    if kind not in RESULT_TYPES:
      raise DataFormatError(path, lineno, f"expected an object type in column 3, one of "
                            f"{RESULT_TYPES} (any case), got {fields[2]!r}")
    try:
      vals = [float(f) for f in fields[:2] + fields[3:]]
    except ValueError:
      raise DataFormatError(path, lineno, f"expected numbers in every column but the type "
                            f"({RESULT_FORMAT})") from None
    if not np.all(np.isfinite(vals)):
      raise DataFormatError(path, lineno, "expected finite numbers, got NaN or inf")
    frame, tid = vals[0], vals[1]
    if frame != round(frame) or frame < 0 or (num_frames is not None and frame >= num_frames):
      hi = "" if num_frames is None else f"..{num_frames - 1}"
      raise DataFormatError(path, lineno, f"expected an integer frame number in 0{hi} (frames "
                            f"count from 0), got {fields[0]!r}")
    if tid != round(tid) or tid < -1:
      raise DataFormatError(path, lineno, f"expected an integer track id >= 0 (or -1 for a row "
                            f"to ignore), got {fields[1]!r}")
    x1, y1, x2, y2 = vals[5:9]
    if x2 < x1 or y2 < y1:
      raise DataFormatError(path, lineno, f"expected a 2D box with x2 >= x1 and y2 >= y1 "
                            f"(columns 7-10: x1 y1 x2 y2), got {x1:g} {y1:g} {x2:g} {y2:g}")
    types[r] = kind
    nums[r, :len(vals)] = vals
    linenos[r] = lineno
  return KittiResults(frame=nums[:, 0].astype(np.int64), ids=nums[:, 1].astype(np.int64),
                      type=types.astype(str) if n else np.zeros(0, str),
                      truncated=nums[:, 2].copy(), occluded=nums[:, 3].copy(),
                      alpha=nums[:, 4].copy(), box2d=nums[:, 5:9].copy(),
                      dims=nums[:, 9:12].copy(), loc=nums[:, 12:15].copy(),
                      rot_y=nums[:, 15].copy(), score=nums[:, 16].copy(), line=linenos,
                      path=os.fspath(path))


def check_unique_ids(res: KittiResults, mask: np.ndarray, what: str) -> None:
  """Raises DataFormatError if a track id occurs twice in one frame among ``res[mask]``."""
  idx = np.nonzero(mask & (res.ids >= 0))[0]
  order = idx[np.lexsort((res.line[idx], res.ids[idx], res.frame[idx]))]
  f, i = res.frame[order], res.ids[order]
  dup = np.nonzero((f[1:] == f[:-1]) & (i[1:] == i[:-1]))[0]
  if dup.size:
    first, second = order[dup[0]], order[dup[0] + 1]
    raise DataFormatError(res.path, int(res.line[second]), f"expected each track id once per "
                          f"frame among the {what} rows, but id {res.ids[second]} of frame "
                          f"{res.frame[second]} is also on line {res.line[first]}")


def sequence_length(kitti_root: str | os.PathLike, seq: str,
                    labels: KittiLabels | None = None) -> int:
  """The number of frames of sequence ``seq`` (e.g. "0001").

  The 4th column of the first seqmap in ``kitti_root/tracking/splits`` that lists it (TrackEval
  and AB3DMOT read the length from their seqmaps), else the last labelled frame + 1.
  """
  splits = Path(kitti_root) / "tracking" / "splits"
  for seqmap in sorted(splits.glob("*.seqmap")) if splits.is_dir() else ():
    for lineno, text in read_lines(seqmap):
      fields = split_fields(text, None)
      if fields and fields[0].isdigit() and fields[0].zfill(4) == seq:
        if len(fields) < 4 or not fields[3].isdigit():
          raise DataFormatError(seqmap, lineno, "expected 'NNNN empty 000000 LENGTH'")
        return int(fields[3])
  if labels is None:
    labels = read_labels(label_path(kitti_root, seq))
  return int(labels.frame.max()) + 1 if labels.frame.size else 0


def label_path(kitti_root: str | os.PathLike, seq: str) -> Path:
  return Path(kitti_root) / "tracking" / "training" / "label_02" / f"{seq}.txt"


def load_sequence(kitti_root: str | os.PathLike, seq: str, results_dir: str | os.PathLike
                  ) -> tuple[KittiLabels, KittiResults, int]:
  """Reads gt, results and length of one sequence; a missing result file is an empty one."""
  labels = read_labels(label_path(kitti_root, seq))
  num_frames = sequence_length(kitti_root, seq, labels)
  if labels.frame.size and labels.frame.max() >= num_frames:
    raise DataFormatError(labels.path, None, f"expected frames 0..{num_frames - 1} (the seqmap "
                          f"length), got frame {labels.frame.max()}")
  path = Path(results_dir) / f"{seq}.txt"
  if path.is_file():
    res = read_kitti_results(path, num_frames)
  else:
    warnings.warn(f"no result file {path} for sequence {seq}: evaluating it as an empty "
                  "result", stacklevel=3)
    res = read_kitti_results_empty(path)
  return labels, res, num_frames


def read_kitti_results_empty(path: str | os.PathLike = "") -> KittiResults:
  z = np.zeros(0)
  return KittiResults(frame=z.astype(np.int64), ids=z.astype(np.int64), type=np.zeros(0, str),
                      truncated=z, occluded=z, alpha=z, box2d=np.zeros((0, 4)),
                      dims=np.zeros((0, 3)), loc=np.zeros((0, 3)), rot_y=z, score=z,
                      line=z.astype(np.int64), path=os.fspath(path))


# ----------------------------------------------------------------------------- geometry

def box_iou_xyxy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
  """IoU [n, m] of x1,y1,x2,y2 boxes a [n, 4] and b [m, 4] (TrackEval's arithmetic exactly)."""
  a = np.asarray(a, np.float64).reshape(-1, 4)
  b = np.asarray(b, np.float64).reshape(-1, 4)
  lo = np.minimum(a[:, None, :], b[None, :, :])
  hi = np.maximum(a[:, None, :], b[None, :, :])
  inter = np.maximum(lo[..., 2] - hi[..., 0], 0) * np.maximum(lo[..., 3] - hi[..., 1], 0)
  area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
  area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
  union = area_a[:, None] + area_b[None, :] - inter
  inter[area_a <= _EPS, :] = 0
  inter[:, area_b <= _EPS] = 0
  inter[union <= _EPS] = 0
  union[union <= _EPS] = 1
  return inter / union


def box_ioa_xyxy(a: np.ndarray, regions: np.ndarray) -> np.ndarray:
  """Intersection over the area of each box of a [n, 4], against regions [m, 4] -> [n, m]."""
  a = np.asarray(a, np.float64).reshape(-1, 4)
  regions = np.asarray(regions, np.float64).reshape(-1, 4)
  lo = np.minimum(a[:, None, :], regions[None, :, :])
  hi = np.maximum(a[:, None, :], regions[None, :, :])
  inter = np.maximum(lo[..., 2] - hi[..., 0], 0) * np.maximum(lo[..., 3] - hi[..., 1], 0)
  area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
  out = np.zeros_like(inter)
  ok = area_a > _EPS
  out[ok] = inter[ok] / area_a[ok][:, None]
  return out


# ----------------------------------------------------------------------------- evaluation

def _by_frame(frame: np.ndarray, mask: np.ndarray, num_frames: int
              ) -> tuple[np.ndarray, np.ndarray]:
  """Rows where ``mask`` in stable frame order, and the [num_frames + 1] bounds of each frame."""
  order = np.argsort(frame, kind="stable")
  order = order[mask[order]]
  return order, np.searchsorted(frame[order], np.arange(num_frames + 1))


def preprocess_2d(gt: KittiLabels, res: KittiResults, num_frames: int, cls: str):
  """TrackEval's Kitti2DBox preprocessing of one sequence for one class (module docstring).

  Returns:
    (frames, counts): frames is a list over 0..num_frames-1 of (gt ids [g], tracker ids [t],
    IoU [g, t]) with ids relabelled to 0..n-1, as :mod:`mot_jax.eval.metrics` takes them;
    counts holds num_frames and the num_* totals.
  """
  if cls not in CLASSES:
    raise InputError(f"classes: KITTI 2D evaluates {CLASSES}, got {cls!r}")
  g_type = np.char.lower(np.asarray(gt.type, str))
  g_dc = g_type == "dontcare"
  g_part = ~g_dc & (gt.ids >= 0) & np.isin(g_type, (cls,) + DISTRACTORS[cls])
  g_own = g_type == cls
  # TrackEval casts truncation and occlusion with astype(int) (toward zero).
  g_trunc = np.trunc(gt.truncated).astype(np.int64)
  g_occ = np.trunc(gt.occluded).astype(np.int64)
  g_bad = (g_occ > MAX_OCCLUSION) | (g_trunc > MAX_TRUNCATION) | ~g_own
  g_keep = g_own & (g_occ <= MAX_OCCLUSION) & (g_trunc <= MAX_TRUNCATION)
  h_part = (res.type == cls) & (res.ids >= 0)
  check_unique_ids(res, h_part, cls)

  g_order, g_bounds = _by_frame(gt.frame, g_part, num_frames)
  dc_order, dc_bounds = _by_frame(gt.frame, g_dc, num_frames)
  h_order, h_bounds = _by_frame(res.frame, h_part, num_frames)

  frames = []
  for t in range(num_frames):
    gi = g_order[g_bounds[t]:g_bounds[t + 1]]
    hi = h_order[h_bounds[t]:h_bounds[t + 1]]
    di = dc_order[dc_bounds[t]:dc_bounds[t + 1]]
    sim = box_iou_xyxy(gt.box2d[gi], res.box2d[hi])
    remove = np.zeros(len(hi), bool)
    unmatched = np.ones(len(hi), bool)
    if len(gi) and len(hi):
      scores = np.where(sim < IOU_THRESHOLD - _EPS, 0.0, sim)
      rows, cols = linear_sum_assignment(-scores)
      ok = scores[rows, cols] > _EPS
      rows, cols = rows[ok], cols[ok]
      remove[cols[g_bad[gi[rows]]]] = True
      unmatched[cols] = False
    boxes = res.box2d[hi]
    small = boxes[:, 3] - boxes[:, 1] <= MIN_HEIGHT + _EPS
    in_dc = np.any(box_ioa_xyxy(boxes, gt.box2d[di]) > DONTCARE_IOA + _EPS, axis=1)
    remove |= unmatched & (small | in_dc)
    gk = g_keep[gi]
    frames.append((gi[gk], hi[~remove], sim[gk][:, ~remove]))

  kept_g = np.concatenate([f[0] for f in frames]) if frames else np.zeros(0, np.int64)
  kept_h = np.concatenate([f[1] for f in frames]) if frames else np.zeros(0, np.int64)
  g_uniq, g_lab = np.unique(gt.ids[kept_g], return_inverse=True)
  h_uniq, h_lab = np.unique(res.ids[kept_h], return_inverse=True)
  out, i, j = [], 0, 0
  for gi, hi, sim in frames:
    out.append((g_lab[i:i + len(gi)], h_lab[j:j + len(hi)], sim))
    i, j = i + len(gi), j + len(hi)
  counts = dict(num_frames=int(num_frames), num_gt_dets=int(len(kept_g)),
                num_hyp_dets=int(len(kept_h)), num_gt_ids=int(len(g_uniq)),
                num_hyp_ids=int(len(h_uniq)))
  return out, counts


def score_frames(frames, counts: Mapping) -> dict:
  """CLEAR, Identity and HOTA of preprocessed frames (mot_jax.eval.metrics' functions)."""
  counts = dict(counts)
  n_g, n_h = counts["num_gt_ids"], counts["num_hyp_ids"]
  gt_count, hyp_count = _metrics._pair_counts(frames, n_g, n_h)
  counts.update(_metrics._clear(frames, n_g))
  counts.update(_metrics._identity(frames, n_g, n_h, gt_count, hyp_count))
  counts.update(_metrics._hota(frames, n_g, n_h, gt_count, hyp_count))
  res = _metrics._finalize(counts)
  if counts["num_gt_dets"] == 0 or counts["num_hyp_dets"] == 0:
    # TrackEval's CLEAR returns early on a sequence without gt (or without tracker) boxes,
    # leaving MOTA and MODA at 0 and MLR at 1 (a sequence with no pedestrian and 5 false
    # positives reads MOTA 0, not -500). Combined results are recomputed from the summed
    # counts in both, so this only changes per-sequence rows.
    res.update(MOTA=0.0, MODA=0.0, MLR=100.0)
  return res


def evaluate_kitti_2d_sequence(gt: KittiLabels, res: KittiResults, num_frames: int,
                               cls: str) -> dict:
  """One sequence, one class: the metrics dict of :func:`mot_jax.eval.metrics.evaluate_sequence`
  (MOTA, MOTP, IDF1, HOTA, ... in %, raw counts TP, FP, FN, IDsw, MT, PT, ML, Frag, ...)."""
  frames, counts = preprocess_2d(gt, res, int(num_frames), cls)
  return score_frames(frames, counts)


def evaluate_kitti_2d(kitti_root: str | os.PathLike, seqs: Sequence[str],
                      results_dir: str | os.PathLike,
                      classes: Sequence[str] = CLASSES) -> tuple[dict, dict]:
  """Evaluates ``results_dir/NNNN.txt`` against the KITTI tracking labels, per class.

  Args:
    kitti_root: folder with ``tracking/training/label_02`` (and ``tracking/splits/*.seqmap``).
    seqs: sequence names ("0001", ...; numbers are zero-padded to 4 digits).
    results_dir: one KITTI tracking result file per sequence, all classes in it. A missing
      file is evaluated as empty (every gt box a miss), with a warning.
    classes: a subset of ("car", "pedestrian").

  Returns:
    (per_seq, combined): ``per_seq[cls][seq]`` and ``combined[cls]`` are metric dicts as
    :func:`evaluate_kitti_2d_sequence` returns; ``combined["all"]`` (only with more than one
    class) sums the counts of all classes.

  Raises:
    DataFormatError: a malformed label or result file (file, line, what was expected).
    ValueError: an unknown class, or a sequence given twice.
  """
  classes = tuple(c.lower() for c in classes)
  bad = [c for c in classes if c not in CLASSES]
  if bad or not classes:
    raise InputError(f"classes: KITTI 2D evaluates a non-empty subset of {CLASSES}, got "
                     f"{tuple(classes)}")
  seqs = [str(s).zfill(4) for s in seqs]
  if len(set(seqs)) != len(seqs):
    raise InputError(f"seqs: a sequence is given twice in {seqs}")
  per_seq = {c: {} for c in classes}
  for seq in seqs:
    gt, res, num_frames = load_sequence(kitti_root, seq, results_dir)
    for c in classes:
      per_seq[c][seq] = evaluate_kitti_2d_sequence(gt, res, num_frames, c)
  combined = {c: _metrics.combine(per_seq[c]) for c in classes}
  if len(classes) > 1:
    combined["all"] = _metrics.combine([combined[c] for c in classes])
  return per_seq, combined


TABLE_COLUMNS = (("MOTA", "MOTA"), ("MOTP", "MOTP"), ("MT%", "MTR"), ("ML%", "MLR"),
                 ("IDF1", "IDF1"), ("HOTA", "HOTA"), ("IDsw", "IDsw"), ("FP", "FP"),
                 ("FN", "FN"), ("Frag", "Frag"))
_INT_KEYS = ("IDsw", "FP", "FN", "Frag")


def format_kitti_table(per_seq: Mapping[str, Mapping[str, Mapping]] | None,
                       combined: Mapping[str, Mapping]) -> str:
  """A markdown table: per class its sequences (if ``per_seq`` is given), then COMBINED.

  MOTA, MOTP, MT%, ML%, IDF1 and HOTA are percentages (1 decimal; MT%/ML% are the KITTI
  tables' mostly tracked / mostly lost ratios); IDsw, FP, FN and Frag are counts.
  """
  head = "| Class | Sequence | " + " | ".join(h for h, _ in TABLE_COLUMNS) + " |"
  rule = "|---|---|" + "---:|" * len(TABLE_COLUMNS)

  def row(cls, name, r):
    cells = [f"{int(r[k])}" if k in _INT_KEYS else f"{r[k]:.1f}" for _, k in TABLE_COLUMNS]
    return f"| {cls} | {name} | " + " | ".join(cells) + " |"

  lines = [head, rule]
  for cls, comb in combined.items():
    for name, r in (per_seq or {}).get(cls, {}).items():
      lines.append(row(cls, name, r))
    lines.append(row(cls, "COMBINED", comb))
  return "\n".join(lines) + "\n"
