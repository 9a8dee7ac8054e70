"""KITTI 3D tracking evaluation as AB3DMOT does it: sAMOTA, AMOTA, AMOTP, and MOTA, MOTP, IDsw
at the best score threshold.

Reference: AB3DMOT (github xinshuoweng/AB3DMOT, commit 61f3bd72) ``scripts/KITTI/evaluate.py``
run as ``evaluate.py NAME 1 3D 0.25``, which is how its README reports KITTI val numbers. Its
rules are re-implemented here from the description below (no code taken); where the script
has a quirk that changes numbers, the quirk is reproduced and named.

Per class (``car``, ``pedestrian``, ``cyclist``; evaluated separately) and per sequence:

* Rows taking part, gt and tracker alike, are those whose lower-case type *contains* one of the
  class's names: ``car`` -> "car", "van"; ``pedestrian`` -> "pedestrian", "person_sitting";
  ``cyclist`` -> "cyclist"; plus "dontcare" for all. (The KITTI tracking labels spell a sitting
  person "Person", which contains neither, so AB3DMOT never loads them: a tracker box on one is
  a false positive.) Rows with id -1 that are not DontCare are dropped. Gt DontCare rows are
  ignore regions; tracker rows are used whatever their type.
* Score threshold: each tracker track's score is the mean of its rows' scores over the
  sequence (17-column rows score -1); tracks whose mean is below the threshold are dropped.
* Per frame, gt and tracker boxes are matched by the Hungarian method on cost 1 - IoU3D,
  pairs with cost > 1 - 0.25 excluded (3D IoU >= 0.25, the same for all three classes; the
  script's default for 3D is also 0.25). Every match counts as a TP for MOTP and recall.
* A gt box is *ignored* when its occlusion > 2, its truncation > 0 (read as integers) or it is
  a neighbouring class (a Van for ``car``; ``person_sitting`` for ``pedestrian``): unmatched it
  is no FN, matched it is no FN and its tracker box no FP (an "ignored TP": still counted in
  TP, MOTP and recall, as the script does).
* An unmatched tracker box is ignored (no FP) when it is a neighbouring class (type "van" for
  ``car``), its 2D box height |y2 - y1| is <= 25 px, or more than half of its 2D box lies inside
  a DontCare region (intersection / tracker box area > 0.5). **So a tracker must write real
  projected 2D boxes**: with -1 placeholders every unmatched box is "tiny" and no false
  positive is ever counted.
* MOTA = 1 - (FN + FP + IDsw) / n_gt, n_gt the gt boxes not ignored; MOTP = mean 3D IoU of all
  matches; sMOTA_r = clip(1 - (FN + FP + IDsw - (1 - r) n_gt) / (r n_gt), 0, 1).
* ID switches, fragmentations and MT/PT/ML come from each gt trajectory (the list, over the
  frames where that gt exists, of the matched tracker id or -1), skipping ignored frames: a
  switch is counted when the tracker id differs from the last one seen, the previous entry is
  not -1 and neither is the current one (so a change of id across a miss is no switch).
  MT / ML: tracked ratio > 0.8 / < 0.2, a trajectory with no match at all is ML; trajectories
  ignored in every frame are left out. (Quirk: the first entry counts as tracked even when
  ignored.)

Recall sweep (sAMOTA, AMOTA, AMOTP): a first pass with no threshold collects the scores of all
matched tracker boxes; sorted high to low, the k-th (1-based) reaches recall k / (TP + FN).
Target recalls 0, 1/40, 2/40, ... are assigned greedily: the i-th score becomes the threshold
of the current target when the target is no nearer to the next score's recall than to this
one's, and the last score always takes the current target; the first threshold (recall 0) is
dropped. One pass per threshold gives MOTA, MOTP and sMOTA at that target recall r;
sAMOTA / AMOTA / AMOTP are their *sums* divided by 40 (recalls never reached count as 0). The
"best" threshold is the first with the highest MOTA (> 0; else none), and a last pass at it
gives the MOTA, MOTP, IDsw, ... reported beside the averages.

Quirks of the script reproduced because they change numbers:

* Passes run in the script's order (no threshold, the sweep, the best threshold), and each
  pass replaces every row's score by its track mean *in place*, so the next pass averages
  already-averaged scores (Python's ``sum``; a track's mean can move by an ulp per pass, which
  matters when it equals a threshold).
* A tracker row matched in any earlier pass stays "valid" for good: unmatched in a later pass
  it is never ignored (van, tiny, DontCare), so it is a false positive.

All metrics are returned in % (the script prints fractions: its MOTA 0.8624 reads 86.24 here).
Sequence lengths and the result reader are :mod:`mot_jax.eval.kitti`'s. 3D IoU is
``mot_jax.boxes3d.iou3d_matrix`` (boxes x, y, z, h, w, l, ry in camera coordinates, y at the
box bottom; the project's one overlap implementation), evaluated in float64 (as the script's
polygon clipping is) on the candidate pairs of all frames of a sequence at once, in jitted
chunks of a fixed size (:func:`iou3d_pairs`). On the perturbed val outputs of
``tests/test_eval_kitti.py`` every count equals the script's and every percentage agrees to
1e-12.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from mot_jax.data.kitti import KittiLabels
from mot_jax.errors import DataFormatError, InputError
from mot_jax.eval import kitti as _k2d

EVALUATOR_NAME = ("mot_jax.eval.kitti3d (follows AB3DMOT scripts/KITTI/evaluate.py, commit "
                  "61f3bd72, 3D IoU 0.25)")

CLASSES = ("car", "pedestrian", "cyclist")
LOADED = {"car": ("car", "van"), "pedestrian": ("pedestrian", "person_sitting"),
          "cyclist": ("cyclist",)}
NEIGHBOUR = {"car": "van", "pedestrian": "person_sitting", "cyclist": None}
IOU_THRESHOLD = 0.25
NUM_SAMPLE_POINTS = 41  # recall targets 0, 1/40, ..., 1 (the script's num_sample_pts)
MAX_OCCLUSION = 2
MAX_TRUNCATION = 0
MIN_HEIGHT = 25.0
DONTCARE_IOA = 0.5
NO_SCORE = -1.0  # the score the script gives rows of 17 columns
_NO_THRESHOLD = -10000.0
_GATED = 1e9


@functools.cache
def _pairs_fn():
  import jax
  from mot_jax.boxes3d import iou3d_matrix  # lazy: only 3D evaluation needs it
  return jax.jit(jax.vmap(lambda a, b: iou3d_matrix(a[None], b[None])[0, 0]))


_CHUNK = 4096  # pairs per jitted call: one compile serves every evaluation


def iou3d_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
  """3D IoU of box pairs (a[i], b[i]): a, b [P, 7] (x, y, z, h, w, l, ry) -> [P] float64.

  ``mot_jax.boxes3d.iou3d_matrix`` on each pair, vmapped and jitted, run in float64 in chunks
  of a fixed size (the last one padded), so it compiles once.
  """
  import jax
  a = np.asarray(a, np.float64).reshape(-1, 7)
  b = np.asarray(b, np.float64).reshape(-1, 7)
  n = len(a)
  size = -(-n // _CHUNK) * _CHUNK
  pad = np.tile(np.array([[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0]]), (size - n, 1))
  a, b = np.concatenate([a, pad]), np.concatenate([b, pad])
  out = []
  with jax.enable_x64(True):
    fn = _pairs_fn()
    for i in range(0, size, _CHUNK):
      out.append(np.asarray(jax.device_get(fn(a[i:i + _CHUNK], b[i:i + _CHUNK])), np.float64))
  return np.concatenate(out)[:n] if out else np.zeros(0)


def _loaded(types: np.ndarray, cls: str) -> np.ndarray:
  """The script's substring test: lower-case type contains a class name or "dontcare"."""
  names = LOADED[cls] + ("dontcare",)
  return np.array([any(n in t.lower() for n in names) for t in types], bool).reshape(-1)


