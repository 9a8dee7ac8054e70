"""The online tracker: one jitted step per frame around a thin NumPy/SciPy host loop.

Per frame k, :meth:`Tracker.step` makes ONE jitted call (plus one for the detection features
when an extras part has a feature stage, e.g. the Siamese embedding), which

  1. applies frame k-1's association (the pending :class:`Association`): motion update for
     matched slots, coasting for the rest, births in free slots, per-slot extras (eq. 6);
  2. predicts every slot into frame k;
  3. computes, against frame k's detections (padded to the detection capacity D): the
     geometry's overlap (the gate of eq. 5), the matching cost of the cost term (eq. 4, when
     there is one), and per slot what the host needs for the box the slot reports if matched
     (the motion model's posterior split at its gain, :mod:`mot_jax.motion.base`);

then ONE explicit copy brings the packed result to the host, where the association (gating,
Hungarian, Deep SORT's cascade, :mod:`~mot_jax.tracking.association`) and the lifecycle
(:mod:`~mot_jax.tracking.lifecycle`) run, and frame k's tracks are assembled: the tracks of
frame k come back from the call that took frame k. Fusing k-1's update with k's prediction
halves the dispatches per frame (DESIGN.md, "Measuring"). Shapes depend only on (T, D), both
grown by doubling, so nothing recompiles in steady state.

Host to device, the two packed NumPy inputs go straight into the jitted call: jit's argument
path is cheaper on these CPUs than a separate ``jax.device_put``. Device to host, the loop reads
only the packed result (two arrays, :class:`StepLayout`), through one explicit copy
(:func:`_fetch`; tests/test_tracker.py proves
there is no other under ``jax.transfer_guard_device_to_host("disallow")``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from mot_jax import boxes as bx
from mot_jax.motion.base import MotionModel, update_or_init
from mot_jax.tracking import association, lifecycle
from mot_jax.tracking.geometry import Geometry, box2d
from mot_jax.tracking.parts import CostTerm, Observation, SlotExtras
from mot_jax.tracking.state import SlotState, TrackerState, empty_slots, grow_dets, grow_slots
from mot_jax.tracking.types import (Association, Detections, Frame, Results, StepLayout,
                                    Tracks)

OUTPUT_BOXES = ("filtered", "detection", "fused")


GATES = ("iou", "mahalanobis")
# Deep SORT's gating threshold: the 0.95 quantile of the chi-square distribution with 4 degrees
# of freedom (its kalman_filter.chi2inv95[4]).
CHI2INV95_4 = 9.4877


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
  """Association and lifecycle settings (Deep SORT's names where they exist)."""
  capacity: int = 64  # initial track slots; doubles when full
  min_det_bucket: int = 32  # initial detection rows per frame; doubles when a frame needs more
  det_score_threshold: float = 0.5  # detections below are not matched (occluders only)
  iou_gate: float = 0.7  # T of eq. 5: a pair is admissible iff IoU distance < T
  gating_constant: float = association.INFTY_COST  # K of eq. 5 (> every acceptance threshold)
  matching: str = "deepsort"  # "deepsort" or "max_matches" (see tracking/association.py)
  n_init: int = 3  # matches before a tentative track is confirmed
  max_age: int = 30  # missed frames before a confirmed track is deleted
  delete_tentative_on_miss: bool = True  # Deep SORT; False: SORT / AB3DMOT
  cascade: bool = True  # Deep SORT matching cascade (recent tracks choose first)
  class_aware: bool = False  # detections match only tracks of their class (KITTI)
  # "filtered" (the motion model's posterior), "detection", or "fused" (prediction and
  # detection weighted by the prediction's spread and det_noise)
  output_box: str = "filtered"
  det_noise: float = 0.05  # detection box sigma as a fraction of its height ("fused")
  output_max_misses: int = 0  # also report confirmed tracks missed for up to this many frames
  gate_spread_scale: float = 0.0  # k > 0: gate on IoU with the prediction grown by k sigma
  # Stage 1's gate: "iou" (eq. 5: IoU distance < iou_gate) or "mahalanobis" (Deep SORT: the
  # squared Mahalanobis distance to the motion model's predicted observation at most
  # mahalanobis_threshold; stage 2 keeps the IoU gate). Needs a cost term (appearance).
  gate: str = "iou"
  mahalanobis_threshold: float = CHI2INV95_4
  # With a cost term (appearance): stage 2's IoU matching takes tentative tracks and confirmed
  # tracks last matched at most this many frames ago (Deep SORT: 1, the previous frame). With
  # max_age, a track that the appearance cost rejects can still match by IoU, as the
  # motion-only tracker's cascade would let it.
  stage2_max_age: int = 1

  def __post_init__(self):
    def need(ok, key, valid):
      if not ok:
        raise ValueError(f"tracker.{key} must be {valid}, got {getattr(self, key)!r}")

    need(self.output_box in OUTPUT_BOXES, "output_box", f"one of {OUTPUT_BOXES}")
    need(self.matching in association.MATCHING_RULES, "matching",
         f"one of {association.MATCHING_RULES}")
    need(self.capacity >= 1, "capacity", ">= 1")
    need(self.min_det_bucket >= 1, "min_det_bucket", ">= 1")
    need(0.0 <= self.det_score_threshold <= 1.0, "det_score_threshold", "in [0, 1]")
    need(0.0 < self.iou_gate <= 2.0, "iou_gate", "in (0, 2] (1 - overlap: IoU <= 1, GIoU <= 2)")
    need(self.gating_constant > 1.0, "gating_constant", "> 1 (above every acceptance threshold)")
    need(self.n_init >= 1, "n_init", ">= 1")
    need(self.max_age >= 0, "max_age", ">= 0")
    need(self.det_noise > 0.0, "det_noise", "> 0 (it divides the fused output's weights)")
    need(self.output_max_misses >= 0, "output_max_misses", ">= 0")
    need(self.gate_spread_scale >= 0.0, "gate_spread_scale", ">= 0")
    need(self.gate in GATES, "gate", f"one of {GATES}")
    need(self.mahalanobis_threshold > 0.0, "mahalanobis_threshold", "> 0")
    need(isinstance(self.stage2_max_age, int) and self.stage2_max_age >= 1, "stage2_max_age",
         "an int >= 1")
    if self.gate == "mahalanobis" and self.gate_spread_scale > 0:
      raise ValueError("tracker.gate_spread_scale > 0 widens the IoU gate: it needs "
                       "tracker.gate='iou', got 'mahalanobis'")


def det_bucket(n: int, minimum: int) -> int:
  """Detection rows for n detections: a power of two >= max(n, minimum)."""
  return max(minimum, 1 << max(0, int(n - 1).bit_length()))


def _device_step(flat_params, slots: SlotState, assoc, dets, det_features, ctx, *, unravel,
                 geometry: Geometry, model: MotionModel, extras: SlotExtras | None,
                 cost: CostTerm | None, cfg: TrackerConfig, layout_flags: tuple,
                 trace_counter: list):
  """Update with frame k-1's association, predict into k, pairwise matrices against k.

  Args:
    flat_params: the {"motion", "extras", "cost"} parameter pytrees raveled into one vector
      (``unravel`` gives them back).
    slots: the device state after frame k-1's prediction.
    assoc: [2, T] int32 packed :class:`Association` of frame k-1.
    dets: [D, B + 4] float32 packed :class:`Detections` of frame k.
    det_features: frame k's detection features [D, ...] (pytree) or None.
  Returns:
    (slots after predicting into frame k, the packed :class:`StepOutput`: (pairs, per_slot)
    float32 arrays as :class:`StepLayout` names them).
  """
  trace_counter[0] += 1  # runs once per trace, i.e. per compile (Tracker.compile_count)
  params = unravel(flat_params)
  layout = StepLayout(geometry.box_dim, dets.shape[0], *layout_flags)
  det_index, birth, coasting = Association.unpack(assoc)
  d = Detections.unpack(dets, geometry.box_dim)
  take = det_index >= 0
  idx = jnp.maximum(det_index, 0)
  matched = take & ~birth
  last = slots.last[idx]  # [T, B + 4] each slot's row of frame k-1's packed detections
  b = geometry.box_dim
  obs_box = jnp.where(take[:, None], last[:, :b], slots.pred)
  obs_score = jnp.where(take, last[:, b], 0.0)
  step_fn = jax.vmap(update_or_init(model), in_axes=(None, 0, 0, 0, 0, 0, None))
  motion = step_fn(params["motion"], slots.motion, obs_box, obs_score, matched, birth, ctx)
  ext = slots.extras
  if extras is not None:
    feats = jax.tree.map(lambda f: f[idx], slots.last_features)
    occluded = slots.last_occlusion[idx]
    if extras.coasting_occlude:
      # Eq. 6's gamma also counts the predicted boxes (into frame k-1, still in slots.pred) of
      # the live tracks that took no detection in frame k-1: a detection that covers such a
      # track's box (e.g. two people the detector merged into one box) is partly someone else.
      occluded = jnp.maximum(occluded, geometry.occlusion_by(
          obs_box, slots.pred, jnp.broadcast_to(coasting[None, :], (len(coasting),) * 2)))
    obs = Observation(box=obs_box, score=obs_score, features=feats, occlusion=occluded)
    ext = jax.vmap(extras.update, in_axes=(None, 0, 0, 0, 0))(params["extras"], ext, obs,
                                                             matched, birth)
  motion, pred, spread = jax.vmap(model.predict, in_axes=(None, 0, None))(params["motion"],
                                                                          motion, ctx)
  occlusion = None
  if extras is not None:
    occlusion = jnp.zeros(d.scores.shape, jnp.float32)
    if geometry.occlusion is not None:
      occlusion = geometry.occlusion(d.boxes, d.present)
  new = slots.replace(motion=motion, pred=pred, extras=ext, last=dets,
                      last_features=det_features, last_occlusion=occlusion)

  overlap = geometry.overlap(pred, d.boxes)
  gate = None
  if layout.gate and cfg.gate == "mahalanobis":
    # Deep SORT's gate: squared Mahalanobis distance of every detection to every slot's
    # predicted observation (the host compares it with mahalanobis_threshold).
    gate = jax.vmap(model.mahalanobis, in_axes=(None, 0, None, None))(params["motion"], motion,
                                                                       d.boxes, ctx)
  elif layout.gate:
    # The predictive spread widens the gate ("a possible region of object presence"): gate on
    # the best IoU of the detection with the prediction moved by up to k sigma of its centre;
    # the matching cost stays the plain IoU distance.
    gate = bx.iou_within_reach(pred, d.boxes, cfg.gate_spread_scale * spread[:, :2])
  cost_matrix = None
  if layout.cost:
    cost_matrix = cost.fn(params["cost"], new, d, det_features, ctx)
  report = None
  if layout.report:  # what the host needs for the box a matched slot reports (Tracker._report)
    report = spread if cfg.output_box == "fused" else jax.vmap(
        model.report, in_axes=(None, 0, None))(params["motion"], motion, ctx)
  return new, layout.pack(pred, overlap, gate, cost_matrix, report)


def _fetch(out) -> tuple[np.ndarray, ...]:
  """The frame's one explicit device-to-host copy (of the step's outputs). ``np.asarray``
  inside a scoped "allow" costs a few microseconds per array where ``jax.device_get`` costs
  ~15 on these CPUs (a frame's budget is a few hundred); every other transfer stays under the
  caller's transfer guard."""
  with jax.transfer_guard_device_to_host("allow"):
    return tuple(np.asarray(x) for x in out)


class Tracker:
  """Online multi-object tracker: geometry, motion model, cost term and extras in one loop.

  Online use (one frame at a time, your own detections)::

      tracker = mot_jax.make_tracker("kalman")
      state = tracker.init(image_size=(1920, 1080))
      for boxes_xywh, scores in detector(video):
        state, tracks = tracker.step(state, boxes_xywh, scores)

  Batch use: :meth:`run` over an iterable of :class:`Frame` (what ``mot-jax track`` calls).
  Both go through the same :meth:`step`.
  """

  def __init__(self, model: MotionModel, cfg: TrackerConfig = TrackerConfig(),
               geometry: Geometry | None = None, cost: CostTerm | None = None,
               extras: SlotExtras | None = None):
    if cost is not None and not cost.max_cost < cfg.gating_constant:
      raise ValueError(f"the {cost.name} cost's acceptance threshold ({cost.max_cost}) must be "
                       f"below tracker.gating_constant ({cfg.gating_constant})")
    self.model = model
    self.cfg = cfg
    self.geometry = geometry or box2d(cfg.class_aware)
    if self.geometry.class_aware != cfg.class_aware:
      self.geometry = dataclasses.replace(self.geometry, class_aware=cfg.class_aware)
    if cfg.iou_gate > self.geometry.max_distance:
      raise ValueError(f"tracker.iou_gate ({cfg.iou_gate}) must be at most "
                       f"{self.geometry.max_distance} for the {self.geometry.name} geometry's "
                       f"overlap (1 - overlap never exceeds it; only GIoU reaches 2)")
    if cfg.gate_spread_scale > 0 and self.geometry.name != "box2d":
      raise ValueError("tracker.gate_spread_scale > 0 is defined for 2D boxes only")
    self.cost = cost
    self.extras = extras
    self._params = {"motion": model.params, "extras": extras and extras.params,
                    "cost": cost and cost.params}
    # The step takes the parameters as one flat vector and unravels it inside (slices, free
    # under jit): every array passed to a jitted call costs dispatch time on these CPUs, and the
    # parameters are several arrays (the Kalman filter's scalars, the LSTM's weights).
    self.step_params, unravel = ravel_pytree(self._params)
    # The box a matched slot reports: its fused box or the model's posterior, from a [P] report
    # row per slot (StepLayout); else the detection (P = 0).
    self._fused = cfg.output_box == "fused"
    report = 0
    if self._fused:
      report = self.geometry.box_dim
    elif cfg.output_box == "filtered" and model.output_host is not None:
      # Shapes only; a 2D context (the image size) for models that read it (the LSTM).
      ctx = jax.ShapeDtypeStruct((2,), jnp.float32)
      mstate = jax.eval_shape(model.init, model.params, jnp.zeros(self.geometry.box_dim),
                              jnp.float32(0), ctx)
      report = jax.eval_shape(model.report, model.params, mstate, ctx).shape[0]
    if cfg.gate == "mahalanobis":
      if model.mahalanobis is None:
        raise ValueError(f"tracker.gate='mahalanobis' needs a motion model with a Mahalanobis "
                         f"distance (kalman and an LSTM with its Kalman filter have one; "
                         f"this {model.name} does not)")
      if cost is None:
        raise ValueError("tracker.gate='mahalanobis' gates stage 1's appearance cost, as in "
                         "Deep SORT: it needs an appearance part (appearance.enabled=true)")
    self._mahalanobis = cfg.gate == "mahalanobis"
    self._layout_flags = (cfg.gate_spread_scale > 0 or self._mahalanobis,
                          cost is not None, report)
    self._coasting_occlude = extras is not None and extras.coasting_occlude
    if self._coasting_occlude and self.geometry.occlusion_by is None:
      raise ValueError(f"appearance.occluders='detections+coasting' needs a geometry with an "
                       f"occluded fraction; {self.geometry.name} has none")
    self._dummy = np.asarray(self.geometry.dummy_box, np.float32)
    self._pad_row = Detections.pad_row(self._dummy)
    self._traces = [0]
    # Built once; jax.jit caches one executable per (T, D).
    self._step = jax.jit(functools.partial(
        _device_step, unravel=unravel, geometry=self.geometry, model=model, extras=extras,
        cost=cost, cfg=cfg, layout_flags=self._layout_flags, trace_counter=self._traces),
        donate_argnums=(1,))
    self._embed = None
    self._embed_traces = [0]
    if extras is not None and extras.embed is not None:
      self._embed = jax.jit(self._embed_fn, static_argnums=(2,))

  @property
  def params(self) -> dict:
    """{"motion", "extras", "cost"}: the parts' parameters (fixed once the tracker is built)."""
    return self._params

  @property
  def needs_images(self) -> bool:
    """Whether :meth:`step` reads the frame's pixels (an appearance part)."""
    return self.extras is not None and self.extras.needs_image

  @property
  def needs_occluders(self) -> bool:
    """Whether below-threshold detections are passed to the step (as occluders, eq. 6)."""
    return self.extras is not None and self.extras.needs_occluders

  # ------------------------------------------------------------------ device calls
  def _layout(self, det_capacity: int) -> StepLayout:
    return StepLayout(self.geometry.box_dim, det_capacity, *self._layout_flags)

  def _embed_fn(self, params, aux, det_capacity: int):
    self._embed_traces[0] += 1  # once per trace (= compile) of the feature stage
    feats = self.extras.embed(params, aux)
    pad = det_capacity - jax.tree.leaves(feats)[0].shape[0]
    return jax.tree.map(lambda f: jnp.pad(f, [(0, pad)] + [(0, 0)] * (f.ndim - 1)), feats)

  @property
  def compile_count(self) -> int:
    """How many times the step has been traced (= compiled) so far: one per (T, D) seen."""
    return self._traces[0]

  @property
  def embed_compile_count(self) -> int:
    """Traces of the feature stage (appearance): one per (crop bucket, D) seen."""
    return self._embed_traces[0]

  # ------------------------------------------------------------------ state
  def init(self, image_size=None, ctx=None) -> TrackerState:
    """A fresh state for one sequence.

    Args:
      image_size: (W, H) of the frames (2D models normalise by it).
      ctx: the motion model's per-sequence context instead, for geometries that need another.
    """
    if ctx is None:
      if image_size is None:
        raise ValueError("Tracker.init needs image_size=(W, H) (or ctx=...)")
      ctx = jnp.asarray(image_size, jnp.float32)
    cfg = self.cfg
    slots = empty_slots(self.model, self.extras, cfg.capacity, cfg.min_det_bucket, self._dummy,
                        ctx)
    return TrackerState(slots=slots, table=lifecycle.TrackTable.empty(cfg.capacity),
                        pending=Association.none(cfg.capacity), ctx=ctx)

  # ------------------------------------------------------------------ one frame
  def _detections(self, boxes, scores, classes, det_capacity):
    """Host: threshold, convert to the internal layout, order matchable first, pad."""
    scores = np.asarray(scores, np.float32).reshape(-1)
    n = len(scores)
    boxes = np.asarray(boxes, np.float32).reshape(n, self.geometry.box_dim)
    if classes is not None:
      classes = np.asarray(classes).reshape(-1)
    keep = scores >= self.cfg.det_score_threshold
    m = n
    if not keep.all():  # matchable rows first, then (appearance) the occluder-only ones
      order = np.flatnonzero(keep)
      m = len(order)
      if self.needs_occluders:
        order = np.concatenate([order, np.flatnonzero(~keep)])
      boxes, scores, n = boxes[order], scores[order], len(order)
      classes = None if classes is None else classes[order]
    d = max(det_capacity, det_bucket(n, self.cfg.min_det_bucket))
    packed, dets = Detections.pack_host(self.geometry.to_internal(boxes), scores, classes, m, d,
                                        self._pad_row)
    return packed, dets, m

  def step(self, state: TrackerState, boxes, scores, classes=None,
           image=None) -> tuple[TrackerState, Tracks]:
    """Tracks one frame.

    Args:
      state: from :meth:`init` or the previous call (consumed: use the returned one).
      boxes: [n, B] detections in the geometry's user layout (2D: x, y, w, h pixels).
      scores: [n] confidences; those below ``tracker.det_score_threshold`` are not matched.
      classes: [n] int class ids (class-aware association), or None.
      image: the frame ([H, W, 3] uint8, or a zero-argument callable returning it), needed only
        when an extras part reads pixels (appearance).
    Returns:
      (the new state, this frame's reported :class:`Tracks`).
    """
    cfg = self.cfg
    slots, table, pending = state.slots, state.table, state.pending
    packed, dets, m = self._detections(boxes, scores, classes, slots.det_capacity)
    d = len(dets.scores)
    if d > slots.det_capacity:
      slots = grow_dets(slots, self.extras, d, self._dummy)
    feats = None
    if self.extras is not None:
      feats = self._features(dets, image, d)
    slots, out = self._step(self.step_params, slots, pending.packed, packed, feats,
                                  state.ctx)
    out = self._layout(d).unpack(_fetch(out))

    table = lifecycle.tick(table)
    matches, unmatched = association.associate(
        out.overlap, table.alive, table.confirmed, table.time_since_update, m,
        iou_gate=cfg.iou_gate, cascade=cfg.cascade, max_age=cfg.max_age, rule=cfg.matching,
        appearance_cost=out.cost, gating_constant=cfg.gating_constant,
        appearance_max_cost=self.cost.max_cost if self.cost else 1.0,
        gate_iou=None if self._mahalanobis else out.gate,
        stage1_gate=(out.gate <= cfg.mahalanobis_threshold) if self._mahalanobis else None,
        track_classes=table.cls if cfg.class_aware else None,
        det_classes=dets.classes if cfg.class_aware else None,
        stage2_max_age=cfg.stage2_max_age)
    cap = table.capacity
    free = np.flatnonzero(~table.alive)
    if len(unmatched) > len(free):  # grow by doubling; never drop a track
      new_cap = cap
      while new_cap - cap + len(free) < len(unmatched):
        new_cap *= 2
      slots = grow_slots(slots, self.model, self.extras, new_cap, self._dummy, state.ctx)
      table = table.grow(new_cap)
      free = np.concatenate([free, np.arange(cap, new_cap)])
      cap = new_cap
    born_slots = free[:len(unmatched)]
    next_id = state.next_id + len(unmatched)
    table, emit = lifecycle.advance(table, matches[:, 0], born_slots,
                                    np.arange(state.next_id, next_id),
                                    dets.classes[unmatched].astype(np.int32), n_init=cfg.n_init,
                                    max_age=cfg.max_age,
                                    output_max_misses=cfg.output_max_misses,
                                    delete_tentative_on_miss=cfg.delete_tentative_on_miss)
    assoc = Association.build(cap, matches, born_slots, unmatched,
                              table.alive if self._coasting_occlude else None)
    tracks = self._report(out, emit, assoc, dets, table)
    # Built directly: a dataclass replace costs more than the rest of this line.
    new_state = TrackerState(slots=slots, table=table, pending=assoc, ctx=state.ctx,
                             next_id=next_id, frame=state.frame + 1)
    return new_state, tracks

  def _report(self, out, emit, assoc, dets, table) -> Tracks:
    """This frame's tracks: the posterior (or detection) box of matched and new slots, the
    prediction for coasting ones (``output_max_misses``)."""
    slots = np.flatnonzero(emit)
    di = assoc.packed[0].take(slots)
    coast = di < 0
    j = np.maximum(di, 0)
    box = dets.boxes.take(j, axis=0)  # matched and new slots: the detection (a fresh copy)
    score = dets.scores.take(j).astype(np.float64)
    if coast.any():  # confirmed tracks reported while missed (output_max_misses)
      box[coast] = out.pred[slots[coast]]
      score[coast] = 0.0
    if out.report is not None:
      m = ~coast & (assoc.packed[1].take(slots) == 0)  # births report their detection
      if m.any():
        box[m] = self._matched_box(out, slots[m], box[m])
    return Tracks(ids=table.track_id.take(slots), boxes=self.geometry.to_user(box), scores=score,
                  classes=table.cls.take(slots).astype(np.int64))

  def _matched_box(self, out, slots, det_boxes):
    """[M, B] the box matched slots report for their detections ``det_boxes`` [M, B]."""
    rep = out.report[slots]
    if not self._fused:
      return self.model.output_host(rep, det_boxes)  # the model's posterior (its split)
    # Precision-weighted mean of the motion model's prediction (sigma = its spread) and the
    # detection (sigma = det_noise * height): a posterior for models without a filter.
    w_pred = 1.0 / (np.square(rep) + 1e-6)
    w_det = 1.0 / np.square(self.cfg.det_noise * det_boxes[:, 3:4])
    return (w_pred * out.pred[slots] + w_det * det_boxes) / (w_pred + w_det)

  def _features(self, dets, image, d):
    """Stage 1 of the appearance pipeline: per-detection features for this frame, [D, ...]."""
    ex = self.extras
    # Only matchable detections need features; occluder-only rows (eq. 6) get zeros.
    n = int(dets.valid.sum())
    if ex.needs_image and callable(image):
      image = image()
    if ex.needs_image and image is None and n:
      raise ValueError(f"the {ex.name} part needs the frame's image: pass image= to step()")
    aux = ex.prepare(image, self.geometry.to_user(dets.boxes[:n])) if ex.prepare else None
    b = det_bucket(n, 1) if n else 1
    aux = jax.tree.map(lambda x: np.concatenate(
        [x, np.zeros((b - len(x),) + x.shape[1:], x.dtype)]), aux)
    return self._embed(ex.params, aux, d)

  # ------------------------------------------------------------------ whole sequences
  def run(self, frames: Iterable, image_size=None, ctx=None) -> Results:
    """Tracks a sequence frame by frame through :meth:`step`.

    Args:
      frames: iterable over frames 1..N of :class:`Frame` or (boxes [n, B], scores [n]) pairs
        (user layout); consumed lazily.
      image_size, ctx: as for :meth:`init`.
    Returns:
      :class:`Results`, frames counted from 1.
    """
    state = self.init(image_size, ctx)
    per_frame = []
    for k, f in enumerate(frames, start=1):
      f = f if isinstance(f, Frame) else Frame(*f)
      state, tracks = self.step(state, f.boxes, f.scores, f.classes, f.image)
      if len(tracks.ids):
        per_frame.append((k, tracks))
    return Results.concat(per_frame, self.geometry.box_dim)

  def warmup(self, image_size=None, ctx=None, det_capacity: int | None = None) -> None:
    """Compiles the step for a detection capacity (default: the initial one) at the initial
    slot capacity. Benchmarks call this first so that the frames per second they report
    measure tracking, not compilation; the results do not depend on it."""
    state = self.init(image_size, ctx)
    d = det_capacity or self.cfg.min_det_bucket
    slots = state.slots
    if d > slots.det_capacity:
      slots = grow_dets(slots, self.extras, d, self._dummy)
    dets = Detections.empty(d, self._dummy)
    feats = None
    if self.extras is not None:
      one = self.extras.empty_features(self.extras.params)
      feats = jax.tree.map(lambda x: jnp.zeros((d,) + jnp.shape(x), x.dtype), one)
    _, out = self._step(self.step_params, slots, state.pending.packed, dets.pack(), feats,
                              state.ctx)
    jax.block_until_ready(out)
