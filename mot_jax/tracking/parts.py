"""The tracker's pluggable parts besides geometry and motion: cost terms and per-slot extras.

Both are small frozen records of pure functions (like optax's ``GradientTransformation``); the
frame loop calls only their fields, so a new part (the Siamese appearance cost and its
templates, a 3D overlap) is a new record plus a config, never an edit of the loop.

* :class:`CostTerm`: eq. 5's c_ij, a pure ``[T, D]`` function of the slots, the frame's
  detections and their features, computed inside the same jitted step as the gate. Without one
  the matching cost is the IoU distance of the geometry's overlap.
* :class:`SlotExtras`: per-slot state beside the motion state (appearance templates), updated
  from the matched detection (eq. 6), grown with the state; optionally with a per-detection
  feature stage (eq. 4's embedding of all crops of a frame in one batched call) that may need
  the frame's pixels.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple


class Observation(NamedTuple):
  """What one slot observed in the frame it was matched (or born) in, for ``SlotExtras.update``.

  ``features`` is the row of the frame's detection features (a pytree); ``occlusion`` is the
  detection's occluded fraction by the frame's other detections (eq. 6's gamma; 0 where the
  geometry has none), and with ``SlotExtras.coasting_occlude`` also by the predicted boxes of
  the live tracks that took no detection in that frame.
  """
  box: Any  # [B]
  score: Any  # []
  features: Any  # pytree, one detection's features
  occlusion: Any  # []


@dataclasses.dataclass(frozen=True)
class CostTerm:
  """A matching cost: ``fn(params, slots, dets, det_features, ctx) -> [T, D]``.

  ``slots`` is the :class:`~mot_jax.tracking.state.SlotState` after this frame's prediction,
  ``dets`` the frame's :class:`~mot_jax.tracking.types.Detections`, ``det_features`` their
  features (from :class:`SlotExtras`) or None. Pairs costing more than ``max_cost`` are
  rejected (Deep SORT's ``max_cosine_distance`` plays this role for appearance); it must stay
  below the gating constant K.
  """
  name: str
  params: Any
  fn: Callable
  max_cost: float


@dataclasses.dataclass(frozen=True)
class SlotExtras:
  """Per-slot state beside the motion state, with an optional per-detection feature stage.

  Attributes:
    name: e.g. "templates".
    params: pytree passed as the first argument of every function below.
    init: ``(params) -> one slot's extras`` (a fixed-shape pytree; the tracker stacks it).
    update: ``(params, extras, obs: Observation, matched [] bool, birth [] bool) -> extras`` for
      ONE slot; the tracker vmaps it. Unmatched slots must keep their extras (a lost track keeps
      its template for ``max_age`` frames).
    empty_features: ``(params) -> one detection's features`` (zeros; fills padding rows).
    prepare: host, ``(image [H, W, 3] uint8 or None, user_boxes [n, B]) -> aux`` NumPy pytree
      with leading axis n (e.g. the resized crops), or None when the features need no host work.
    embed: device, ``(params, aux with leading axis n_pad) -> features [n_pad, ...]``, batched
      over the frame's detections in one jitted call (stage 1).
    needs_image: ``prepare`` reads the frame's pixels (the frame source decodes it lazily).
    needs_occluders: below-threshold detections are passed along as occluders (eq. 6's gamma
      counts them), though they are never matched.
    coasting_occlude: the predicted boxes of live tracks that took no detection in a frame
      also occlude that frame's detections (eq. 6's gamma): a person the detector merged into
      another's box, or missed, still hides part of it.
  """
  name: str
  params: Any
  init: Callable
  update: Callable
  empty_features: Callable
  prepare: Callable | None = None
  embed: Callable | None = None
  needs_image: bool = False
  needs_occluders: bool = False
  coasting_occlude: bool = False