@dataclasses.dataclass
class _SeqData:
  """One sequence and class, ready for repeated passes (rows in frame, then file, order).

  Row indices index the sequence's label rows (gt_*) or result rows (trk_*).
  """
  name: str
  frames: list  # per frame: (gt rows [g], tracker rows [t], gated cost [g, t], any pair < gate)
  gt_rows: np.ndarray  # [G'] the gt rows taking part (not DontCare)
  gt_ids: np.ndarray  # [G] int64
  gt_ignored: np.ndarray  # [G] bool: occluded, truncated or neighbouring class
  trajectories: list  # per gt id: its gt rows [n] in frame order
  trk_rows: np.ndarray  # [T'] the tracker rows taking part
  trk_ids: np.ndarray  # [T] int64
  trk_ignorable: np.ndarray  # [T] bool: van / tiny / inside DontCare (if unmatched)
  tracks: list  # per tracker id: its rows [n] in frame order
  scores: np.ndarray  # [T] float64, mutated by every pass (the script's in-place averaging)
  valid: np.ndarray  # [T] bool, matched in some pass so far (the script's sticky flag)


def _frame_groups(frame: np.ndarray, rows: np.ndarray, num_frames: int) -> list[np.ndarray]:
  order = rows[np.argsort(frame[rows], kind="stable")]
  bounds = np.searchsorted(frame[order], np.arange(num_frames + 1))
  return [order[bounds[t]:bounds[t + 1]] for t in range(num_frames)]


