"""Typed inputs and outputs of the tracker's jitted step and of its frame loop.

The jitted step takes two packed arrays and returns one, because on these CPUs every extra array
that crosses the host/device boundary costs microseconds of dispatch in a frame budget of a few
hundred. The packing lives *inside* the types: :class:`Detections` and :class:`Association`
pack themselves on the host and unpack inside the step, :class:`StepLayout` names every block
of the step's output; callers never index columns by number.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Detections(NamedTuple):
  """One frame's detections, padded to a fixed capacity D (tracker-internal box layout).

  Rows ``[:num_matchable]`` are the detections that may be matched: first those at or above
  ``tracker.det_score_threshold`` (they may start tracks), then, when a stage takes low-score
  detections, those at or above ``tracker.low_score_threshold``; rows after them that are
  ``present`` are lower-score detections, kept only as occluders for eq. 6; the rest is
  padding.
  """
  boxes: Any  # [D, B] float32
  scores: Any  # [D] float32
  classes: Any  # [D] int32
  valid: Any  # [D] bool: may be matched
  present: Any  # [D] bool: a real detection (valid or occluder-only)

  @staticmethod
  def width(box_dim: int) -> int:
    return box_dim + 4

  def pack(self) -> np.ndarray:
    """Host: one float32 array [D, B + 4] (class ids < 2**24 are exact in float32)."""
    return np.concatenate([np.asarray(self.boxes, np.float32),
                           np.stack([self.scores, self.classes, self.valid, self.present],
                                    axis=1).astype(np.float32)], axis=1)

  @staticmethod
  def pad_row(dummy_box) -> np.ndarray:
    """The packed row of a padding detection: the dummy box, score 0, class 0, flags 0."""
    return np.concatenate([np.asarray(dummy_box, np.float32), np.zeros(4, np.float32)])

  @classmethod
  def pack_host(cls, boxes, scores, classes, num_valid: int, capacity: int,
                pad_row: np.ndarray) -> tuple[np.ndarray, Detections]:
    """Host: the packed [D, B + 4] array of n real rows (the first ``num_valid`` matchable)
    padded to ``capacity`` with ``pad_row`` (:meth:`pad_row`), and typed views into it
    (classes as float)."""
    n, b = len(scores), len(pad_row) - 4
    packed = np.empty((capacity, b + 4), np.float32)
    packed[n:] = pad_row
    packed[:n, :b] = boxes
    packed[:n, b] = scores
    packed[:n, b + 1] = 0.0 if classes is None else classes
    packed[:n, b + 2] = 0.0
    packed[:num_valid, b + 2] = 1.0
    packed[:n, b + 3] = 1.0
    view = cls(boxes=packed[:, :b], scores=packed[:, b], classes=packed[:, b + 1],
               valid=packed[:, b + 2] > 0, present=packed[:, b + 3] > 0)
    return packed, view

  @classmethod
  def unpack(cls, packed: jax.Array, box_dim: int) -> Detections:
    """Device: the inverse of :meth:`pack`."""
    return cls(boxes=packed[:, :box_dim], scores=packed[:, box_dim],
               classes=packed[:, box_dim + 1].astype(jnp.int32),
               valid=packed[:, box_dim + 2] > 0, present=packed[:, box_dim + 3] > 0)

  @classmethod
  def empty(cls, capacity: int, dummy_box) -> Detections:
    box = np.tile(np.asarray(dummy_box, np.float32), (capacity, 1))
    z = np.zeros(capacity, np.float32)
    return cls(box, z, z.astype(np.int32), z.astype(bool), z.astype(bool))


class Association(NamedTuple):
  """A frame's association result per slot, applied at the start of the next step.

  Held packed (the host builds it in place, the step takes it as is): row 0 ``det_index[i]``,
  the detection (row of the previous frame's :class:`Detections`) slot i was matched to or
  born from, or -1; row 1 ``birth[i]`` = 1 where slot i starts a new track on it; row 2
  ``coasting[i]`` = 1 where slot i holds a live track that took no detection (filled only when
  an extras part counts such tracks as occluders, ``SlotExtras.coasting_occlude``).
  """
  packed: np.ndarray  # [3, T] int32

  @property
  def det_index(self) -> np.ndarray:
    return self.packed[0]

  @property
  def birth(self) -> np.ndarray:
    return self.packed[1] > 0

  @property
  def coasting(self) -> np.ndarray:
    return self.packed[2] > 0

  @classmethod
  def none(cls, capacity: int) -> Association:
    packed = np.zeros((3, capacity), np.int32)
    packed[0] = -1
    return cls(packed)

  @classmethod
  def build(cls, capacity: int, matches: np.ndarray, born_slots: np.ndarray,
            born_dets: np.ndarray, alive: np.ndarray | None = None) -> Association:
    """From (slot, det) matches [M, 2] and births (slots, the detections they start from);
    ``alive`` [T] bool (the track table after this frame) fills the coasting row."""
    packed = np.zeros((3, capacity), np.int32)
    packed[0] = -1
    packed[0, matches[:, 0]] = matches[:, 1]
    packed[0, born_slots] = born_dets
    packed[1, born_slots] = 1
    if alive is not None:
      packed[2] = alive & (packed[0] < 0)
    return cls(packed)

  @staticmethod
  def unpack(packed: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Device: (det_index [T] int32, birth [T] bool, coasting [T] bool)."""
    return packed[0], packed[1] > 0, packed[2] > 0


class StepLayout(NamedTuple):
  """Names the blocks of the step's two packed float32 outputs.

  * ``pairs`` [T, D * num_blocks]: one [T, D] block per pairwise matrix the stages read (each
    cost term's value, and its gate value where it differs), in the tracker's block order;
  * ``per_slot`` [T, B + P]: the predicted box for this frame, then the slot's output-box
    ``report`` row [P] from which the host computes the box a matched slot reports (P = 0: the
    detection itself).

  Two arrays, not one: concatenated with the pairwise block, the per-slot block's producers
  (the whole motion update and predict) are fused into the concatenation by XLA and cost more
  than the second copy (measured on the CPU).
  """
  box_dim: int
  num_dets: int  # D
  num_blocks: int
  report: int  # P (0: no report block)

  def pack(self, pred, blocks, report=None):
    """Device: (pairs, per_slot) as above."""
    per_slot = [pred] if not self.report else [pred, report]
    cat = lambda parts: jnp.concatenate([b.astype(jnp.float32) for b in parts], axis=1)
    return cat(blocks), cat(per_slot)

  def unpack(self, out) -> StepOutput:
    """Host: views into the fetched (pairs, per_slot) arrays (no copies)."""
    pairs, per_slot = out
    b, d = self.box_dim, self.num_dets
    blocks = [pairs[:, i * d:(i + 1) * d] for i in range(self.num_blocks)]
    report = per_slot[:, b:] if self.report else None
    return StepOutput(pred=per_slot[:, :b], blocks=blocks, report=report)


class StepOutput(NamedTuple):
  """The step's output on the host (see :class:`StepLayout`)."""
  pred: np.ndarray  # [T, B] predicted box for this frame
  blocks: list  # [T, D] pairwise blocks, in the tracker's block order
  report: np.ndarray | None  # [T, P] per-slot data of the reported box (StepLayout)


class Frame(NamedTuple):
  """One frame of input, as a frame source yields it.

  ``image`` is None, an array, or a zero-argument callable that decodes the frame: the tracker
  calls it only when one of its parts needs pixels. ``warp`` is the camera's motion from the
  previous frame, where it was computed beforehand (:func:`mot_jax.tracking.cmc.sequence_warps`).
  """
  boxes: np.ndarray  # [n, B] user layout (2D: x, y, w, h pixels)
  scores: np.ndarray  # [n]
  classes: np.ndarray | None = None  # [n] int class ids, or None (all 0)
  image: np.ndarray | Callable[[], np.ndarray] | None = None
  warp: np.ndarray | None = None  # [2, 3] camera motion from the previous frame (cmc.*), or None


class Tracks(NamedTuple):
  """The tracks reported for one frame (user box layout)."""
  ids: np.ndarray  # [n] int64
  boxes: np.ndarray  # [n, B] float64
  scores: np.ndarray  # [n] float64
  classes: np.ndarray  # [n] int64

  def rows(self) -> np.ndarray:
    """[n, B + 2] float64 rows (id, box..., score), e.g. (id, x, y, w, h, score) in 2D."""
    return np.column_stack([self.ids, self.boxes, self.scores]).astype(np.float64)


class Results(NamedTuple):
  """All tracks of a sequence, sorted by frame (then slot), frames from 1."""
  frame: np.ndarray  # [R] int64
  ids: np.ndarray  # [R] int64
  boxes: np.ndarray  # [R, B] float64 user layout
  scores: np.ndarray  # [R] float64
  classes: np.ndarray  # [R] int64

  @classmethod
  def concat(cls, per_frame: list[tuple[int, Tracks]], box_dim: int) -> Results:
    if not per_frame:
      z = np.zeros(0)
      return cls(z.astype(np.int64), z.astype(np.int64), np.zeros((0, box_dim)), z,
                 z.astype(np.int64))
    return cls(frame=np.concatenate([np.full(len(t.ids), k, np.int64) for k, t in per_frame]),
               ids=np.concatenate([t.ids for _, t in per_frame]),
               boxes=np.concatenate([t.boxes for _, t in per_frame]),
               scores=np.concatenate([t.scores for _, t in per_frame]),
               classes=np.concatenate([t.classes for _, t in per_frame]))

  def rows(self) -> np.ndarray:
    """[R, B + 3] float64 rows (frame, id, box..., score): MOTChallenge order in 2D."""
    return np.column_stack([self.frame, self.ids, self.boxes, self.scores]).astype(np.float64)
