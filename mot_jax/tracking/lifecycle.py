"""Track lifecycle (Deep SORT): tentative -> confirmed -> deleted, on the host.

The lifecycle is bookkeeping on a few dozen integers per frame, so it lives on the host beside
the association, in NumPy, as pure functions of an immutable :class:`TrackTable`; the device
only runs the motion model, the extras and the cost matrices. That split is what lets a frame's
tracks come back from the call that took the frame (``Tracker.step``).

Deep SORT's rules (``track.py``, ``tracker.py``): a track is born tentative with one hit; it is
confirmed once it has ``n_init`` hits; a tentative track is deleted on its first miss, a
confirmed one after more than ``max_age`` consecutive misses.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TrackTable(NamedTuple):
  """Per-slot lifecycle state (host NumPy, [T] each). A slot is live iff ``alive``.

  A NamedTuple (immutable, a pytree) rather than a dataclass: it is rebuilt every frame, and
  on these CPUs a dataclass ``replace`` costs a noticeable share of a frame's host budget.
  """

  alive: np.ndarray  # [T] bool
  confirmed: np.ndarray  # [T] bool (False = tentative)
  hits: np.ndarray  # [T] int32 matched frames
  time_since_update: np.ndarray  # [T] int32 frames since the last match (1 = matched last frame)
  age: np.ndarray  # [T] int32 frames since birth
  track_id: np.ndarray  # [T] int64 track id, EMPTY for free slots
  cls: np.ndarray  # [T] int32 class of the track (the class of its first detection)
  score: np.ndarray  # [T] float64 score of the track's last matched detection

  @property
  def capacity(self) -> int:
    return self.alive.shape[0]

  @classmethod
  def empty(cls, capacity: int) -> TrackTable:
    z = np.zeros(capacity, np.int32)
    return cls(alive=np.zeros(capacity, bool), confirmed=np.zeros(capacity, bool), hits=z,
               time_since_update=z.copy(), age=z.copy(),
               track_id=np.full(capacity, EMPTY, np.int64), cls=z.copy(),
               score=np.zeros(capacity, np.float64))

  def grow(self, capacity: int) -> TrackTable:
    """The table with ``capacity`` slots: old slots first, free slots after."""
    extra = TrackTable.empty(capacity - self.capacity)
    return TrackTable(*(np.concatenate([a, b]) for a, b in zip(self, extra)))


EMPTY = -1  # track_id of a free slot


def tick(table: TrackTable) -> TrackTable:
  """A new frame: live tracks are one frame older and one frame further from their last match."""
  alive = table.alive.astype(np.int32)
  return TrackTable(table.alive, table.confirmed, table.hits, table.time_since_update + alive,
                    table.age * alive + alive, table.track_id, table.cls, table.score)


def advance(table: TrackTable, matched: np.ndarray, born: np.ndarray, born_ids: np.ndarray,
            born_cls: np.ndarray, *, n_init: int, max_age: int,
            output_max_misses: int = 0,
            delete_tentative_on_miss: bool = True,
            report_tentative: bool = False, matched_scores: np.ndarray | None = None,
            born_scores: np.ndarray | None = None,
            confirm_score: float | None = None) -> tuple[TrackTable, np.ndarray]:
  """Applies one frame's association to the lifecycle.

  Args:
    table: after :func:`tick` for this frame.
    matched: [M] int, the live slots matched to a detection this frame.
    born: [N] int, the free slots that start a track this frame.
    born_ids, born_cls: [N] the new tracks' ids and classes.
    n_init, max_age: Deep SORT's confirmation and deletion settings.
    output_max_misses: confirmed tracks missed for up to this many frames are still reported.
    delete_tentative_on_miss: Deep SORT's rule (True); SORT and AB3DMOT keep a tentative
      track through misses like a confirmed one (False).
    report_tentative: report the live tentative tracks too (by the same miss rule; AB3DMOT
      does in the first frames of a sequence).
    matched_scores, born_scores: [M], [N] the scores of the detections the matched and born
      slots took, kept as each track's last score; None leaves the scores as they were.
    confirm_score: a track matched (or born) this frame with a detection scoring at least this
      is confirmed whatever its hits (score-aware confirmation); None: hits only.
  Returns:
    (table after this frame, emit [T] bool: the slots reported for this frame).
  """
  # Fresh arrays, updated in place at the given slots: few NumPy calls (the frame loop's host
  # budget), and the input table is left as it was.
  hits = table.hits.copy()
  hits[matched] += 1
  hits[born] = 1
  tsu = table.time_since_update.copy()
  tsu[matched] = 0
  tsu[born] = 0
  alive = table.alive.copy()
  alive[born] = True
  score = table.score
  if matched_scores is not None:
    score = score.copy()
    score[matched] = matched_scores
    score[born] = born_scores
  confirmed = table.confirmed | (hits >= n_init)
  if confirm_score is not None:  # a confident detection confirms its track at once
    confirmed |= (tsu == 0) & (score >= confirm_score)
  confirmed &= alive
  emit = (alive if report_tentative else confirmed) & (tsu <= output_max_misses)
  dead = tsu > max_age
  if delete_tentative_on_miss:  # live, unmatched this frame (tick made its tsu >= 1), tentative
    dead |= (tsu > 0) & ~confirmed
  alive &= ~dead
  confirmed &= alive
  track_id = table.track_id.copy()
  track_id[born] = born_ids
  track_id[~alive] = EMPTY
  cls = table.cls.copy()
  cls[born] = born_cls
  # A born slot was free, so tick left its age at 0: ``age`` needs no update.
  return TrackTable(alive, confirmed, hits, tsu, table.age, track_id, cls, score), emit