def _prepare(seq: str, gt: KittiLabels, res: _k2d.KittiResults, num_frames: int, cls: str,
             iou3d) -> _SeqData:
  g_low = np.char.lower(np.asarray(gt.type, str))
  g_load = _loaded(g_low, cls) & ~((gt.ids == -1) & (g_low != "dontcare"))
  g_dc = g_load & (g_low == "dontcare")
  g_obj = g_load & ~g_dc
  t_load = _loaded(res.type, cls) & ~((res.ids == -1) & (res.type != "dontcare"))
  _k2d.check_unique_ids(res, t_load & (res.type != "dontcare"), f"{cls} (or neighbour class)")
  t_rows = np.nonzero(t_load)[0]
  bad = np.nonzero(~np.all(res.dims[t_rows] > 0, axis=1))[0]
  if bad.size:
    r = t_rows[bad[0]]
    raise DataFormatError(res.path, int(res.line[r]), "expected positive 3D dimensions h w l "
                          "(columns 11-13) for 3D evaluation, got "
                          + " ".join(f"{v:g}" for v in res.dims[r]))
  neighbour = NEIGHBOUR[cls]
  is_neighbour_gt = (g_low == neighbour) if neighbour else np.zeros(len(g_low), bool)
  gt_ignored = ((np.trunc(gt.occluded) > MAX_OCCLUSION)
                | (np.trunc(gt.truncated) > MAX_TRUNCATION) | is_neighbour_gt)
  height = np.abs(res.box2d[:, 1] - res.box2d[:, 3])
  ignorable = height <= MIN_HEIGHT
  if neighbour:
    ignorable |= res.type == neighbour
  g_frames = _frame_groups(gt.frame, np.nonzero(g_obj)[0], num_frames)
  dc_frames = _frame_groups(gt.frame, np.nonzero(g_dc)[0], num_frames)
  t_frames = _frame_groups(res.frame, t_rows, num_frames)
  gt_box = np.concatenate([gt.loc, gt.dims, gt.rot_y[:, None]], axis=1)  # [N, 7]
  trk_box = np.concatenate([res.loc, res.dims, res.rot_y[:, None]], axis=1)
  # Candidate pairs of every frame, scored in one call: pairs whose BEV circumcircles or
  # vertical extents are apart cannot overlap (IoU exactly 0, as the script computes).
  local, pair_g, pair_t = [], [], []
  for t in range(num_frames):
    gi, ti, di = g_frames[t], t_frames[t], dc_frames[t]
    if len(ti) and len(di):
      ignorable[ti] |= np.any(_ioa(res.box2d[ti], gt.box2d[di]) > DONTCARE_IOA, axis=1)
    r = c = np.zeros(0, np.int64)
    if len(gi) and len(ti):
      a, b = gt_box[gi][:, None, :], trk_box[ti][None, :, :]
      reach = (np.hypot(a[..., 4], a[..., 5]) + np.hypot(b[..., 4], b[..., 5])) / 2
      near = ((np.hypot(a[..., 0] - b[..., 0], a[..., 2] - b[..., 2]) <= reach)
              & (a[..., 1] - a[..., 3] < b[..., 1]) & (b[..., 1] - b[..., 3] < a[..., 1]))
      r, c = np.nonzero(near)
      pair_g.append(gi[r])
      pair_t.append(ti[c])
    local.append((r, c))
  iou = np.zeros(0)
  if pair_g and sum(len(p) for p in pair_g):
    iou = np.asarray(iou3d(gt_box[np.concatenate(pair_g)], trk_box[np.concatenate(pair_t)]),
                     np.float64).reshape(-1)
  frames, k = [], 0
  for t, (r, c) in enumerate(local):
    cost = np.ones((len(g_frames[t]), len(t_frames[t])))  # 1 - IoU; 1 where no overlap
    cost[r, c] = 1.0 - iou[k:k + len(r)]
    k += len(r)
    ok = cost <= 1 - IOU_THRESHOLD  # the script's gate, on the cost as it computes it
    frames.append((g_frames[t], t_frames[t], np.where(ok, cost, _GATED), bool(ok.any())))
  g_rows = np.concatenate(g_frames) if g_frames else np.zeros(0, np.int64)
  t_order = np.concatenate(t_frames) if t_frames else np.zeros(0, np.int64)
  scores = np.where(np.isnan(res.score), NO_SCORE, res.score)
  return _SeqData(name=seq, frames=frames, gt_rows=g_rows, gt_ids=gt.ids,
                  gt_ignored=gt_ignored, trajectories=_groups(gt.ids, g_rows),
                  trk_rows=t_order, trk_ids=res.ids, trk_ignorable=ignorable,
                  tracks=_groups(res.ids, t_order), scores=scores.astype(np.float64),
                  valid=np.zeros(len(res.ids), bool))


