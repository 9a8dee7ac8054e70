"""The contracts of the tracker's swappable parts: small frozen records of pure functions.

Every tracker (Kalman, LSTM, appearance, 3D) is one frame loop (:mod:`mot_jax.tracking.tracker`)
over these records, like optax's ``GradientTransformation(init, update)``: the loop calls only
their fields, so a new part is a new record built by a registered builder
(:mod:`mot_jax.registry`), never an edit of the loop. This module sits below tracking, motion
and appearance, which all import it.

* :class:`Geometry`: what a box is (its width B and layout) and how user boxes map to the
  tracker's internal layout and back; eq. 6's occluded fraction where the geometry has one.
* :class:`MotionModel`: per-track ``init`` / ``predict`` / ``update`` (vmapped over slots),
  optionally a ``warp`` for camera-motion compensation.
* :class:`CostTerm`: a pure ``[T, D]`` function of the slots and the frame's detections (IoU
  distance, eq. 4's appearance cost, a Mahalanobis distance, ...), with the threshold at which
  it gates and the bound up to which a stage that costs by it alone accepts a pair; a term may
  come with the per-slot :class:`SlotExtras` it reads (appearance templates).
* :class:`SlotExtras`: per-slot state beside the motion state, updated from the matched
  detection (eq. 6), optionally with a per-detection feature stage (eq. 4's embedding).
* :class:`OutputBox`: the box a matched track reports (the motion model's posterior, the
  detection, a fused box), split into a per-slot device part and a per-pair host part.
* :class:`Matcher`: a host assignment rule on one stage's cost matrix (Deep SORT's
  ``min_cost_matching``, its matching cascade, greedy).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Geometry:
  """A box geometry: layout and conversions (pure functions).

  Attributes:
    name: e.g. "box2d".
    box_fields: internal layout, one name per box parameter (B = len(box_fields)).
    user_fields: the layout users pass to ``Tracker.step`` and get back.
    dummy_box: a valid internal box that keeps empty slots finite.
    to_internal: host, NumPy: user boxes [n, B] -> internal [n, B].
    to_user: host, NumPy: internal boxes [n, B] -> user layout [n, B].
    occlusion: device, jnp: (boxes [D, B], present [D] bool) -> [D] occluded fraction of each box
      by the others (eq. 6's gamma), or None where the geometry has no such notion.
    occlusion_by: device, jnp: (boxes [N, B], occluders [M, B], mask [N, M] bool) -> [N] the
      occluded fraction of each box by the occluders its mask row selects (eq. 6's gamma with
      the coasting tracks' predicted boxes as occluders), or None.
  """
  name: str
  box_fields: tuple[str, ...]
  user_fields: tuple[str, ...]
  dummy_box: tuple[float, ...]
  to_internal: Callable
  to_user: Callable
  occlusion: Callable | None = None
  occlusion_by: Callable | None = None

  @property
  def box_dim(self) -> int:
    return len(self.box_fields)

  @property
  def height_index(self) -> int:
    """Column of the box height ("h"): the scale of a box's detection noise."""
    return self.box_fields.index("h")


@dataclasses.dataclass(frozen=True)
class MotionModel:
  """A motion model: a name, its parameters and three per-track pure functions.

  * ``init(params, box[B], score[], ctx) -> mstate``
  * ``predict(params, mstate, ctx) -> (mstate, pred_box[B], spread[B])``
  * ``update(params, mstate, box[B], score[], matched[] bool, ctx) -> mstate``

  Boxes are in the geometry's internal layout: B = 4, (cx, cy, w, h) pixels, in 2D; B = 7,
  (x, y, z, h, w, l, ry) camera coordinates, in 3D. ``ctx`` is the per-sequence context the
  tracker was initialised with (2D: the image size (W, H) as a [2] float32 array, which the
  LSTM normalises by; the Kalman filters ignore it). ``spread`` is a per-parameter standard
  deviation. ``mstate`` is a fixed-shape pytree, so a state of T slots holds it with a leading
  [T] axis. Unmatched tracks are updated with ``matched`` False (they coast on the prediction).

  Optional fields:
    output: ``(params, mstate) -> box[B]``, the filtered box after an update (the Kalman
      posterior). The tracker reports it for matched tracks through the posterior split at its
      gain, a pair that must give the same box as ``output(update(mstate, box, True))``:
    report: ``(params, mstate, ctx) -> r[P]``, device, per slot, on the predicted state (for the
      Kalman filters: the predicted observation and the gain of each coordinate);
    output_host: ``(r [M, P], box [M, B]) -> [M, B]``, host, NumPy, the posterior box of M
      (slot, detection) pairs from their slots' ``r`` and the detections.
    update_or_init: ``(params, mstate, box, score, matched, birth, ctx) -> mstate``, both in one
      pass (a model whose init and update share their expensive part, the LSTM cell);
      :func:`update_or_init` gives the default.
    mahalanobis: ``(params, mstate, boxes [D, B], ctx) -> [D]`` squared Mahalanobis distance of
      each box to the predicted observation (Deep SORT's gating distance).
    warp: ``(params, mstate, m [2, 3]) -> mstate``, the state moved into the next frame's
      pixels by the camera's similarity ``m`` (camera-motion compensation, applied before
      ``predict``; :mod:`mot_jax.tracking.cmc`). Models without it cannot take ``cmc.*``.
  """
  name: str
  params: Any  # pytree passed as the first argument of every function
  init: Callable
  predict: Callable
  update: Callable
  output: Callable | None = None
  update_or_init: Callable | None = None
  report: Callable | None = None
  output_host: Callable | None = None
  mahalanobis: Callable | None = None
  warp: Callable | None = None


def update_or_init(model: MotionModel) -> Callable:
  """The model's fused update/birth function, or the default: both, then select."""
  if model.update_or_init is not None:
    return model.update_or_init

  def fn(params, mstate, box, score, matched, birth, ctx):
    upd = model.update(params, mstate, box, score, matched, ctx)
    new = model.init(params, box, score, ctx)
    return jax.tree.map(lambda n, u: jnp.where(birth, n, u), new, upd)

  return fn


def posterior(model: MotionModel) -> Callable | None:
  """``(params, mstate, box, score, ctx) -> box``: the box a track reports if it is matched to
  ``box`` (the model's ``output`` after the update), or None for models without ``output``."""
  if model.output is None:
    return None

  def fn(params, mstate, box, score, ctx):
    return model.output(params, model.update(params, mstate, box, score, True, ctx))

  return fn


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
class Embedding:
  """A feature stage's device function with its static config bound: ``fn(params, config,
  aux)`` called as ``(params, aux)``. Equal and hashed by value, so every tracker built with
  the same embedding shares one compiled feature stage (a sweep's grid, a test's rebuilds:
  MobileNetV2's trace alone is about half a second per crop bucket)."""
  fn: Callable
  config: Any  # hashable (a frozen dataclass)

  def __call__(self, params, aux):
    return self.fn(params, self.config, aux)


@dataclasses.dataclass(frozen=True)
class SlotExtras:
  """Per-slot state beside the motion state, with an optional per-detection feature stage.

  Attributes:
    name: e.g. "siamese templates".
    params: pytree passed as the first argument of every function below.
    init: ``(params) -> one slot's extras`` (a fixed-shape pytree; the tracker stacks it).
    update: ``(params, extras, obs: Observation, matched [] bool, birth [] bool) -> extras`` for
      ONE slot; the tracker vmaps it. Unmatched slots must keep their extras (a lost track keeps
      its template for ``max_age`` frames).
    empty_features: ``(params) -> one detection's features`` (zeros; fills padding rows).
    prepare: host, ``(image [H, W, 3] uint8 or None, user_boxes [n, B]) -> aux`` NumPy pytree
      with leading axis n (e.g. the resized crops), or None when the features need no host work.
    embed: device, ``(params, aux with leading axis n_pad) -> features [n_pad, ...]``, batched
      over the frame's detections in one jitted call (stage 1 of the paper's two); trackers
      whose ``embed`` compare equal share that call's compilations (an :class:`Embedding`
      compares by value, a plain function by identity).
    needs_image: ``prepare`` reads the frame's pixels (the frame source decodes it lazily).
    needs_occluders: below-threshold detections are passed along as occluders (eq. 6's gamma
      counts them), though they are never matched.
    coasting_occlude: the predicted boxes of live tracks that took no detection in a frame
      also occlude that frame's detections (eq. 6's gamma).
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


class PairInputs(NamedTuple):
  """What a cost term sees inside the jitted step, after this frame's prediction."""
  pred: Any  # [T, B] every slot's predicted box for this frame
  spread: Any  # [T, B] its 1-sigma spread (the motion model's)
  motion: Any  # the motion state, every leaf [T, ...]
  motion_params: Any  # the motion model's parameters
  extras: Any  # this term's per-slot extras state (leaves [T, ...]), or None
  dets: Any  # the frame's Detections (mot_jax.tracking.types), padded to D rows
  det_features: Any  # this term's features of the detections [D, ...], or None
  ctx: Any  # the per-sequence context (2D: image size)


@dataclasses.dataclass(frozen=True)
class CostTerm:
  """A pairwise term of the association: ``fn(params, inputs: PairInputs) -> [T, D]``, lower is
  better, pure and jit-able; the step computes every term a config's stages use in one call.

  Attributes:
    name: the name stages use (``iou``, ``siamese``, ...).
    params: pytree passed as the first argument of ``fn`` / ``gate_fn`` (and of its extras').
    fn: the cost.
    accept: the largest cost of an acceptable pair when a stage costs by this term without
      also gating by it (1 for a distance in [0, 1]): the stage's default ``max_cost`` (a
      weighted sum of terms: the weighted sum of their bounds).
    gate: the threshold at which the term gates a pair, or None if it cannot gate: a stage
      listing the term among its ``gates`` admits a pair iff its gate value is below the
      threshold (``strict``) or at most it; a stage that both costs and gates by the term (and
      the gate reads ``fn`` itself) bounds that term's cost by this threshold instead of
      ``accept`` (eq. 5: the IoU distance is accepted below T).
    strict: ``<`` (eq. 5's d_ij < T) rather than ``<=``.
    gate_fn: the block compared with ``gate`` where it differs from ``fn`` (the IoU of a
      prediction grown by its spread), same signature; None = ``fn``.
    extras: the per-slot state this term reads (appearance templates), or None.
  """
  name: str
  params: Any
  fn: Callable
  accept: float
  gate: float | None = None
  strict: bool = False
  gate_fn: Callable | None = None
  extras: SlotExtras | None = None


@dataclasses.dataclass(frozen=True)
class OutputBox:
  """The box a matched track reports, split at the host/device boundary.

  ``report(motion_params, mstate, pred [B], spread [B], ctx) -> [P]`` runs on the device per
  slot after the prediction; ``host(report [M, P], pred [M, B] or None, det_boxes [M, B]) ->
  [M, B]`` runs on the host for the M matched pairs (``pred`` only when ``reads_prediction``).
  ``width`` = P; P = 0 (``report`` None) reports the detection itself.
  """
  name: str
  width: int
  report: Callable | None
  host: Callable | None
  reads_prediction: bool = False


@dataclasses.dataclass(frozen=True)
class Matcher:
  """A host assignment rule on one stage's cost matrix.

  Attributes:
    name: e.g. "cascade".
    fn: ``(cost [L, N], max_cost, track_idx, det_idx, time_since_update [L]) -> (matches [M, 2]
      (row, col), unmatched track_idx, unmatched det_idx)``, accepting only pairs with ``cost <=
      max_cost`` (cells above it are not admissible); ``time_since_update`` is the frames since
      each row's last match (1 = the previous frame), for rules that order by age.
    depth: rows last matched more than this many frames ago never match (Deep SORT's cascade
      depth), or None.
    by_age: rows are matched level by level, the most recently matched first (the cascade).
    picks_cheapest: given one column, the rule takes the cheapest admissible row (of the first
      level that has one, ``by_age``), ties to the first row: true of Deep SORT's min-cost
      matching, its cascade and greedy matching. The association then resolves one detection
      wanted only by tracks that want only it without calling ``fn`` (exact).
    with_max_age: ``max_age -> Matcher``: the same rule for a sequence whose lifecycle reads
      another ``tracker.max_age`` (``tracker.reference_fps`` scales it per frame rate), for a
      rule that reads it (the cascade's depth); None: it reads none.
  """
  name: str
  fn: Callable
  depth: int | None = None
  by_age: bool = False
  picks_cheapest: bool = False
  with_max_age: Callable | None = None
