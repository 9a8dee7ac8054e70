"""The tracker state: an immutable pytree of fixed-capacity arrays with masks.

Two halves, split by where they live:

* :class:`SlotState` (device): what the jitted step reads and writes: the motion state, the
  prediction, the per-slot extras of every slot, and the previous frame's detections (with
  their features and occluded fractions when an extras part uses them), from which the next
  step gathers each slot's observation. Only what the next step reads is kept: each leaf is
  passed to and returned from every jitted call, and each costs dispatch time per frame (the
  prediction's spread is used within its own step only).
* :class:`~mot_jax.tracking.lifecycle.TrackTable` and the pending
  :class:`~mot_jax.tracking.types.Association` (host NumPy): the lifecycle and the association
  that the next step applies.

Shapes never change between frames: T (track slots) and D (detection rows) grow by doubling
(a new compile), never by dropping a track or a detection.
"""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

from mot_jax.contracts import MotionModel, SlotExtras
from mot_jax.tracking.lifecycle import TrackTable
from mot_jax.tracking.types import Association, Detections

Extras = dict[str, SlotExtras]  # the cost terms' per-slot extras, by term name


@flax.struct.dataclass
class SlotState:
  """Device half of the state. T = slot capacity, D = detection capacity, B = box width."""
  motion: Any  # motion-model state, every leaf [T, ...]
  pred: jax.Array  # [T, B] predicted box for the current frame
  extras: Any  # {term: per-slot extras, every leaf [T, ...]}, or None
  last: jax.Array  # [D, B + 4] the previous frame's detections, packed (Detections.pack)
  last_features: Any  # {term: their features [D, ...] (pytree)}, or None
  last_occlusion: jax.Array | None  # [D] their occluded fractions (eq. 6's gamma), or None

  @property
  def capacity(self) -> int:
    return self.pred.shape[0]

  @property
  def det_capacity(self) -> int:
    return self.last.shape[0]


@flax.struct.dataclass
class TrackerState:
  """Everything a tracker carries from frame to frame; thread it through ``Tracker.step``.

  The step donates ``slots`` (its device buffers are reused in place), so a state passed to
  ``step`` must not be used again: keep the one it returns.
  """
  slots: SlotState
  table: TrackTable = flax.struct.field(pytree_node=False)
  pending: Association = flax.struct.field(pytree_node=False)
  ctx: Any  # per-sequence context for the motion model (2D: image size [2])
  next_id: int = flax.struct.field(pytree_node=False, default=1)
  frame: int = flax.struct.field(pytree_node=False, default=0)  # frames stepped so far
  # 2D: the frames' (W, H), on the host (init's image_size; ctx holds it on the device)
  image_size: tuple[int, int] | None = flax.struct.field(pytree_node=False, default=None)
  # camera-motion compensation: what this frame left for the next one's estimate (host; the
  # reported track boxes, or the grey frame and its detections), or None
  cmc: Any = flax.struct.field(pytree_node=False, default=None)
  # the lifecycle's frame counts for this sequence's frame rate (host ints,
  # :class:`~mot_jax.tracking.tracker.FrameAges`; Tracker.init resolves them)
  ages: Any = flax.struct.field(pytree_node=False, default=None)

  @property
  def capacity(self) -> int:
    return self.table.capacity


def _slot_block(model: MotionModel, extras: Extras, capacity: int, dummy_box, ctx) -> dict:
  box = jnp.tile(jnp.asarray(dummy_box, jnp.float32), (capacity, 1))
  motion = jax.vmap(model.init, in_axes=(None, 0, 0, None))(
      model.params, box, jnp.zeros((capacity,), jnp.float32), ctx)
  ext = None
  if extras:
    ext = {name: jax.tree.map(lambda x: jnp.tile(x[None], (capacity,) + (1,) * jnp.ndim(x)),
                              ex.init(ex.params)) for name, ex in extras.items()}
  return dict(motion=motion, pred=box, extras=ext)


def empty_features(extras: Extras, rows: int) -> dict | None:
  """{term: zero features [rows, ...]} of every extras part, or None without extras."""
  if not extras:
    return None
  return {name: jax.tree.map(lambda x: jnp.zeros((rows,) + jnp.shape(x), x.dtype),
                             ex.empty_features(ex.params)) for name, ex in extras.items()}


def _det_block(extras: Extras, det_capacity: int, dummy_box) -> dict:
  last = jnp.asarray(Detections.empty(det_capacity, dummy_box).pack())
  occlusion = jnp.zeros((det_capacity,), jnp.float32) if extras else None
  return dict(last=last, last_features=empty_features(extras, det_capacity),
              last_occlusion=occlusion)


def _own_buffers(tree):
  # The jitted step donates the slots, and XLA may hand back one buffer for equal outputs (a
  # motion model's init can return the same box twice): give every leaf its own buffer.
  return jax.tree.map(lambda x: jnp.array(x, copy=True), tree)


def empty_slots(model: MotionModel, extras: Extras, capacity: int, det_capacity: int,
                dummy_box, ctx) -> SlotState:
  """Device state with ``capacity`` free slots (motion initialised on a dummy box)."""
  return _own_buffers(SlotState(**_slot_block(model, extras, capacity, dummy_box, ctx),
                                **_det_block(extras, det_capacity, dummy_box)))


def grow_slots(slots: SlotState, model: MotionModel, extras: Extras, capacity: int, dummy_box,
               ctx) -> SlotState:
  """The slots with ``capacity`` rows: the old ones first, free ones after."""
  if capacity <= slots.capacity:
    raise ValueError(f"capacity must grow: {capacity} <= {slots.capacity}")
  new = _slot_block(model, extras, capacity - slots.capacity, dummy_box, ctx)
  cat = lambda a, b: jnp.concatenate([a, b], axis=0)
  grown = {k: jax.tree.map(cat, getattr(slots, k), v) for k, v in new.items()}
  return _own_buffers(slots.replace(**grown))


def grow_dets(slots: SlotState, extras: Extras, det_capacity: int, dummy_box) -> SlotState:
  """The slots with room for ``det_capacity`` detections per frame (old rows first)."""
  if det_capacity <= slots.det_capacity:
    raise ValueError(f"detection capacity must grow: {det_capacity} <= {slots.det_capacity}")
  new = _det_block(extras, det_capacity - slots.det_capacity, dummy_box)
  cat = lambda a, b: jnp.concatenate([a, b], axis=0)
  grown = {k: jax.tree.map(cat, getattr(slots, k), v) for k, v in new.items()}
  return _own_buffers(slots.replace(**grown))
