"""Host-side association: gating (eq. 5), Hungarian matching, Deep SORT's matching cascade.

Everything here is NumPy/SciPy on small [tracks, detections] matrices that the jitted step
computed; nothing here touches the device.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

INFTY_COST = 1e5


def gate_cost_matrix(cost: np.ndarray, distance: np.ndarray, gate: float,
                     gating_constant: float = INFTY_COST) -> np.ndarray:
  """Eq. 5: a_ij = c_ij if d_ij < T else K."""
  return np.where(distance < gate, cost, gating_constant)


def min_cost_matching(cost: np.ndarray, max_cost: float, track_idx: np.ndarray,
                      det_idx: np.ndarray):
  """Hungarian assignment on cost[track_idx][:, det_idx]; drops pairs with cost >= max_cost.

  Returns:
    (matches [M, 2] int (track, det), unmatched_tracks [int], unmatched_dets [int]) in the
    indices of the full matrix.
  """
  if len(track_idx) == 0 or len(det_idx) == 0:
    return np.zeros((0, 2), np.int64), track_idx, det_idx
  sub = cost[np.ix_(track_idx, det_idx)]
  rows, cols = linear_sum_assignment(sub)
  ok = sub[rows, cols] < max_cost
  rows, cols = rows[ok], cols[ok]
  matches = np.stack([track_idx[rows], det_idx[cols]], axis=1)
  t_left = np.ones(len(track_idx), bool)
  t_left[rows] = False
  d_left = np.ones(len(det_idx), bool)
  d_left[cols] = False
  return matches, track_idx[t_left], det_idx[d_left]


def matching_cascade(cost: np.ndarray, max_cost: float, time_since_update: np.ndarray,
                     track_idx: np.ndarray, det_idx: np.ndarray, cascade_depth: int):
  """Deep SORT's cascade: tracks seen more recently choose first (one Hungarian per age level).

  Args:
    cost: gated cost [T, D] (gated cells hold >= max_cost).
    time_since_update: [T] frames since each track's last match (1 = matched last frame).
    track_idx, det_idx: the candidate rows and columns.
    cascade_depth: the oldest level considered (max_age).
  """
  matches = [np.zeros((0, 2), np.int64)]
  unmatched_dets = det_idx
  tsu = time_since_update[track_idx]
  for level in np.unique(tsu):
    if level > cascade_depth or len(unmatched_dets) == 0:
      break
    m, _, unmatched_dets = min_cost_matching(cost, max_cost, track_idx[tsu == level],
                                             unmatched_dets)
    matches.append(m)
  matches = np.concatenate(matches)
  unmatched_tracks = np.setdiff1d(track_idx, matches[:, 0], assume_unique=True)
  return matches, unmatched_tracks, unmatched_dets


def associate(iou: np.ndarray, alive: np.ndarray, confirmed: np.ndarray,
              time_since_update: np.ndarray, num_dets: int, *, iou_gate: float,
              cascade: bool, max_age: int, appearance_cost: np.ndarray | None = None,
              gating_constant: float = INFTY_COST):
  """Matches detections to live tracks, Deep SORT style.

  Stage 1 matches confirmed tracks (by age level when ``cascade``) on the association cost:
  the appearance cost where given, else the IoU distance, gated by IoU distance < iou_gate
  (eq. 5). Stage 2 matches tentative tracks and confirmed tracks missed for one frame to the
  remaining detections on IoU distance alone.

  Args:
    iou: [T, D] IoU of each slot's predicted box with each detection (D >= num_dets).
    alive, confirmed: [T] bool masks; time_since_update: [T] int (after this frame's predict).
    num_dets: the number of real (unpadded) detections.
  Returns:
    (matches [M, 2] (slot, det), unmatched_dets [int]).
  """
  dist = 1.0 - iou[:, :num_dets]
  cost1 = dist if appearance_cost is None else appearance_cost[:, :num_dets]
  gated = gate_cost_matrix(cost1, dist, iou_gate, gating_constant)
  slots = np.nonzero(alive)[0]
  conf = slots[confirmed[slots]]
  dets = np.arange(num_dets)
  if cascade:
    m1, um_tracks, um_dets = matching_cascade(gated, gating_constant, time_since_update, conf,
                                              dets, max_age)
  else:
    m1, um_tracks, um_dets = min_cost_matching(gated, gating_constant, conf, dets)
  # Stage 2 (Deep SORT): IoU matching for tentative tracks and tracks missed just once.
  recent = um_tracks[time_since_update[um_tracks] == 1]
  stage2 = np.concatenate([slots[~confirmed[slots]], recent])
  iou_cost = gate_cost_matrix(dist, dist, iou_gate, gating_constant)
  m2, _, um_dets = min_cost_matching(iou_cost, gating_constant, stage2, um_dets)
  return np.concatenate([m1, m2]), um_dets
