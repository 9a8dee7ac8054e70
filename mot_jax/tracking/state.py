"""The tracker state: an immutable pytree of fixed-capacity arrays with masks."""

from __future__ import annotations

from typing import Any, ClassVar

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.motion.base import MotionModel


@flax.struct.dataclass
class TrackerState:
  """All track slots of a tracker. T = capacity; a slot is live iff ``alive``.

  Shapes never change between frames; capacity grows by doubling (a new compile), never by
  dropping tracks.
  """
  EMPTY: ClassVar[int] = -1

  motion: Any  # motion-model state, every leaf [T, ...]
  pred: jax.Array  # [T, 4] predicted box for the current frame
  spread: jax.Array  # [T, 4] 1-sigma spread of the prediction (pixels)
  alive: jax.Array  # [T] bool
  confirmed: jax.Array  # [T] bool (False = tentative)
  hits: jax.Array  # [T] int32 matched frames
  time_since_update: jax.Array  # [T] int32 frames since the last match
  age: jax.Array  # [T] int32 frames since birth
  track_id: jax.Array  # [T] int32, EMPTY for free slots

  @property
  def capacity(self) -> int:
    return self.alive.shape[0]


_DUMMY_BOX = np.array([16.0, 16.0, 8.0, 16.0], np.float32)  # keeps empty slots finite


def empty_state(model: MotionModel, capacity: int, image_size) -> TrackerState:
  """A state with ``capacity`` free slots (motion state initialised on a dummy box)."""
  # Every field gets its own buffer: the jitted step donates the state.
  box = jnp.tile(jnp.asarray(_DUMMY_BOX), (capacity, 1))
  score = jnp.zeros((capacity,), jnp.float32)
  motion = jax.vmap(model.init, in_axes=(None, 0, 0, None))(
      model.params, box, score, jnp.asarray(image_size, jnp.float32))
  zeros_i = lambda: jnp.zeros((capacity,), jnp.int32)
  state = TrackerState(motion=motion, pred=box, spread=jnp.zeros_like(box),
                      alive=jnp.zeros((capacity,), bool), confirmed=jnp.zeros((capacity,), bool),
                      hits=zeros_i(), time_since_update=zeros_i(), age=zeros_i(),
                      track_id=jnp.full((capacity,), TrackerState.EMPTY, jnp.int32))
  # The jitted step donates the state, and XLA may hand back one buffer for equal outputs
  # (a motion model's init can return the same box twice): give every leaf its own buffer.
  return jax.tree.map(lambda x: jnp.array(x, copy=True), state)


def grow(state: TrackerState, model: MotionModel, capacity: int, image_size) -> TrackerState:
  """Returns the state with ``capacity`` slots: the old slots first, new free slots after."""
  old = state.capacity
  if capacity <= old:
    raise ValueError(f"capacity must grow: {capacity} <= {old}")
  extra = empty_state(model, capacity - old, image_size)
  return jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), state, extra)