def _groups(ids: np.ndarray, rows: np.ndarray) -> list[np.ndarray]:
  """``rows`` split by ``ids[rows]``, each group keeping the order of ``rows``."""
  out = {}
  for r in rows.tolist():
    out.setdefault(int(ids[r]), []).append(r)
  return [np.asarray(v, np.int64) for v in out.values()]


def _ioa(a: np.ndarray, regions: np.ndarray) -> np.ndarray:
  """The script's boxoverlap(a, region, "a"): intersection / area of a, 0 without overlap."""
  x1 = np.maximum(a[:, None, 0], regions[None, :, 0])
  y1 = np.maximum(a[:, None, 1], regions[None, :, 1])
  x2 = np.minimum(a[:, None, 2], regions[None, :, 2])
  y2 = np.minimum(a[:, None, 3], regions[None, :, 3])
  w, h = x2 - x1, y2 - y1
  area = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
  ok = (w > 0) & (h > 0)
  return np.where(ok, w * h / np.where(ok, area, 1.0), 0.0)


def _trajectory_stats(traj: list[int], ign: list[bool]) -> tuple[int, int, str | None]:
  """(id switches, fragmentations, "MT"/"PT"/"ML" or None if ignored throughout)."""
  if all(ign):
    return 0, 0, None
  if all(x == -1 for x in traj):
    return 0, 0, "ML"
  idsw = frag = 0
  last = traj[0]
  tracked = 1 if traj[0] >= 0 else 0  # the script counts the first entry even when ignored
  n = len(traj)
  f = 0
  for f in range(1, n):
    if ign[f]:
      last = -1
      continue
    if last != traj[f] and last != -1 and traj[f] != -1 and traj[f - 1] != -1:
      idsw += 1
    if f < n - 1 and traj[f - 1] != traj[f] and last != -1 and traj[f] != -1 \
        and traj[f + 1] != -1:
      frag += 1
    if traj[f] != -1:
      tracked += 1
      last = traj[f]
  if n > 1 and traj[f - 1] != traj[f] and last != -1 and traj[f] != -1 and not ign[f]:
    frag += 1
  ratio = tracked / float(n - sum(ign))
  return idsw, frag, "MT" if ratio > 0.8 else "ML" if ratio < 0.2 else "PT"


