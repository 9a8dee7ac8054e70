"""Offline interpolation of a track's gaps (``tracker.interpolate_max_gap``; off by default).

A track that is reported in frames a and b, and in no frame between them, with
``1 <= b - a - 1 <= max_gap``, is also reported in every frame between them, its box and score
linearly interpolated between those of frames a and b (ByteTrack's and BoT-SORT's linear
interpolation, their ``n_dti`` / ``interval`` is ``max_gap``). It needs the track's future, so
it runs once a whole sequence is tracked (:meth:`~mot_jax.tracking.tracker.Tracker.run`, the
command line), never in the online :meth:`~mot_jax.tracking.tracker.Tracker.step`: rows made
with it are offline and are labelled so in the tables. For the online API, call
:func:`fill_results` on the collected :class:`~mot_jax.tracking.types.Results`.

Most published MOTChallenge leaderboard scores include such a step; our tables show rows with
and without it, ours and the peers' (the same function on their outputs), so that either
comparison can be made.
"""

from __future__ import annotations

import numpy as np

from mot_jax.tracking.types import Results


def fill_gaps(frame, ids, boxes, scores, max_gap: int, classes=None):
  """The rows of every gap of at most ``max_gap`` frames, interpolated.

  Args:
    frame, ids: [R] ints (each (frame, id) once).
    boxes: [R, B] floats, interpolated coordinate by coordinate (2D boxes: top-left x, y,
      width, height).
    scores: [R] floats, interpolated too.
    max_gap: the longest gap filled, in frames (0: none).
    classes: [R] ints or None; a filled row takes its track's class in frame a.
  Returns:
    (frame, ids, boxes, scores, classes) of the given rows and the filled ones, sorted by
    frame, the given rows first within a frame in their order; ``classes`` None if it was.
  """
  frame = np.asarray(frame, np.int64)
  ids = np.asarray(ids, np.int64)
  boxes = np.asarray(boxes, np.float64)
  boxes = boxes.reshape(len(frame), boxes.shape[-1] if boxes.ndim == 2 else -1)
  scores = np.asarray(scores, np.float64)
  cls = np.zeros(len(frame), np.int64) if classes is None else np.asarray(classes, np.int64)
  if max_gap < 0:
    raise ValueError(f"max_gap must be >= 0, got {max_gap}")
  new = []
  if max_gap and len(frame):
    order = np.lexsort((frame, ids))  # by id, then frame
    f, i = frame[order], ids[order]
    step = np.diff(f)
    same = i[1:] == i[:-1]
    if np.any(same & (step == 0)):
      k = int(np.flatnonzero(same & (step == 0))[0])
      raise ValueError(f"track {i[k]} is reported twice in frame {f[k]}")
    for k in np.flatnonzero(same & (step > 1) & (step <= max_gap + 1)):
      a, b = order[k], order[k + 1]
      t = (np.arange(1, step[k]) / step[k])[:, None]  # [gap, 1] in (0, 1)
      new.append((frame[a] + np.arange(1, step[k]), np.full(step[k] - 1, ids[a]),
                  boxes[a] + t * (boxes[b] - boxes[a]),
                  scores[a] + t[:, 0] * (scores[b] - scores[a]),
                  np.full(step[k] - 1, cls[a])))
  if new:
    frame = np.concatenate([frame] + [n[0] for n in new])
    ids = np.concatenate([ids] + [n[1] for n in new])
    boxes = np.concatenate([boxes] + [n[2] for n in new])
    scores = np.concatenate([scores] + [n[3] for n in new])
    cls = np.concatenate([cls] + [n[4] for n in new])
  keep = np.argsort(frame, kind="stable")
  return (frame[keep], ids[keep], boxes[keep], scores[keep],
          None if classes is None else cls[keep])


def fill_results(res: Results, max_gap: int) -> Results:
  """:func:`fill_gaps` on a whole sequence's :class:`Results`."""
  if not max_gap:
    return res
  f, i, b, s, c = fill_gaps(res.frame, res.ids, res.boxes, res.scores, max_gap, res.classes)
  return Results(frame=f, ids=i, boxes=b, scores=s, classes=c)


def fill_rows(rows: np.ndarray, max_gap: int) -> np.ndarray:
  """:func:`fill_gaps` on MOTChallenge result rows ``[R, 7]`` (frame, id, x, y, w, h, score),
  e.g. a peer tracker's output."""
  rows = np.asarray(rows, np.float64).reshape(-1, 7)
  if not max_gap:
    return rows
  f, i, b, s, _ = fill_gaps(rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64),
                            rows[:, 2:6], rows[:, 6], max_gap)
  return np.column_stack([f, i, b, s]).astype(np.float64)
