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

  @property
  def capacity(self) -> int:
    return self.alive.shape[0]

  @classmethod
  def empty(cls, capacity: int) -> TrackTable:
    z = np.zeros(capacity, np.int32)
    return cls(alive=np.zeros(capacity, bool), confirmed=np.zeros(capacity, bool), hits=z,
               time_since_update=z.copy(), age=z.copy(),
               track_id=np.full(capacity, EMPTY, np.int64), cls=z.copy())

  def grow(self, capacity: int) -> TrackTable:
    """The table with ``capacity`` slots: old slots first, free slots after."""
    extra = TrackTable.empty(capacity - self.capacity)
    return TrackTable(*(np.concatenate([a, b]) for a, b in zip(self, extra)))


EMPTY = -1  # track_id of a free slot


def tick(table: TrackTable) -> TrackTable:
  """A new frame: live tracks are one frame older and one frame further from their last match."""
  alive = table.alive.astype(np.int32)
  return table._replace(time_since_update=table.time_since_update + alive,
                        age=table.age * alive + alive)


def advance(table: TrackTable, matched: np.ndarray, born: np.ndarray, born_ids: np.ndarray,
            born_cls: np.ndarray, *, n_init: int, max_age: int,
            output_max_misses: int = 0,
            delete_tentative_on_miss: bool = True) -> tuple[TrackTable, np.ndarray]:
  """Applies one frame's association to the lifecycle.

  Args:
    table: after :func:`tick` for this frame.
    matched: [T] bool, live slots matched to a detection this frame.
    born: [T] bool, free slots that start a track this frame.
    born_ids, born_cls: [T] the new tracks' ids and classes (read where ``born``).
    n_init, max_age: Deep SORT's confirmation and deletion settings.
    output_max_misses: confirmed tracks missed for up to this many frames are still reported.
    delete_tentative_on_miss: Deep SORT's rule (True); SORT and AB3DMOT keep a tentative
      track through misses like a confirmed one (False).
  Returns:
    (table after this frame, emit [T] bool: the slots reported for this frame).
  """
  alive = table.alive | born
  hits = np.where(born, 1, table.hits + matched)
  tsu = np.where(born | matched, 0, table.time_since_update)
  confirmed = alive & (table.confirmed | (hits >= n_init))
  emit = confirmed & (tsu <= output_max_misses)
  missed = alive & ~matched & ~born
  dead = (missed & ~confirmed & delete_tentative_on_miss) | (tsu > max_age)
  alive &= ~dead
  track_id = np.where(born, born_ids, table.track_id)
  new = TrackTable(alive, confirmed & alive, hits, tsu, np.where(born, 0, table.age),
                   np.where(alive, track_id, EMPTY), np.where(born, born_cls, table.cls))
  return new, emit