def _run_pass(seqs: list[_SeqData], threshold: float, recall: float) -> dict:
  """One pass of the script's compute3rdPartyMetrics(threshold, recall)."""
  tp = fp = fn = itp = ifn = n_gt = n_itr = idsw = frag = 0
  match_iou, tp_scores = [], []
  mtpl = {"MT": 0, "PT": 0, "ML": 0}
  n_traj = n_ignored_traj = 0
  for s in seqs:
    keep = np.ones(len(s.scores), bool)
    for rows in s.tracks:
      vals = s.scores[rows].tolist()
      mean = sum(vals) / float(len(vals))  # the script's mean (Python's sum), written back
      s.scores[rows] = mean
      if mean < threshold:
        keep[rows] = False
    match = np.full(len(s.gt_ids), -1, np.int64)  # tracker row matched to each gt row
    for gi, ti, cost, any_ok in s.frames:
      if not any_ok:
        continue
      sel = keep[ti]
      ti, cost = ti[sel], cost[:, sel]
      if not len(ti):
        continue
      r, c = linear_sum_assignment(cost)
      ok = cost[r, c] < _GATED
      r, c = r[ok], c[ok]
      match[gi[r]] = ti[c]
      match_iou.extend((1 - cost[r, c]).tolist())
      tp_scores.extend(s.scores[ti[c]].tolist())
    s.valid[match[match >= 0]] = True
    g = s.gt_rows
    matched, ign = match[g] >= 0, s.gt_ignored[g]
    n_match = int(np.count_nonzero(matched))
    ign_tp = int(np.count_nonzero(ign & matched))
    ign_fn = int(np.count_nonzero(ign & ~matched))
    kept = s.trk_rows[keep[s.trk_rows]]
    n_ign_trk = int(np.count_nonzero(s.trk_ignorable[kept] & ~s.valid[kept]))
    tp += n_match
    itp += ign_tp
    ifn += ign_fn
    n_gt += len(g) - ign_tp - ign_fn
    fn += len(g) - n_match - ign_fn
    fp += len(kept) - n_match - n_ign_trk
    n_itr += n_ign_trk
    # (a sequence without a box of this class: nothing matched, nothing to index)
    matched_id = (np.where(match >= 0, s.trk_ids[np.maximum(match, 0)], -1)
                  if len(s.trk_ids) else np.full(len(match), -1))
    for rows in s.trajectories:
      n_traj += 1
      a, b, kind = _trajectory_stats(matched_id[rows].tolist(), s.gt_ignored[rows].tolist())
      idsw += a
      frag += b
      if kind is None:
        n_ignored_traj += 1
      else:
        mtpl[kind] += 1
  n_eval_traj = n_traj - n_ignored_traj
  if n_gt == 0:
    mota = moda = smota = -float("inf")
  else:
    mota = 1 - (fn + fp + idsw) / float(n_gt)
    moda = 1 - (fn + fp) / float(n_gt)
    smota = min(1, max(0, 1 - (fn + fp + idsw - (1 - recall) * n_gt) / float(recall * n_gt)))
  # The script adds the matches' IoUs one by one; cumsum adds in the same order.
  total_iou = float(np.cumsum(match_iou)[-1]) if match_iou else 0.0
  motp = 0.0 if tp == 0 else total_iou / float(tp)
  recall_ = 0.0 if fp + tp == 0 or tp + fn == 0 else tp / float(tp + fn)
  precision = 0.0 if fp + tp == 0 or tp + fn == 0 else tp / float(fp + tp)
  f1 = 0.0 if recall_ + precision == 0 else 2 * precision * recall_ / (precision + recall_)
  frac = (lambda k: 0.0) if n_eval_traj == 0 else (lambda k: mtpl[k] / float(n_eval_traj))
  return dict(MOTA=mota, MODA=moda, sMOTA=smota, MOTP=motp, recall=recall_,
              precision=precision, F1=f1, TP=tp, FP=fp, FN=fn, IDsw=idsw, Frag=frag,
              ignored_TP=itp, ignored_FN=ifn, ignored_trk=n_itr, num_gt=n_gt,
              MT=mtpl["MT"], PT=mtpl["PT"], ML=mtpl["ML"], MTR=frac("MT"), PTR=frac("PT"),
              MLR=frac("ML"), num_gt_traj=n_eval_traj, tp_scores=tp_scores,
              threshold=threshold, recall_target=recall)


