"""Host-side matching rules: gating (eq. 5), min-cost matching, Deep SORT's matching cascade.

Everything here is NumPy/SciPy on small [tracks, detections] matrices that the jitted step
computed; nothing here touches the device. The rules are registered as the stage matchers
``hungarian`` (:func:`min_cost_matching`), ``cascade`` (:func:`matching_cascade`, depth
``tracker.max_age``) and ``greedy`` (:func:`greedy_matching`, AB3DMOT's Pedestrian rule);
:mod:`mot_jax.tracking.stages` runs a config's stages with them.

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

import functools

import numpy as np
from scipy.optimize import linear_sum_assignment

from mot_jax import registry
from mot_jax.contracts import Matcher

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


def greedy_matching(cost: np.ndarray, max_cost: float, track_idx: np.ndarray,
                    det_idx: np.ndarray):
  """AB3DMOT's ``greedy_match``: the pairs of cost[track_idx][:, det_idx] in ascending cost,
  each taken when its track and its detection are both still free; only pairs with cost <=
  max_cost count (AB3DMOT rejects the others after the pass, which comes to the same: they
  sort after every admissible pair). Ties go to the earlier track, then the earlier detection.

  Returns:
    (matches [M, 2] int (track, det), unmatched_tracks, unmatched_dets) in the indices of the
    full matrix.
  """
  if len(track_idx) == 0 or len(det_idx) == 0:
    return _NO_MATCHES, track_idx, det_idx
  sub = _sub(cost, track_idx, det_idx)
  r, c = np.nonzero(sub <= max_cost)
  if not len(r):
    return _NO_MATCHES, track_idx, det_idx
  order = np.argsort(sub[r, c], kind="stable")
  free_r, free_c = set(r.tolist()), set(c.tolist())
  rows, cols = [], []
  for i, j in zip(r[order].tolist(), c[order].tolist()):
    if i in free_r and j in free_c:
      free_r.discard(i)
      free_c.discard(j)
      rows.append(i)
      cols.append(j)
  matches = _pairs(track_idx[rows], det_idx[cols])
  t_left = np.ones(len(track_idx), bool)
  t_left[rows] = False
  d_left = np.ones(len(det_idx), bool)
  d_left[cols] = False
  return matches, track_idx[t_left], det_idx[d_left]


def _greedy(cost, max_cost, track_idx, det_idx, time_since_update):
  del time_since_update
  return greedy_matching(cost, max_cost, track_idx, det_idx)


def _hungarian(cost, max_cost, track_idx, det_idx, time_since_update, *, rule):
  del time_since_update
  return min_cost_matching(cost, max_cost, track_idx, det_idx, rule)


def _cascade(cost, max_cost, track_idx, det_idx, time_since_update, *, rule, depth):
  return matching_cascade(cost, max_cost, time_since_update, track_idx, det_idx, depth, rule)


registry.register(registry.PartSpec(
    kind="matcher", name="hungarian",
    doc="Deep SORT's min_cost_matching: one optimal assignment (tracker.matching's rule)",
    build=lambda settings, ctx: Matcher(
        "hungarian", functools.partial(_hungarian, rule=ctx.tracker.matching),
        picks_cheapest=True)))
def _cascade_at(max_age: int, rule: str) -> Matcher:
  # Deep SORT's cascade_depth is max_age; it looks at least at the tracks matched in the
  # previous frame (max_age 0 would match nothing).
  depth = max(max_age, 1)
  return Matcher("cascade", functools.partial(_cascade, rule=rule, depth=depth),
                 depth=depth, by_age=True, picks_cheapest=True,
                 with_max_age=functools.partial(_cascade_at, rule=rule))


def _cascade_matcher(settings, ctx) -> Matcher:
  return _cascade_at(ctx.tracker.max_age, ctx.tracker.matching)


registry.register(registry.PartSpec(
    kind="matcher", name="cascade", build=_cascade_matcher,
    doc="Deep SORT's matching cascade: one assignment per age level, the most recent first, "
        "up to tracker.max_age"))
registry.register(registry.PartSpec(
    kind="matcher", name="greedy",
    doc="AB3DMOT's greedy matching: admissible pairs in ascending cost, each if both are free",
    build=lambda settings, ctx: Matcher("greedy", _greedy, picks_cheapest=True)))
