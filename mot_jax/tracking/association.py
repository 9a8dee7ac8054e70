"""Host-side association: gating (eq. 5), min-cost matching, Deep SORT's matching cascade.

Everything here is NumPy/SciPy on small [tracks, detections] matrices that the jitted step
computed; nothing here touches the device.

Two matching rules (``tracker.matching``), differing only in what the Hungarian step sees in the
cells that are not admissible (gated by eq. 5, or costlier than the acceptance threshold):

* ``"deepsort"``: Deep SORT's ``min_cost_matching``: such cells are set to just above the
  threshold before the assignment and pairs above it are rejected after. One good match beats
  two poor ones: IoU [[0.9, 0.4], [0.4, 0]] with gate 0.7 gives one match (at 0.9).
* ``"max_matches"``: such cells keep the gating constant K (a large number) and only pairs above
  the threshold are rejected after: the Hungarian step maximises the number of admissible
  matches first (two matches at 0.4 in the example above).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

INFTY_COST = 1e5
MATCHING_RULES = ("deepsort", "max_matches")
_CLAMP_EPS = 1e-5  # Deep SORT's: inadmissible cells cost max_distance + 1e-5

_NO_MATCHES = np.zeros((0, 2), np.int64)


def _pairs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
  """[M, 2] int64 (row, col) pairs (``np.stack`` costs several times more per call, and the
  host runs a few of these per frame)."""
  out = np.empty((len(rows), 2), np.int64)
  out[:, 0] = rows
  out[:, 1] = cols
  return out


def _sub(cost: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
  """cost[rows][:, cols] (``take`` is ~5x faster than ``np.ix_`` indexing on these sizes)."""
  return cost.take(rows, axis=0).take(cols, axis=1)


def _members(idx: np.ndarray, n: int) -> np.ndarray:
  """The sorted distinct values of idx, all in [0, n) (``np.unique`` sorts, several times slower)."""
  mask = np.zeros(n, bool)
  mask[idx] = True
  return np.flatnonzero(mask)


def gate_cost_matrix(cost: np.ndarray, distance: np.ndarray, gate: float,
                     gating_constant: float = INFTY_COST,
                     admissible: np.ndarray | None = None) -> np.ndarray:
  """Eq. 5: a_ij = c_ij if d_ij < T (and the pair is otherwise ``admissible``) else K."""
  ok = distance < gate
  if admissible is not None:
    ok &= admissible
  return np.where(ok, cost, gating_constant)


def min_cost_matching(cost: np.ndarray, max_cost: float, track_idx: np.ndarray,
                      det_idx: np.ndarray, rule: str = "deepsort"):
  """Optimal assignment on cost[track_idx][:, det_idx]; accepts pairs with cost <= max_cost.

  Rows and columns without a single admissible (<= max_cost) cell cannot take part in an
  accepted match under either rule, so they are dropped before the assignment (it keeps the
  cascade's per-level matrices tiny, which is most of the host's time per frame; the tests check
  it against the rules on the full matrix).

  Returns:
    (matches [M, 2] int (track, det), unmatched_tracks [int], unmatched_dets [int]) in the
    indices of the full matrix.
  """
  if len(track_idx) == 0 or len(det_idx) == 0:
    return _NO_MATCHES, track_idx, det_idx
  sub = _sub(cost, track_idx, det_idx)
  admissible = sub <= max_cost
  r, c = np.nonzero(admissible)
  if not len(r):
    return _NO_MATCHES, track_idx, det_idx
  rl, cl = r.tolist(), c.tolist()  # a few dozen ints: Python sets beat NumPy calls here
  if len(set(rl)) == len(rl) and len(set(cl)) == len(cl):
    # Every admissible cell is alone in its row and column: under either rule the optimal
    # assignment takes exactly these pairs (the common case with tight gates), no solver needed.
    rows, cols = r, c
  else:
    r_idx, c_idx = np.unique(r), np.unique(c)
    sub = _sub(sub, r_idx, c_idx)
    if rule == "deepsort":
      sub = np.where(sub > max_cost, max_cost + _CLAMP_EPS, sub)
    rows, cols = linear_sum_assignment(sub)
    ok = sub[rows, cols] <= max_cost
    rows, cols = r_idx[rows[ok]], c_idx[cols[ok]]
  matches = _pairs(track_idx[rows], det_idx[cols])
  t_taken, d_taken = set(rows.tolist()), set(cols.tolist())
  t_left = [i for i in range(len(track_idx)) if i not in t_taken]
  d_left = [j for j in range(len(det_idx)) if j not in d_taken]
  return matches, track_idx[t_left], det_idx[d_left]


def matching_cascade(cost: np.ndarray, max_cost: float, time_since_update: np.ndarray,
                     track_idx: np.ndarray, det_idx: np.ndarray, cascade_depth: int,
                     rule: str = "deepsort"):
  """Deep SORT's cascade: tracks seen more recently choose first (one assignment per age level).

  Args:
    cost: gated cost [T, D] (inadmissible cells hold > max_cost).
    time_since_update: [T] frames since each track's last match (1 = matched last frame).
    track_idx, det_idx: the candidate rows and columns.
    cascade_depth: the oldest level considered (max_age).
  """
  matches = []
  unmatched_dets = det_idx
  # Levels whose tracks have no admissible detection at all cannot match: skip them.
  candidates = track_idx[(_sub(cost, track_idx, det_idx) <= max_cost).any(axis=1)]
  tsu = time_since_update[candidates]
  for level in sorted(set(tsu.tolist())):
    if level > cascade_depth or len(unmatched_dets) == 0:
      break
    m, _, unmatched_dets = min_cost_matching(cost, max_cost, candidates[tsu == level],
                                             unmatched_dets, rule)
    matches.append(m)
  matches = np.concatenate(matches) if matches else _NO_MATCHES
  left = np.ones(cost.shape[0], bool)
  left[matches[:, 0]] = False
  return matches, track_idx[left[track_idx]], unmatched_dets


def associate(iou: np.ndarray, alive: np.ndarray, confirmed: np.ndarray,
              time_since_update: np.ndarray, num_dets: int, *, iou_gate: float,
              cascade: bool, max_age: int, rule: str = "deepsort",
              appearance_cost: np.ndarray | None = None, appearance_max_cost: float = 1.0,
              gating_constant: float = INFTY_COST, gate_iou: np.ndarray | None = None,
              track_classes: np.ndarray | None = None, det_classes: np.ndarray | None = None,
              stage1_gate: np.ndarray | None = None, stage2_max_age: int = 1):
  """Matches detections to live tracks, Deep SORT style.

  Stage 1 matches confirmed tracks (by age level when ``cascade``) on the association cost:
  the appearance cost where given (accepted up to ``appearance_max_cost``), else the IoU
  distance (accepted below ``iou_gate``), gated by IoU distance < iou_gate (eq. 5). Stage 2
  matches tentative tracks and confirmed tracks missed for one frame to the remaining
  detections on IoU distance alone.

  Args:
    iou: [T, D] overlap of each slot's predicted box with each detection (D >= num_dets).
    alive, confirmed: [T] bool masks; time_since_update: [T] int (after this frame's tick).
    num_dets: the number of matchable detections (the first columns).
    rule: "deepsort" or "max_matches" (module docstring).
    appearance_cost: [T, D] stage-1 cost c_ij (eq. 4) in place of the IoU distance.
    gating_constant: K of eq. 5; must exceed both acceptance thresholds.
    gate_iou: [T, D] overlap used for gating only (e.g. against spread-grown predictions);
      defaults to ``iou``.
    track_classes, det_classes: [T], [D] int: when given, a detection matches only tracks of
      its class (class-aware association).
    stage1_gate: [T, D] bool: admissible pairs of stage 1 in place of eq. 5's IoU gate (Deep
      SORT's Mahalanobis gate); needs ``appearance_cost``. Stage 2 keeps the IoU gate.
    stage2_max_age: with ``appearance_cost``, stage 2 takes the confirmed tracks that stage 1
      left with ``time_since_update`` up to this (Deep SORT: 1). Without one, stage 1 is
      already IoU matching and stage 2 takes those at 1.
  Returns:
    (matches [M, 2] (slot, det), unmatched_dets [int]).
  """
  if rule not in MATCHING_RULES:
    raise ValueError(f"tracker.matching must be one of {MATCHING_RULES}, got {rule!r}")
  if stage1_gate is not None and appearance_cost is None:
    raise ValueError("stage1_gate gates the appearance cost: pass appearance_cost too")
  # Work on the live rows only (a few dozen of the T slots); map back to slots at the end.
  slots = np.flatnonzero(alive)
  dist = 1.0 - iou.take(slots, axis=0)[:, :num_dets]
  gate_dist = dist if gate_iou is None else 1.0 - gate_iou.take(slots, axis=0)[:, :num_dets]
  same_class = None
  if track_classes is not None:
    same_class = track_classes[slots][:, None] == det_classes[None, :num_dets]
  tsu = time_since_update[slots]
  conf = confirmed[slots]
  iou_cost = gate_cost_matrix(dist, gate_dist, iou_gate, gating_constant, same_class)
  # The IoU distance is accepted wherever the gate admits it: below iou_gate, or anywhere (up
  # to 1) when a widened gate (gate_iou) decides admissibility.
  iou_max = iou_gate if gate_iou is None else 1.0
  if appearance_cost is None:
    cost1, max1 = iou_cost, iou_max
  elif stage1_gate is not None:
    # Deep SORT's gated_metric: the appearance cost where the Mahalanobis gate admits the pair.
    ok = stage1_gate[slots, :num_dets] if same_class is None else (
        stage1_gate[slots, :num_dets] & same_class)
    cost1 = np.where(ok, appearance_cost[slots, :num_dets], gating_constant)
    max1 = appearance_max_cost
  else:
    cost1 = gate_cost_matrix(appearance_cost[slots, :num_dets], gate_dist, iou_gate,
                             gating_constant, same_class)
    max1 = appearance_max_cost
  rows = np.arange(len(slots))
  dets = np.arange(num_dets)
  sure = _NO_MATCHES
  if appearance_cost is None:
    # Fast path, exact: an admissible cell alone in its row and its column (of the tracks that
    # may match) is matched by the cascade and stage 2 whatever the rule, the level order or the
    # rest of the matrix: nothing else can take its detection, and pairing it beats every
    # assignment without it (each other cell of its row and column is inadmissible, so costs
    # more than the pair). Only the rest, the tracks and detections that compete, go to the
    # cascade. Confirmed tracks that neither the cascade (missed for more than max_age frames)
    # nor stage 2 (missed once) reaches do not take part.
    admissible = iou_cost <= iou_max
    if cascade:
      admissible &= (~conf | (tsu <= max(max_age, 1)))[:, None]
    r, c = np.nonzero(admissible)
    rl, cl = r.tolist(), c.tolist()  # a few dozen ints: Python sets beat NumPy calls here
    taken = set(cl)
    if len(set(rl)) == len(rl) and len(taken) == len(cl):
      free = [j for j in range(num_dets) if j not in taken]
      return _pairs(slots[r], c), np.array(free, np.int64)
    alone = ((np.bincount(r, minlength=len(slots))[r] == 1)
             & (np.bincount(c, minlength=num_dets)[c] == 1))
    sure = _pairs(r[alone], c[alone])
    rest = ~alone
    rr, rc = r[rest], c[rest]
    if (rc == rc[0]).all():
      # The rest is one detection wanted by several tracks that want only it (the usual case):
      # the cascade gives it to the cheapest track of the first group that holds one.
      winner = _star_winner(rr, iou_cost[rr, rc[0]], conf[rr], tsu[rr], cascade, max_age)
      matches = np.concatenate([sure, [[winner, rc[0]]]])
      return _finish(matches, slots, num_dets)
    rows, dets = _members(rr, len(slots)), _members(rc, num_dets)
  conf_rows = rows[conf[rows]]
  if cascade:
    m1, um_tracks, um_dets = matching_cascade(cost1, max1, tsu, conf_rows, dets, max_age, rule)
  else:
    m1, um_tracks, um_dets = min_cost_matching(cost1, max1, conf_rows, dets, rule)
  # Stage 2 (Deep SORT): IoU matching for tentative tracks and tracks missed just once (with an
  # appearance cost, up to stage2_max_age frames).
  recent = tsu[um_tracks] == 1 if appearance_cost is None else tsu[um_tracks] <= stage2_max_age
  stage2 = np.concatenate([rows[~conf[rows]], um_tracks[recent]])
  m2, _, _ = min_cost_matching(iou_cost, iou_max, stage2, um_dets, rule)
  return _finish(np.concatenate([sure, m1, m2]), slots, num_dets)


def _finish(matches: np.ndarray, slots: np.ndarray, num_dets: int):
  """(matches with rows mapped to slots, the unmatched detections in ascending order)."""
  free = np.ones(num_dets, bool)
  free[matches[:, 1]] = False
  matches[:, 0] = slots[matches[:, 0]]
  return matches, np.flatnonzero(free)


def _star_winner(rows: np.ndarray, cost: np.ndarray, confirmed: np.ndarray,
                 time_since_update: np.ndarray, cascade: bool, max_age: int) -> int:
  """The track the cascade and stage 2 give a detection to when only ``rows`` want it and each
  of them wants nothing else (every cell admissible): the first group in the cascade's order
  (confirmed tracks by age level up to max_age, or all confirmed tracks without the cascade;
  then stage 2's tentative and once-missed tracks) that holds one of them; in it, the lowest
  cost, ties to the lower row as the assignment solver breaks them."""
  if cascade:
    group = confirmed & (time_since_update <= max_age)
    if group.any():
      group &= time_since_update == time_since_update[group].min()
  else:
    group = confirmed
  if not group.any():
    group = ~confirmed | (time_since_update == 1)
  idx = np.flatnonzero(group)
  return int(rows[idx[np.argmin(cost[idx])]])