def recall_thresholds(scores: Sequence[float], num_gt: int,
                      num_points: int = NUM_SAMPLE_POINTS) -> tuple[list[float], list[float]]:
  """The script's getThresholds: score thresholds and their target recalls (first dropped)."""
  s = np.sort(np.asarray(scores, np.float64))[::-1]
  current = 0.0
  thresholds, recalls = [], []
  for i, score in enumerate(s):
    left = (i + 1) / float(num_gt)
    right = (i + 2) / float(num_gt) if i < len(s) - 1 else left
    if (right - current) < (current - left) and i < len(s) - 1:
      continue
    thresholds.append(float(score))
    recalls.append(current)
    current += 1 / (num_points - 1.0)
  return thresholds[1:], recalls[1:]


def evaluate_class_3d(seqs: list[_SeqData]) -> dict:
  """The script's per-class evaluate(): first pass, recall sweep, best-threshold pass."""
  first = _run_pass(seqs, _NO_THRESHOLD, 1.0)
  thresholds, recalls = recall_thresholds(first["tp_scores"], first["TP"] + first["FN"])
  s_motas, motas, motps = [], [], []
  best_mota, best_threshold = 0.0, _NO_THRESHOLD
  for thr, rec in zip(thresholds, recalls):
    r = _run_pass(seqs, thr, rec)
    s_motas.append(r["sMOTA"])
    motas.append(r["MOTA"])
    motps.append(r["MOTP"])
    if r["MOTA"] > best_mota:
      best_threshold, best_mota = thr, r["MOTA"]
  best = _run_pass(seqs, best_threshold, 1.0)
  sums = [0.0, 0.0, 0.0]
  for a, b, c in zip(s_motas, motas, motps):  # the script's running sums
    sums[0] += a
    sums[1] += b
    sums[2] += c
  n = NUM_SAMPLE_POINTS - 1.0
  out = {k: v for k, v in best.items() if k not in ("tp_scores", "recall_target")}
  pct = ("MOTA", "MODA", "sMOTA", "MOTP", "recall", "precision", "F1", "MTR", "PTR", "MLR")
  out.update({k: 100.0 * out[k] for k in pct})
  out.update(sAMOTA=100.0 * sums[0] / n, AMOTA=100.0 * sums[1] / n, AMOTP=100.0 * sums[2] / n,
             best_threshold=best_threshold, thresholds=thresholds, recalls=recalls,
             curve_sMOTA=[100.0 * v for v in s_motas], curve_MOTA=[100.0 * v for v in motas],
             curve_MOTP=[100.0 * v for v in motps])
  return out


