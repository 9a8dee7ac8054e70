"""MOTChallenge 2D box evaluation: CLEAR (MOTA, MOTP, ...), Identity (IDF1, ...) and HOTA.

Follows TrackEval 1.3.0 (the official MOTChallenge evaluator, PyPI ``trackeval`` 1.3.0:
``datasets/mot_challenge_2d_box.py`` for the preprocessing, ``metrics/clear.py``,
``metrics/identity.py`` and ``metrics/hota.py`` for the metrics), re-written in plain numpy +
``scipy.optimize.linear_sum_assignment``. On real tracker outputs it reproduces TrackEval's
integer counts exactly (see ``tests/test_metrics.py``).

Preprocessing, per frame (as ``MotChallenge2DBox.get_preprocessed_seq_data``):

* MOT16/17/20 gt (9 columns, with classes): hypothesis boxes are matched one-to-one (Hungarian,
  IoU >= 0.5) against *all* gt boxes of the frame, whatever their class or conf; hypothesis boxes
  matched to a distractor (2 person_on_vehicle, 7 static_person, 8 distractor, 12 reflection;
  MOT20 adds 6 non_mot_vehicle) are removed. Then only gt rows with class 1 (pedestrian) and
  conf != 0 are kept (conf is truncated to an integer first, as TrackEval reads it); the other
  classes (3-6, 9-11, 13) just take part in that matching and are dropped.
* MOT15 gt (10 columns, no class): TrackEval never preprocesses MOT15 (its ``DO_PREPROC`` is
  ignored for ``BENCHMARK='MOT15'``): rows with flag 0 are simply dropped from the gt, and no
  hypothesis box is removed -- a box on a flag-0 (ignored) person that matches nothing else is
  a false positive. We do the same. (``benchmark="auto"`` picks MOT15 when every gt row is class
  1, which is how ``read_gt`` reads a 10-column file; for such gt both paths give identical
  results anyway, since there is no distractor to match.)

Conventions: ratio metrics are percentages (MOTA 100 = perfect); MOTP is the mean IoU of the
CLEAR matches, in % (MOTChallenge's convention, higher is better); HOTA, DetA, AssA, LocA,
DetRe, DetPr, AssRe, AssPr are averaged over alpha = 0.05, 0.10, ..., 0.95. MT/PT/ML are counts
(MTR/PTR/MLR their ratios): MT is a gt track matched in > 80% of its frames, ML in < 20%.
Sequences are combined as TrackEval does (:func:`combine`): counts are summed and the metrics
recomputed from the sums; HOTA is recomputed per alpha from summed TP/FN/FP and summed
association sums (TrackEval's TP-weighted average of AssA), never averaged over sequences.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from mot_jax.data.motchallenge import (GroundTruth, TrackRows, read_gt, read_results,
                                       read_seqinfo)
from mot_jax.errors import DataFormatError, InputError, MotJaxWarning

EVALUATOR_NAME = "mot_jax.eval.metrics (follows TrackEval 1.3.0 MOTChallenge2DBox)"

IOU_THRESHOLD = 0.5
ALPHAS = np.arange(0.05, 0.99, 0.05)  # TrackEval's HOTA thresholds (19 values)
PEDESTRIAN = 1
VALID_CLASSES = tuple(range(1, 14))
DISTRACTOR_CLASSES = (2, 7, 8, 12)  # person_on_vehicle, static_person, distractor, reflection
MOT20_DISTRACTOR_CLASSES = (2, 6, 7, 8, 12)  # MOT20 adds non_mot_vehicle
BENCHMARKS = ("auto", "MOT15", "MOT16", "MOT17", "MOT20")

_EPS = np.finfo(np.float64).eps

# Per-sequence raw counts that combine() sums (scalars, or arrays over ALPHAS).
COUNT_KEYS = ("num_frames", "num_gt_dets", "num_hyp_dets", "num_gt_ids", "num_hyp_ids", "TP",
              "FP", "FN", "IDsw", "MT", "PT", "ML", "Frag", "MOTP_sum", "IDTP", "IDFP", "IDFN")
ALPHA_COUNT_KEYS = ("HOTA_TP", "HOTA_FN", "HOTA_FP", "AssA_sum", "AssRe_sum", "AssPr_sum",
                    "LocA_sum")


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
  """IoU [n, m] between x,y,w,h boxes a [n, 4] and b [m, 4], float64, by broadcasting.

  The arithmetic is TrackEval's (corners first, areas from the corners), so values agree bit
  for bit and matches at exactly IoU 0.5 fall the same way.
  """
  a = np.asarray(a, np.float64).reshape(-1, 4)
  b = np.asarray(b, np.float64).reshape(-1, 4)
  a0, a1 = a[:, None, :2], a[:, None, :2] + a[:, None, 2:]
  b0, b1 = b[None, :, :2], b[None, :, :2] + b[None, :, 2:]
  wh = np.maximum(np.minimum(a1, b1) - np.maximum(a0, b0), 0)
  inter = wh[..., 0] * wh[..., 1]
  area_a = (a1[..., 0] - a0[..., 0]) * (a1[..., 1] - a0[..., 1])  # [n, 1]
  area_b = (b1[..., 0] - b0[..., 0]) * (b1[..., 1] - b0[..., 1])  # [1, m]
  union = area_a + area_b - inter
  inter = np.where((area_a <= _EPS) | (area_b <= _EPS) | (union <= _EPS), 0.0, inter)
  return inter / np.where(union <= _EPS, 1.0, union)


# ----------------------------------------------------------------------------- preprocessing

def _frame_bounds(frame: np.ndarray, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
  """Stable order by frame and the [num_frames + 1] slice bounds of frames 1..num_frames."""
  order = np.argsort(frame, kind="stable")
  return order, np.searchsorted(frame[order], np.arange(1, num_frames + 2))


def _check_rows(name: str, frame: np.ndarray, ids: np.ndarray, num_frames: int,
                path: str = "") -> None:
  # The readers check the same per line; this names the file for rows built in memory.
  where = f"{path}: " if path else ""
  if frame.size and (frame.min() < 1 or frame.max() > num_frames):
    raise InputError(f"{where}{name} has frames outside 1..{num_frames} "
                     f"(got {frame.min()}..{frame.max()})")
  order = np.lexsort((ids, frame))
  f, i = frame[order], ids[order]
  dup = np.nonzero((f[1:] == f[:-1]) & (i[1:] == i[:-1]))[0]
  if dup.size:
    raise InputError(f"{where}{name} repeats track id {i[dup[0]]} in frame {f[dup[0]]} (ids "
                     "must be unique per frame)")


def _resolve_benchmark(gt: GroundTruth, benchmark: str) -> str:
  if benchmark not in BENCHMARKS:
    raise InputError(f"benchmark must be one of {BENCHMARKS}, got {benchmark!r}")
  if benchmark == "auto":
    return "MOT17" if np.any(np.asarray(gt.cls) != PEDESTRIAN) else "MOT15"
  return benchmark


def _preprocess(gt: GroundTruth, hyp: TrackRows, num_frames: int, benchmark: str):
  """Returns per-frame (gt ids, hyp ids, IoU [n_gt, n_hyp]) with contiguous ids, and counts."""
  g_frame, g_ids = np.asarray(gt.frame, np.int64), np.asarray(gt.ids, np.int64)
  h_frame, h_ids = np.asarray(hyp.frame, np.int64), np.asarray(hyp.ids, np.int64)
  g_boxes = np.asarray(gt.boxes, np.float64).reshape(-1, 4)
  h_boxes = np.asarray(hyp.boxes, np.float64).reshape(-1, 4)
  g_cls = np.asarray(gt.cls, np.int64)
  _check_rows("ground truth", g_frame, g_ids, num_frames, gt.path)
  _check_rows("hypothesis", h_frame, h_ids, num_frames, hyp.path)
  mot15 = benchmark == "MOT15"
  if not mot15:
    bad = np.setdiff1d(np.unique(g_cls), VALID_CLASSES)
    if bad.size:
      raise InputError(f"ground truth has invalid MOTChallenge classes {bad.tolist()} "
                       "(valid: 1..13); evaluate it with benchmark='MOT15' to skip classes")
  distractors = MOT20_DISTRACTOR_CLASSES if benchmark == "MOT20" else DISTRACTOR_CLASSES
  g_distractor = np.isin(g_cls, distractors)
  # TrackEval reads conf as float then .astype(int): truncation toward zero.
  g_keep = np.trunc(np.asarray(gt.conf, np.float64)) != 0
  if not mot15:
    g_keep &= g_cls == PEDESTRIAN
  g_order, g_bounds = _frame_bounds(g_frame, num_frames)
  h_order, h_bounds = _frame_bounds(h_frame, num_frames)

  frames = []
  for t in range(num_frames):
    gi = g_order[g_bounds[t]:g_bounds[t + 1]]
    hi = h_order[h_bounds[t]:h_bounds[t + 1]]
    sim = box_iou(g_boxes[gi], h_boxes[hi])
    h_keep = np.ones(len(hi), bool)
    if not mot15 and len(gi) and len(hi):
      scores = np.where(sim < IOU_THRESHOLD - _EPS, 0.0, sim)
      rows, cols = linear_sum_assignment(-scores)
      ok = scores[rows, cols] > _EPS
      rows, cols = rows[ok], cols[ok]
      h_keep[cols[g_distractor[gi[rows]]]] = False
    gk = g_keep[gi]
    frames.append((gi[gk], hi[h_keep], sim[gk][:, h_keep]))

  # Relabel ids (of the rows that survive) to 0..n-1.
  kept_g = np.concatenate([f[0] for f in frames]) if frames else np.zeros(0, np.int64)
  kept_h = np.concatenate([f[1] for f in frames]) if frames else np.zeros(0, np.int64)
  g_uniq, g_lab = np.unique(g_ids[kept_g], return_inverse=True)
  h_uniq, h_lab = np.unique(h_ids[kept_h], return_inverse=True)
  out, i, j = [], 0, 0
  for gi, hi, sim in frames:
    out.append((g_lab[i:i + len(gi)], h_lab[j:j + len(hi)], sim))
    i, j = i + len(gi), j + len(hi)
  counts = dict(num_frames=int(num_frames), num_gt_dets=int(len(kept_g)),
                num_hyp_dets=int(len(kept_h)), num_gt_ids=int(len(g_uniq)),
                num_hyp_ids=int(len(h_uniq)))
  return out, counts


# ----------------------------------------------------------------------------- metrics

def _clear(frames, num_gt_ids: int) -> dict:
  """CLEAR counts (TrackEval clear.py): continuing last step's pairs first, then max IoU."""
  prev_id = np.full(num_gt_ids, np.nan)  # last hyp id matched to each gt (any time before)
  prev_step = np.full(num_gt_ids, np.nan)  # hyp id matched at the last evaluated step
  gt_count = np.zeros(num_gt_ids)
  matched = np.zeros(num_gt_ids)
  frag = np.zeros(num_gt_ids)
  tp = fp = fn = idsw = 0
  motp_sum = 0.0
  for g, h, sim in frames:
    if len(g) == 0:
      fp += len(h)
      continue
    if len(h) == 0:
      fn += len(g)
      gt_count[g] += 1
      continue
    score = 1000.0 * (h[None, :] == prev_step[g][:, None]) + sim
    score[sim < IOU_THRESHOLD - _EPS] = 0.0
    rows, cols = linear_sum_assignment(-score)
    ok = score[rows, cols] > _EPS
    rows, cols = rows[ok], cols[ok]
    mg, mh = g[rows], h[cols]
    last = prev_id[mg]
    idsw += int(np.sum(~np.isnan(last) & (mh != last)))
    gt_count[g] += 1
    matched[mg] += 1
    was_untracked = np.isnan(prev_step)
    prev_id[mg] = mh
    prev_step[:] = np.nan
    prev_step[mg] = mh
    frag += was_untracked & ~np.isnan(prev_step)
    tp += len(rows)
    fn += len(g) - len(rows)
    fp += len(h) - len(rows)
    motp_sum += float(sim[rows, cols].sum())
  ratio = matched[gt_count > 0] / gt_count[gt_count > 0]
  mt = int(np.sum(ratio > 0.8))
  pt = int(np.sum(ratio >= 0.2)) - mt
  return dict(TP=tp, FP=fp, FN=fn, IDsw=idsw, MT=mt, PT=pt, ML=num_gt_ids - mt - pt,
              Frag=int(np.sum(frag[frag > 0] - 1)), MOTP_sum=motp_sum)