def evaluate_kitti_3d(kitti_root: str | os.PathLike, seqs: Sequence[str],
                      results_dir: str | os.PathLike,
                      classes: Sequence[str] = CLASSES, *, iou3d=None) -> dict[str, dict]:
  """Evaluates ``results_dir/NNNN.txt`` in 3D against the KITTI tracking labels, per class.

  Args:
    kitti_root: folder with ``tracking/training/label_02`` (and ``tracking/splits/*.seqmap``
      for the sequence lengths).
    seqs: sequence names ("0001", ...); AB3DMOT evaluates KITTI val (``splits/val.seqmap``).
    results_dir: KITTI tracking result files, all classes in one file per sequence, with 3D
      boxes (h w l x y z ry), projected 2D boxes and scores. A missing file is an empty result,
      with a warning.
    classes: a subset of ("car", "pedestrian", "cyclist").
    iou3d: the pairwise 3D IoU, (a [P, 7], b [P, 7]) -> [P]; default :func:`iou3d_pairs`.

  Returns:
    ``{cls: metrics}``: sAMOTA, AMOTA, AMOTP (%), and at the best threshold MOTA, MODA, sMOTA,
    MOTP, recall, precision, F1, MTR/PTR/MLR (%), TP, FP, FN, IDsw, Frag, MT/PT/ML (counts),
    ignored_TP, ignored_FN, num_gt, best_threshold; plus the sweep (thresholds, recalls,
    curve_sMOTA/MOTA/MOTP). A class with no tracker box is scored as such (sAMOTA = AMOTA = 0,
    MOTA = 0 with gt, -inf without: the script's formula), where the script skips it.

  Raises:
    DataFormatError: malformed label or result files (file, line, what was expected), or a
      scored result row without positive 3D dimensions.
    ValueError: an unknown class, or a sequence given twice.
  """
  iou3d = iou3d_pairs if iou3d is None else iou3d
  classes = tuple(c.lower() for c in classes)
  bad = [c for c in classes if c not in CLASSES]
  if bad or not classes:
    raise InputError(f"classes: KITTI 3D evaluates a non-empty subset of {CLASSES}, got "
                     f"{tuple(classes)}")
  seqs = [str(s).zfill(4) for s in seqs]
  if len(set(seqs)) != len(seqs):
    raise InputError(f"seqs: a sequence is given twice in {seqs}")
  loaded = [_k2d.load_sequence(kitti_root, seq, results_dir) for seq in seqs]
  out = {}
  for c in classes:
    data = [_prepare(seq, gt, res, n, c, iou3d)
            for seq, (gt, res, n) in zip(seqs, loaded)]
    out[c] = evaluate_class_3d(data)
  return out


TABLE_COLUMNS = ("sAMOTA", "AMOTA", "AMOTP", "MOTA", "MOTP", "IDsw", "Frag", "MTR", "MLR",
                 "FP", "FN")
_INT = ("IDsw", "Frag", "FP", "FN")
_HEADERS = {"MTR": "MT%", "MLR": "ML%"}


def format_kitti3d_table(results: Mapping[str, Mapping]) -> str:
  """A markdown table, one row per class (percentages to 2 decimals, as AB3DMOT reports)."""
  head = "| Class | " + " | ".join(_HEADERS.get(k, k) for k in TABLE_COLUMNS) + " |"
  rule = "|---|" + "---:|" * len(TABLE_COLUMNS)
  lines = [head, rule]
  for cls, r in results.items():
    cells = [f"{int(r[k])}" if k in _INT else f"{r[k]:.2f}" for k in TABLE_COLUMNS]
    lines.append(f"| {cls} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"