def _pair_counts(frames, num_gt_ids, num_hyp_ids):
  """Per-id detection counts [G], [T] (float)."""
  g_all = np.concatenate([f[0] for f in frames]) if frames else np.zeros(0, np.int64)
  h_all = np.concatenate([f[1] for f in frames]) if frames else np.zeros(0, np.int64)
  return (np.bincount(g_all, minlength=num_gt_ids).astype(np.float64),
          np.bincount(h_all, minlength=num_hyp_ids).astype(np.float64))


def _identity(frames, num_gt_ids: int, num_hyp_ids: int, gt_count, hyp_count) -> dict:
  """IDTP/IDFP/IDFN from the optimal one-to-one gt-id/hyp-id assignment (identity.py)."""
  G, T = num_gt_ids, num_hyp_ids
  n_gt, n_hyp = int(gt_count.sum()), int(hyp_count.sum())
  if n_hyp == 0 or n_gt == 0:
    return dict(IDTP=0, IDFP=n_hyp, IDFN=n_gt)
  keys = []
  for g, h, sim in frames:
    r, c = np.nonzero(sim >= IOU_THRESHOLD)
    keys.append(g[r] * T + h[c])
  potential = np.bincount(np.concatenate(keys), minlength=G * T).reshape(G, T).astype(float)
  rows, cols, fn_mat, fp_mat = identity_assignment(gt_count, hyp_count, potential)
  idfn = int(fn_mat[rows, cols].sum())
  idfp = int(fp_mat[rows, cols].sum())
  return dict(IDTP=n_gt - idfn, IDFP=idfp, IDFN=idfn)


def identity_assignment(gt_count, hyp_count, potential):
  """TrackEval identity.py's optimal one-to-one gt-id / hyp-id assignment.

  Args:
    gt_count: [G] detections per gt id; hyp_count: [T] per hyp id; potential: [G, T] frames
      in which each pair overlaps at IoU >= 0.5.
  Returns:
    (rows, cols, fn_mat, fp_mat): the assignment over the [G + T, G + T] cost matrices (a row
    r < G matched to a column c < T pairs gt id r with hyp id c).
  """
  G, T = len(gt_count), len(hyp_count)
  n = G + T
  fn_mat, fp_mat = np.zeros((n, n)), np.zeros((n, n))
  fp_mat[G:, :T] = 1e10
  fn_mat[:G, T:] = 1e10
  fn_mat[:G, :T] = gt_count[:, None] - potential
  fn_mat[np.arange(G), T + np.arange(G)] = gt_count
  fp_mat[:G, :T] = hyp_count[None, :] - potential
  fp_mat[G + np.arange(T), np.arange(T)] = hyp_count
  rows, cols = linear_sum_assignment(fn_mat + fp_mat)
  return rows, cols, fn_mat, fp_mat


def _hota(frames, num_gt_ids: int, num_hyp_ids: int, gt_count, hyp_count) -> dict:
  """HOTA counts per alpha (hota.py): TP/FN/FP and the association and localisation sums."""
  A = len(ALPHAS)
  G, T = num_gt_ids, num_hyp_ids
  n_gt, n_hyp = int(gt_count.sum()), int(hyp_count.sum())
  res = {k: np.zeros(A) for k in ALPHA_COUNT_KEYS}
  if n_gt == 0 or n_hyp == 0:
    res["HOTA_FN"][:] = n_gt
    res["HOTA_FP"][:] = n_hyp
    return res
  # Global alignment between ids: soft (IoU-weighted, normalised) co-occurrence Jaccard.
  potential = np.zeros((G, T))
  for g, h, sim in frames:
    if sim.size:
      denom = sim.sum(0)[None, :] + sim.sum(1)[:, None] - sim
      sim_iou = np.zeros_like(sim)
      mask = denom > _EPS
      sim_iou[mask] = sim[mask] / denom[mask]
      potential[g[:, None], h[None, :]] += sim_iou
  align = potential / (gt_count[:, None] + hyp_count[None, :] - potential)
  mg, mh, ms = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0)]
  for g, h, sim in frames:
    if sim.size:
      rows, cols = linear_sum_assignment(-(align[g[:, None], h[None, :]] * sim))
      mg.append(g[rows])
      mh.append(h[cols])
      ms.append(sim[rows, cols])
  mg, mh, ms = np.concatenate(mg), np.concatenate(mh), np.concatenate(ms)
  ok = ms[None, :] >= ALPHAS[:, None] - _EPS  # [A, M]
  tp = ok.sum(1).astype(np.float64)
  res["HOTA_TP"] = tp
  res["HOTA_FN"] = n_gt - tp
  res["HOTA_FP"] = n_hyp - tp
  res["LocA_sum"] = (ok * ms[None, :]).sum(1)
  # Matches per (alpha, gt id, hyp id) pair, over the pairs that ever match.
  pairs, inv = np.unique(mg * T + mh, return_inverse=True)
  a_idx, m_idx = np.nonzero(ok)
  mc = np.bincount(a_idx * len(pairs) + inv[m_idx],
                   minlength=A * len(pairs)).reshape(A, len(pairs)).astype(np.float64)
  gc, hc = gt_count[pairs // T], hyp_count[pairs % T]
  res["AssA_sum"] = (mc * mc / np.maximum(1, gc + hc - mc)).sum(1)
  res["AssRe_sum"] = (mc * mc / np.maximum(1, gc)).sum(1)
  res["AssPr_sum"] = (mc * mc / np.maximum(1, hc)).sum(1)
  return res


def _finalize(c: Mapping) -> dict:
  """Adds the metrics (percentages) computed from the raw counts ``c``."""
  r = dict(c)
  pct = lambda num, den: 100.0 * float(num) / max(1.0, float(den))
  tp, fp, fn, idsw = c["TP"], c["FP"], c["FN"], c["IDsw"]
  n_ids = c["MT"] + c["PT"] + c["ML"]
  r.update(MOTA=pct(tp - fp - idsw, tp + fn), MODA=pct(tp - fp, tp + fn),
           MOTP=pct(c["MOTP_sum"], tp), recall=pct(tp, tp + fn), precision=pct(tp, tp + fp),
           MTR=pct(c["MT"], n_ids), PTR=pct(c["PT"], n_ids), MLR=pct(c["ML"], n_ids))
  idtp, idfp, idfn = c["IDTP"], c["IDFP"], c["IDFN"]
  r.update(IDF1=pct(idtp, idtp + 0.5 * idfp + 0.5 * idfn), IDP=pct(idtp, idtp + idfp),
           IDR=pct(idtp, idtp + idfn))
  htp, hfn, hfp = (np.asarray(c[k], np.float64) for k in ("HOTA_TP", "HOTA_FN", "HOTA_FP"))
  den = np.maximum(1, htp)
  det_a = htp / np.maximum(1, htp + hfn + hfp)
  ass_a = np.asarray(c["AssA_sum"]) / den
  hota = np.sqrt(det_a * ass_a)
  loc_a = np.maximum(1e-10, np.asarray(c["LocA_sum"])) / np.maximum(1e-10, htp)
  r.update(HOTA=100 * float(hota.mean()), DetA=100 * float(det_a.mean()),
           AssA=100 * float(ass_a.mean()),
           DetRe=100 * float((htp / np.maximum(1, htp + hfn)).mean()),
           DetPr=100 * float((htp / np.maximum(1, htp + hfp)).mean()),
           AssRe=100 * float((np.asarray(c["AssRe_sum"]) / den).mean()),
           AssPr=100 * float((np.asarray(c["AssPr_sum"]) / den).mean()),
           LocA=100 * float(loc_a.mean()), HOTA_alpha=100 * hota)
  return r


# ----------------------------------------------------------------------------- API

def evaluate_sequence(gt: GroundTruth, hyp: TrackRows, num_frames: int, *,
                      benchmark: str = "auto") -> dict:
  """Evaluates one sequence the way TrackEval's MOTChallenge2DBox does.

  Args:
    gt: every gt row of the sequence (all classes; preprocessing picks what counts).
    hyp: the tracker's rows.
    num_frames: the sequence length (seqinfo seqLength); rows must lie in frames 1..num_frames.
    benchmark: "MOT16"/"MOT17" (distractor preprocessing), "MOT20" (class 6 also a distractor),
      "MOT15" (no preprocessing, flag-0 gt dropped) or "auto" (MOT17 if any gt row has a class
      other than 1, else MOT15; see the module docstring).

  Returns:
    A dict of metrics (MOTA, MOTP, MODA, IDF1, IDP, IDR, HOTA, DetA, AssA, LocA, DetRe, DetPr,
    AssRe, AssPr, recall, precision, MTR, PTR, MLR: percentages) and raw counts (TP, FP, FN,
    IDsw, MT, PT, ML, Frag, IDTP, IDFP, IDFN, num_* and the per-alpha HOTA arrays) that
    :func:`combine` sums. ``HOTA_alpha`` is HOTA per alpha (%).
  """
  bench = _resolve_benchmark(gt, benchmark)
  frames, counts = _preprocess(gt, hyp, int(num_frames), bench)
  gt_count, hyp_count = _pair_counts(frames, counts["num_gt_ids"], counts["num_hyp_ids"])
  counts.update(_clear(frames, counts["num_gt_ids"]))
  counts.update(_identity(frames, counts["num_gt_ids"], counts["num_hyp_ids"], gt_count,
                          hyp_count))
  counts.update(_hota(frames, counts["num_gt_ids"], counts["num_hyp_ids"], gt_count, hyp_count))
  res = _finalize(counts)
  res["benchmark"] = bench
  return res


def combine(per_seq: Iterable[Mapping] | Mapping[str, Mapping]) -> dict:
  """Combines per-sequence results as TrackEval does: sums the counts, recomputes metrics."""
  items = list(per_seq.values()) if isinstance(per_seq, Mapping) else list(per_seq)
  c = {k: sum((r[k] for r in items), 0) for k in COUNT_KEYS}
  c["MOTP_sum"] = float(c["MOTP_sum"])
  for k in ALPHA_COUNT_KEYS:
    c[k] = sum((np.asarray(r[k], np.float64) for r in items), np.zeros(len(ALPHAS)))
  return _finalize(c)


def _empty_rows(path: str = "") -> TrackRows:
  return TrackRows(frame=np.zeros(0, np.int64), ids=np.zeros(0, np.int64),
                   boxes=np.zeros((0, 4)), scores=np.zeros(0), path=path)


def evaluate_folders(gt_seq_dirs: Sequence[str | os.PathLike], results_dir: str | os.PathLike,
                     *, benchmark: str = "auto",
                     allow_missing: bool = False) -> tuple[dict[str, dict], dict]:
  """Evaluates ``results_dir/<seq name>.txt`` against each ``SEQ/gt/gt.txt``.

  The sequence name and length come from ``SEQ/seqinfo.ini``. Every folder and result file is
  looked up before any sequence is scored.

  Args:
    allow_missing: a missing result file is evaluated as an empty hypothesis (every gt box a
      miss) with a warning; False makes it an error (``mot-jax eval`` without
      ``--allow-missing``).

  Returns:
    (per_seq: {name: result dict}, combined: result dict).

  Raises:
    DataFormatError: a missing or malformed seqinfo.ini, gt or result file.
    ValueError: two folders of one sequence name.
  """
  results_dir = Path(results_dir)
  jobs, seen, missing = [], {}, []
  for seq_dir in gt_seq_dirs:
    seq_dir = Path(seq_dir)
    info = read_seqinfo(seq_dir)
    if info.name in seen:
      raise InputError(f"{seq_dir}: given twice" if seen[info.name].resolve() == seq_dir.resolve()
                       else f"{seq_dir} and {seen[info.name]} are both sequence {info.name!r} "
                       "(the name in their seqinfo.ini)")
    seen[info.name] = seq_dir
    path = results_dir / f"{info.name}.txt"
    if not path.is_file() and (results_dir / f"{seq_dir.name}.txt").is_file():
      path = results_dir / f"{seq_dir.name}.txt"
    if not path.is_file():
      missing.append(path)
    jobs.append((seq_dir, info, path))
  if missing and not allow_missing:
    more = ""
    if len(missing) > 1:
      others = [p.name for p in missing[1:4]] + (["..."] if len(missing) > 4 else [])
      more = f", nor {len(missing) - 1} more ({', '.join(others)})"
    raise DataFormatError(missing[0], None, f"file not found{more}: {len(missing)} of "
                          f"{len(jobs)} sequences have no result file; pass --allow-missing "
                          "to score them as empty")
  per_seq = {}
  for seq_dir, info, path in jobs:
    gt = read_gt(seq_dir / "gt" / "gt.txt", info.seq_length)
    if path.is_file():
      hyp = read_results(path, info.seq_length)
      _warn_if_outside_image(path, hyp, info)
    else:
      warnings.warn(f"no result file {path} for sequence {info.name}: evaluating it as an "
                    "empty hypothesis", MotJaxWarning, stacklevel=2)
      hyp = _empty_rows(os.fspath(path))
    per_seq[info.name] = evaluate_sequence(gt, hyp, info.seq_length, benchmark=benchmark)
  return per_seq, combine(per_seq)


def _warn_if_outside_image(path: Path, hyp: TrackRows, info) -> None:
  """Warns when most of a result file's boxes lie outside its sequence's image (results of
  another sequence, or of other image coordinates, scored against this ground truth)."""
  b = np.asarray(hyp.boxes, np.float64)
  if len(b) < 10:
    return
  outside = ((b[:, 0] + b[:, 2] < 0) | (b[:, 0] > info.im_width) | (b[:, 1] + b[:, 3] < 0)
             | (b[:, 1] > info.im_height))
  if outside.mean() > 0.25:
    warnings.warn(f"{path}: {100 * outside.mean():.0f}% of its boxes lie outside the "
                  f"{info.im_width}x{info.im_height} image of {info.name} (results of another "
                  f"sequence?)", MotJaxWarning, stacklevel=3)


TABLE_COLUMNS = ("MOTA", "MOTP", "IDF1", "HOTA", "MT", "ML", "IDsw", "FP", "FN", "Frag")
_PERCENT_COLUMNS = ("MOTA", "MOTP", "IDF1", "HOTA")


def format_table(per_seq: Mapping[str, Mapping], combined: Mapping | None = None) -> str:
  """A markdown table: one row per sequence, then COMBINED (percentages to 1 decimal)."""
  head = "| Sequence | " + " | ".join(TABLE_COLUMNS) + " |"
  rule = "|---|" + "---:|" * len(TABLE_COLUMNS)

  def row(name, r):
    cells = [f"{r[k]:.1f}" if k in _PERCENT_COLUMNS else f"{int(r[k])}" for k in TABLE_COLUMNS]
    return f"| {name} | " + " | ".join(cells) + " |"

  lines = [head, rule] + [row(name, r) for name, r in per_seq.items()]
  if combined is not None:
    lines.append(row("COMBINED", combined))
  return "\n".join(lines) + "\n"
