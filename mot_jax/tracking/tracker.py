"""The online tracker: one jitted step per frame around a thin NumPy/SciPy host loop.

Per frame k, :meth:`Tracker.step` makes ONE jitted call (plus one for the detection features
when an extras part has a feature stage, e.g. the Siamese embedding), which

  1. applies frame k-1's association (the pending :class:`Association`): motion update for
     matched slots, coasting for the rest, births in free slots, per-slot extras (eq. 6);
  2. predicts every slot into frame k;
  3. computes, against frame k's detections (padded to the detection capacity D): every
     pairwise block the association stages read (each cost term's ``[T, D]`` value: the IoU
     distance of eq. 5, eq. 4's appearance cost, ...), and per slot what the host needs for the
     box the slot reports if matched (the output box's report, e.g. the motion model's
     posterior split at its gain, :mod:`mot_jax.contracts`);

then ONE explicit copy brings the packed result to the host, where the association stages
(:mod:`~mot_jax.tracking.stages`: gating, Hungarian, Deep SORT's cascade) and the lifecycle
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
import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from mot_jax.contracts import (CostTerm, Geometry, Matcher, MotionModel, Observation, OutputBox,
                               PairInputs, update_or_init)
from mot_jax.errors import ConfigError, InputError
from mot_jax.tracking import association, cmc, interpolate, lifecycle
from mot_jax.tracking.stages import Stage, compile_stages
from mot_jax.tracking.state import (SlotState, TrackerState, empty_features, empty_slots,
                                    grow_dets, grow_slots)
from mot_jax.tracking.types import (Association, Detections, Frame, Results, StepLayout,
                                    Tracks)


@functools.cache
def _size_columns(fields: tuple[str, ...]) -> slice | list[int]:
  """The columns of the size fields (w, h, l) of a user layout: a slice when contiguous."""
  cols = [k for k, f in enumerate(fields) if f in ("w", "h", "l")]
  return slice(cols[0], cols[-1] + 1) if cols == list(range(cols[0], cols[-1] + 1)) else cols


def check_step_inputs(geometry: Geometry, boxes, scores, classes):
  """The API's input contract for one frame, checked: ``boxes`` [n, B] (B the geometry's width;
  an empty frame may be [0] or [0, B]), ``scores`` [n], ``classes`` [n] ints or None, all
  finite, and every size field (w, h, l) > 0. Returns float32 boxes / scores and int classes.

  Raises:
    InputError: naming the argument, its shape or the first bad row.
  """
  b_dim = geometry.box_dim
  scores = np.asarray(scores, np.float32)
  if scores.ndim != 1:
    raise InputError(f"scores: expected shape [n], got {list(scores.shape)}")
  n = len(scores)
  boxes = np.asarray(boxes, np.float32)
  if boxes.size == 0 and n == 0:
    boxes = boxes.reshape(0, b_dim)
  if boxes.ndim != 2 or boxes.shape[1] != b_dim:
    raise InputError(f"boxes: expected shape [n, {b_dim}] ({', '.join(geometry.user_fields)}"
                     f" per row), got {list(boxes.shape)}")
  if len(boxes) != n:
    raise InputError(f"boxes has {len(boxes)} rows but scores has {n} entries")
  if classes is not None:
    classes = np.asarray(classes)
    if classes.shape != (n,) or (n and not np.issubdtype(classes.dtype, np.integer)):
      raise InputError(f"classes: expected [n={n}] ints, got {list(classes.shape)} "
                       f"{classes.dtype}")
  if n and not (np.isfinite(boxes).all() and np.isfinite(scores).all()
                and (boxes[:, _size_columns(geometry.user_fields)] > 0).all()):
    bad = ~(np.isfinite(boxes).all(axis=1) & np.isfinite(scores))
    if bad.any():
      i = int(np.flatnonzero(bad)[0])
      raise InputError(f"detection {i}: box {np.round(boxes[i], 3).tolist()} / score "
                       f"{float(scores[i]):.4g} is not finite ({int(bad.sum())} such rows)")
    sizes = _size_columns(geometry.user_fields)
    bad = (boxes[:, sizes] <= 0).any(axis=1)
    if bad.any():
      i = int(np.flatnonzero(bad)[0])
      names = ", ".join(f for f in geometry.user_fields if f in ("w", "h", "l"))
      raise InputError(f"detection {i}: box {np.round(boxes[i], 3).tolist()} has a size "
                       f"({names}) <= 0 ({int(bad.sum())} such rows)")
  return boxes, scores, classes


def check_image(image, image_size) -> None:
  """``image`` is an [H, W, 3] uint8 BGR frame of the size given to :meth:`Tracker.init`."""
  shape = getattr(image, "shape", None)
  if (shape is None or len(shape) != 3 or shape[2] != 3
      or getattr(image, "dtype", None) != np.uint8):
    raise InputError(f"image: expected an [H, W, 3] uint8 BGR array, got "
                     f"{type(image).__name__} {list(shape) if shape is not None else ''} "
                     f"{getattr(image, 'dtype', '')}".rstrip())
  if image_size is not None and (shape[1], shape[0]) != tuple(image_size):
    raise InputError(f"image: {shape[1]}x{shape[0]} pixels, but the tracker was set up with "
                     f"init(image_size=({image_size[0]}, {image_size[1]}))")


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
  """The frame loop's own settings (``tracker.*``; Deep SORT's names where they exist):
  capacities, score thresholds, the lifecycle, class gating and the matching rule."""
  capacity: int = 64  # initial track slots; doubles when full
  min_det_bucket: int = 32  # initial detection rows per frame; doubles when a frame needs more
  det_score_threshold: float = 0.5  # detections below neither start tracks nor take part in
  # "high" stages (eq. 6's appearance parts still see them as occluders)
  low_score_threshold: float = 0.1  # stages with detections "low"/"all" match scores >= this
  n_init: int = 3  # matches before a tentative track is confirmed
  max_age: int = 30  # missed frames before a confirmed track is deleted (the cascade's depth)
  delete_tentative_on_miss: bool = True  # Deep SORT; False: SORT / AB3DMOT
  output_max_misses: int = 0  # also report confirmed tracks missed for up to this many frames
  # the score a track reports while missed: its last detection's score x this ** misses (0: the
  # score 0, below every detection; 1: the last score, as AB3DMOT reports; 3D sAMOTA sweeps it)
  coast_score_decay: float = 0.0
  # score-aware confirmation: a detection scoring at least this confirms its track at once (a
  # low one needs n_init hits); None: hits only (Deep SORT, AB3DMOT)
  confirm_score: float | None = None
  # AB3DMOT's start of a sequence: in its first n_init frames every live track is reported,
  # tentative ones too (its ``frame_count <= min_hits``)
  report_tentative_at_start: bool = False
  class_aware: bool = False  # detections match only tracks of their class (KITTI)
  # offline: after a whole sequence (Tracker.run), a track's gaps of at most this many frames
  # are filled by linear interpolation (tracking/interpolate.py); 0: off, the online output
  interpolate_max_gap: int = 0
  # "deepsort" or "max_matches": what the optimal matchers see in inadmissible cells
  # (tracking/association.py)
  matching: str = "deepsort"
  gating_constant: float = association.INFTY_COST  # K of eq. 5 (read by "max_matches" only)
  # the frame rate the frame counts above are meant for: a sequence at ``fps`` frames/s reads
  # max_age, output_max_misses and interpolate_max_gap as max(1, round(value * fps /
  # reference_fps)) (0 stays 0), i.e. the same time span (:func:`frame_ages`); n_init (hits) and
  # the stages' max_since_update (1: the previous frame) are not durations and stay as given.
  # None: the counts are frames whatever the rate (Deep SORT)
  reference_fps: float | None = None

  def __post_init__(self):
    def need(ok, key, valid):
      if not ok:
        raise ConfigError(f"tracker.{key} must be {valid}, got {getattr(self, key)!r}")

    need(self.matching in association.MATCHING_RULES, "matching",
         f"one of {association.MATCHING_RULES}")
    need(self.capacity >= 1, "capacity", ">= 1")
    need(self.min_det_bucket >= 1, "min_det_bucket", ">= 1")
    need(0.0 <= self.det_score_threshold <= 1.0, "det_score_threshold", "in [0, 1]")
    need(0.0 <= self.low_score_threshold <= 1.0, "low_score_threshold", "in [0, 1]")
    need(self.gating_constant > 1.0, "gating_constant", "> 1 (above every acceptance threshold)")
    need(self.n_init >= 1, "n_init", ">= 1")
    need(self.max_age >= 0, "max_age", ">= 0")
    need(self.output_max_misses >= 0, "output_max_misses", ">= 0")
    need(isinstance(self.interpolate_max_gap, int) and self.interpolate_max_gap >= 0,
         "interpolate_max_gap", "an int >= 0 (0: off)")
    need(0.0 <= self.coast_score_decay <= 1.0, "coast_score_decay", "in [0, 1]")
    need(self.confirm_score is None or (isinstance(self.confirm_score, (int, float))
                                        and 0.0 <= self.confirm_score <= 1.0),
         "confirm_score", "None or a score in [0, 1]")
    need(self.reference_fps is None or (isinstance(self.reference_fps, (int, float))
                                        and not isinstance(self.reference_fps, bool)
                                        and 0.0 < self.reference_fps < float("inf")),
         "reference_fps", "None (counts in frames) or a frame rate > 0")


class FrameAges(NamedTuple):
  """The frame counts of :class:`TrackerConfig` one sequence reads, resolved for its frame
  rate (:func:`frame_ages`); host ints, kept in the :class:`TrackerState`."""
  max_age: int
  output_max_misses: int
  interpolate_max_gap: int


def scale_frames(value: int, frame_rate: float, reference_fps: float) -> int:
  """``value`` frames of a ``reference_fps`` video as frames of a ``frame_rate`` one: the
  same duration, rounded half up, at least 1; 0 (off, or "at the first miss") stays 0."""
  if value == 0:
    return 0
  return max(1, math.floor(value * frame_rate / reference_fps + 0.5))


def frame_ages(cfg: TrackerConfig, frame_rate: float | None) -> FrameAges:
  """The lifecycle's frame counts for a sequence at ``frame_rate`` frames/s.

  Raises:
    InputError: ``tracker.reference_fps`` is set and no (valid) frame rate is given.
  """
  if frame_rate is not None and not (isinstance(frame_rate, (int, float, np.number))
                                     and 0.0 < float(frame_rate) < float("inf")):
    raise InputError(f"frame_rate: expected frames per second > 0, got {frame_rate!r}")
  if cfg.reference_fps is None:
    return FrameAges(cfg.max_age, cfg.output_max_misses, cfg.interpolate_max_gap)
  if frame_rate is None:
    raise InputError(f"tracker.reference_fps={cfg.reference_fps:g} gives tracker.max_age, "
                     f"output_max_misses and interpolate_max_gap in frames of a "
                     f"{cfg.reference_fps:g} fps video, so the tracker needs the sequence's "
                     f"frame rate: pass Tracker.init(..., frame_rate=FPS) (or run(..., "
                     f"frame_rate=FPS)); mot-jax track reads seqinfo.ini's frameRate")
  f, ref = float(frame_rate), float(cfg.reference_fps)
  return FrameAges(*(scale_frames(v, f, ref) for v in (cfg.max_age, cfg.output_max_misses,
                                                       cfg.interpolate_max_gap)))


def det_bucket(n: int, minimum: int) -> int:
  """Detection rows for n detections: a power of two >= max(n, minimum)."""
  return max(minimum, 1 << max(0, int(n - 1).bit_length()))


def _device_step(flat_params, slots: SlotState, assoc, dets, det_features, ctx, warp=None, *,
                 unravel, geometry: Geometry, model: MotionModel, extras: Mapping,
                 blocks: tuple, output: OutputBox, trace_counter: list):
  """Update with frame k-1's association, predict into k, pairwise blocks against k.

  Args:
    flat_params: the {"motion", "extras", "costs"} parameter pytrees raveled into one vector
      (``unravel`` gives them back).
    slots: the device state after frame k-1's prediction.
    assoc: [3, T] int32 packed :class:`Association` of frame k-1.
    dets: [D, B + 4] float32 packed :class:`Detections` of frame k.
    det_features: frame k's detection features {term: [D, ...]} or None.
    warp: [2, 3] the camera's motion from frame k-1 to k (camera-motion compensation), applied
      to every slot's motion state before the prediction; None (compiled out) without CMC.
    blocks: ((term name, CostTerm, gate?), ...): the pairwise blocks to compute, in order.
  Returns:
    (slots after predicting into frame k, the packed :class:`StepOutput`: (pairs, per_slot)
    float32 arrays as :class:`StepLayout` names them).
  """
  trace_counter[0] += 1  # runs once per trace, i.e. per compile (Tracker.compile_count)
  params = unravel(flat_params)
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
  if extras:
    occluded = slots.last_occlusion[idx]
    by_coasting = occluded
    if any(ex.coasting_occlude for ex in extras.values()):
      # Eq. 6's gamma also counts the predicted boxes (into frame k-1, still in slots.pred) of
      # the live tracks that took no detection in frame k-1: a detection that covers such a
      # track's box (e.g. two people the detector merged into one box) is partly someone else.
      by_coasting = jnp.maximum(occluded, geometry.occlusion_by(
          obs_box, slots.pred, jnp.broadcast_to(coasting[None, :], (len(coasting),) * 2)))
    ext = {}
    for name, ex in extras.items():
      feats = jax.tree.map(lambda f: f[idx], slots.last_features[name])
      obs = Observation(box=obs_box, score=obs_score, features=feats,
                        occlusion=by_coasting if ex.coasting_occlude else occluded)
      ext[name] = jax.vmap(ex.update, in_axes=(None, 0, 0, 0, 0))(
          params["extras"][name], slots.extras[name], obs, matched, birth)
  if warp is not None:  # into frame k's pixels (BoT-SORT's multi_gmc), births included
    motion = jax.vmap(model.warp, in_axes=(None, 0, None))(params["motion"], motion, warp)
  motion, pred, spread = jax.vmap(model.predict, in_axes=(None, 0, None))(params["motion"],
                                                                          motion, ctx)
  occlusion = None
  if extras:
    occlusion = jnp.zeros(d.scores.shape, jnp.float32)
    if geometry.occlusion is not None:
      occlusion = geometry.occlusion(d.boxes, d.present)
  new = slots.replace(motion=motion, pred=pred, extras=ext, last=dets,
                      last_features=det_features, last_occlusion=occlusion)
  pairs = []
  for name, term, gate in blocks:
    inputs = PairInputs(pred=pred, spread=spread, motion=motion, motion_params=params["motion"],
                        extras=ext[name] if name in extras else None, dets=d,
                        det_features=det_features[name] if name in extras else None, ctx=ctx)
    pairs.append((term.gate_fn if gate else term.fn)(params["costs"][name], inputs))
  report = None
  if output.width:  # what the host needs for the box a matched slot reports (Tracker._report)
    report = jax.vmap(output.report, in_axes=(None, 0, 0, 0, None))(params["motion"], motion,
                                                                    pred, spread, ctx)
  layout = StepLayout(b, dets.shape[0], len(blocks), output.width)
  return new, layout.pack(pred, pairs, report)


def _fetch(out) -> tuple[np.ndarray, ...]:
  """The frame's one explicit device-to-host copy (of the step's outputs). ``np.asarray``
  inside a scoped "allow" costs a few microseconds per array where ``jax.device_get`` costs
  ~15 on these CPUs (a frame's budget is a few hundred); every other transfer stays under the
  caller's transfer guard."""
  with jax.transfer_guard_device_to_host("allow"):
    return tuple(np.asarray(x) for x in out)


def _embed_fn(embed, trace_counter, params, aux, det_capacity: int):
  trace_counter[0] += 1  # once per trace (= compile) of the feature stage
  feats = embed(params, aux)
  pad = det_capacity - jax.tree.leaves(feats)[0].shape[0]
  return jax.tree.map(lambda f: jnp.pad(f, [(0, pad)] + [(0, 0)] * (f.ndim - 1)), feats)


def _new_feature_stage(embed):
  traces = [0]
  return jax.jit(functools.partial(_embed_fn, embed, traces), static_argnums=(2,)), traces


_shared_feature_stage = functools.lru_cache(maxsize=32)(_new_feature_stage)


def _feature_stage(embed):
  """The jitted feature stage of one embedding (``SlotExtras.embed``) and its trace counter,
  shared by every tracker whose ``embed`` compares equal (:class:`~mot_jax.contracts.
  Embedding`): a rebuilt tracker does not trace and compile its network again. An embedding
  that cannot be hashed (an Embedding with a mutable config) gets a stage of its own."""
  try:
    hash(embed)
  except TypeError:
    return _new_feature_stage(embed)
  return _shared_feature_stage(embed)


class Tracker:
  """Online multi-object tracker: one frame loop over a geometry, a motion model, cost terms
  (with their per-slot extras), an output box and a declared list of association stages.

  Online use (one frame at a time, your own detections)::

      tracker = mot_jax.make_tracker("kalman")
      state = tracker.init(image_size=(1920, 1080))
      for boxes_xywh, scores in detector(video):
        state, tracks = tracker.step(state, boxes_xywh, scores)

  Batch use: :meth:`run` over an iterable of :class:`Frame` (what ``mot-jax track`` calls).
  Both go through the same :meth:`step`. Build one with :func:`mot_jax.config.build_tracker`
  (or :func:`mot_jax.make_tracker`), which resolves the parts by name.

  Args:
    geometry: the box geometry.
    model: the motion model.
    output: the box a matched track reports.
    costs: every cost term the stages name, by name.
    stages: the association stages, in order (disabled ones are skipped).
    matchers: every matcher the stages name, by name.
    cfg: the loop's own settings.
    cmc_cfg: camera-motion compensation (:mod:`~mot_jax.tracking.cmc`; needs a model with a
      warp); kept as ``self.cmc``.
  """

  def __init__(self, geometry: Geometry, model: MotionModel, output: OutputBox,
               costs: Mapping[str, CostTerm], stages: tuple[Stage, ...],
               matchers: Mapping[str, Matcher], cfg: TrackerConfig = TrackerConfig(),
               cmc_cfg: cmc.CMCConfig = cmc.CMCConfig()):
    self.geometry, self.model, self.output, self.cfg = geometry, model, output, cfg
    self.cmc = cmc_cfg
    self._cmc = cmc.make_compensator(cmc_cfg, cfg.det_score_threshold)
    if self._cmc is not None and (model.warp is None or geometry.name != "box2d"):
      raise ConfigError(f"cmc.method={cmc_cfg.method!r} warps a 2D motion state, and the motion "
                        f"model {model.name!r} ({geometry.name}) has no warp")
    self.costs = dict(costs)
    self.stages = tuple(s for s in stages if s.enabled)
    self.extras = {n: t.extras for n, t in self.costs.items() if t.extras is not None}
    self.plan, blocks = compile_stages(self.stages, self.costs, matchers, cfg)
    self._matchers = dict(matchers)
    # The stage plan per max_age a sequence reads (tracker.reference_fps scales it per frame
    # rate; the cascade's depth follows it). Host-only: the jitted step does not read it.
    self._plans = {cfg.max_age: self.plan}
    self._params = {"motion": model.params,
                    "extras": {n: ex.params for n, ex in self.extras.items()},
                    "costs": {n: t.params for n, t in self.costs.items()}}
    # The step takes the parameters as one flat vector and unravels it inside (slices, free
    # under jit): every array passed to a jitted call costs dispatch time on these CPUs, and the
    # parameters are several arrays (the Kalman filter's scalars, the LSTM's weights).
    self.step_params, unravel = ravel_pytree(self._params)
    self._num_blocks = len(blocks)
    self._coasting = any(ex.coasting_occlude for ex in self.extras.values())
    if self._coasting and geometry.occlusion_by is None:
      raise ConfigError(f"occluders='detections+coasting' needs a geometry with an occluded "
                        f"fraction; {geometry.name} has none")
    self._dummy = np.asarray(geometry.dummy_box, np.float32)
    self._no_tracks = Tracks(ids=np.zeros(0, np.int64),
                             boxes=geometry.to_user(np.zeros((0, geometry.box_dim), np.float32)),
                             scores=np.zeros(0, np.float64), classes=np.zeros(0, np.int64))
    for a in self._no_tracks:  # shared by every skipped frame (Tracker.step)
      a.flags.writeable = False
    self._skip_idle = True  # False runs the device step on idle frames too (tests compare)
    self._pad_row = Detections.pad_row(self._dummy)
    self._traces = [0]
    # Built once; jax.jit caches one executable per (T, D).
    self._step = jax.jit(functools.partial(
        _device_step, unravel=unravel, geometry=geometry, model=model, extras=self.extras,
        blocks=blocks, output=output, trace_counter=self._traces), donate_argnums=(1,))
    self._embed_traces = 0  # traces of the shared feature stages that this tracker's calls made
    self._embed = {n: _feature_stage(ex.embed)
                   for n, ex in self.extras.items() if ex.embed is not None}

  @property
  def params(self) -> dict:
    """{"motion", "extras", "costs"}: the parts' parameters (fixed once the tracker is built)."""
    return self._params

  @property
  def needs_images(self) -> bool:
    """Whether :meth:`step` reads the frame's pixels (an appearance part)."""
    return any(ex.needs_image for ex in self.extras.values())

  @property
  def needs_occluders(self) -> bool:
    """Whether below-threshold detections are passed to the step (as occluders, eq. 6)."""
    return any(ex.needs_occluders for ex in self.extras.values())

  @property
  def min_score(self) -> float:
    """The lowest detection score the step sees (every score with occluders; else the lowest
    threshold a stage matches)."""
    if self.needs_occluders:
      return float("-inf")
    if self.plan.uses_low:
      return self.cfg.low_score_threshold
    return self.cfg.det_score_threshold

  # ------------------------------------------------------------------ device calls
  def _layout(self, det_capacity: int) -> StepLayout:
    return StepLayout(self.geometry.box_dim, det_capacity, self._num_blocks, self.output.width)

  @property
  def compile_count(self) -> int:
    """How many times the step has been traced (= compiled) so far: one per (T, D) seen."""
    return self._traces[0]

  @property
  def embed_compile_count(self) -> int:
    """Traces of the feature stage (appearance) that this tracker's frames caused: one per
    (crop bucket, D) first seen, 0 for those a tracker with the same embedding compiled
    before (the stage is shared, :func:`_feature_stage`)."""
    return self._embed_traces

  # ------------------------------------------------------------------ state
  def _plan_at(self, max_age: int):
    """The stage plan for a sequence whose lifecycle reads ``max_age`` (built once each)."""
    plan = self._plans.get(max_age)
    if plan is None:
      matchers = {n: m.with_max_age(max_age) if m.with_max_age is not None else m
                  for n, m in self._matchers.items()}
      plan = self._plans[max_age] = compile_stages(self.stages, self.costs, matchers,
                                                   self.cfg)[0]
    return plan

  def init(self, image_size=None, ctx=None, frame_rate: float | None = None) -> TrackerState:
    """A fresh state for one sequence.

    Args:
      image_size: (W, H) of the frames (2D models normalise by it).
      ctx: the motion model's per-sequence context instead, for geometries that need another.
      frame_rate: the sequence's frames per second; needed (and read) only when
        ``tracker.reference_fps`` is set, which then scales the lifecycle's frame counts
        (:func:`frame_ages`).

    Raises:
      InputError: ``tracker.reference_fps`` is set and ``frame_rate`` is not given.
    """
    ages = frame_ages(self.cfg, frame_rate)
    self._plan_at(ages.max_age)
    if ctx is None:
      if image_size is None:
        raise InputError("Tracker.init needs image_size=(W, H) (or ctx=...)")
      ctx = jnp.asarray(image_size, jnp.float32)
    cfg = self.cfg
    slots = empty_slots(self.model, self.extras, cfg.capacity, cfg.min_det_bucket, self._dummy,
                        ctx)
    # 2D: the frames' (W, H) on the host, read once here (ctx is that size, on the device), for
    # the check of the images that appearance terms read.
    size = None
    if self.geometry.name == "box2d" and np.shape(ctx) == (2,):
      size = tuple(int(v) for v in np.asarray(ctx))
    if self._cmc is not None and size is None:
      raise InputError("camera-motion compensation (cmc.*) needs Tracker.init(image_size=(W, H))")
    return TrackerState(slots=slots, table=lifecycle.TrackTable.empty(cfg.capacity),
                        pending=Association.none(cfg.capacity), ctx=ctx, image_size=size,
                        ages=ages)

  # ------------------------------------------------------------------ one frame
  def _detections(self, boxes, scores, classes, det_capacity):
    """Host: bands by score, convert to the internal layout, order (high, low, occluder-only
    rows), pad (the inputs checked by :func:`check_step_inputs`). Returns (packed, view,
    number of high rows, number of low rows)."""
    cfg = self.cfg
    n = len(scores)
    high = scores >= cfg.det_score_threshold
    m_high, m_low = n, 0
    if not high.all():  # high rows first, then the low band, then (appearance) occluder rows
      order = [np.flatnonzero(high)]
      m_high = len(order[0])
      rest = ~high
      if self.plan.uses_low:
        low = rest & (scores >= cfg.low_score_threshold)
        order.append(np.flatnonzero(low))
        m_low = len(order[1])
        rest &= ~low
      if self.needs_occluders:
        order.append(np.flatnonzero(rest))
      order = order[0] if len(order) == 1 else np.concatenate(order)
      boxes, scores, n = boxes[order], scores[order], len(order)
      classes = None if classes is None else classes[order]
    d = max(det_capacity, det_bucket(n, cfg.min_det_bucket))
    packed, dets = Detections.pack_host(self.geometry.to_internal(boxes), scores, classes,
                                        m_high + m_low, d, self._pad_row)
    return packed, dets, m_high, m_low

  def step(self, state: TrackerState, boxes, scores, classes=None, image=None,
           warp=None) -> tuple[TrackerState, Tracks]:
    """Tracks one frame.

    Args:
      state: from :meth:`init` or the previous call (consumed: use the returned one).
      boxes: [n, B] detections in the geometry's user layout (2D: x, y, w, h pixels).
      scores: [n] confidences; those below ``tracker.det_score_threshold`` start no tracks
        and are matched only by stages that take low-score detections.
      classes: [n] int class ids (class-aware association), or None.
      image: the frame ([H, W, 3] uint8 BGR, or a zero-argument callable returning it),
        needed only when a cost term reads pixels (appearance) or ``cmc.method="frames"``
        estimates the camera's motion from them.
      warp: with camera-motion compensation (``cmc.method`` not "none"), the camera's motion
        from the previous frame to this one as a [2, 3] pixel similarity, instead of the
        tracker's own estimate (e.g. from :func:`mot_jax.tracking.cmc.sequence_warps`).
    Returns:
      (the new state, this frame's reported :class:`Tracks`).
    """
    cfg = self.cfg
    slots, table, pending = state.slots, state.table, state.pending
    user_boxes, user_scores = boxes, scores  # as given: what camera-motion compensation reads
    boxes, scores, classes = check_step_inputs(self.geometry, boxes, scores, classes)
    if (self._skip_idle and self._cmc is None and warp is None and not table.alive.any()
        and not (scores >= cfg.det_score_threshold).any()):
      # Nothing to track and nothing to start a track: the step would only predict free slots
      # (a birth overwrites them) and report nothing, so it is skipped with the same result
      # (KITTI: a third of Cyclist's frames). The pending association of a frame that left no
      # live track holds no match and no birth, so it stays valid.
      return TrackerState(slots=slots, table=table, pending=pending, ctx=state.ctx,
                          next_id=state.next_id, frame=state.frame + 1,
                          image_size=state.image_size, cmc=state.cmc,
                          ages=state.ages), self._no_tracks
    packed, dets, m_high, m_low = self._detections(boxes, scores, classes, slots.det_capacity)
    d = len(dets.scores)
    if d > slots.det_capacity:
      slots = grow_dets(slots, self.extras, d, self._dummy)
    warp_in = None
    if self._cmc is not None or warp is not None:
      warp_in, image = self._camera_motion(state, user_boxes, user_scores, image, warp)
    feats = None
    if self.extras:
      feats = self._features(dets, image, d, state.image_size)
    slots, out = self._step(self.step_params, slots, pending.packed, packed, feats, state.ctx,
                            warp_in)
    out = self._layout(d).unpack(_fetch(out))

    table = lifecycle.tick(table)
    aware = cfg.class_aware
    ages = state.ages
    matches, unmatched = self._plans[ages.max_age].associate(
        out.blocks, table.alive, table.confirmed, table.time_since_update, m_high, m_low,
        table.cls if aware else None, dets.classes if aware else None)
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
                                    max_age=ages.max_age,
                                    output_max_misses=ages.output_max_misses,
                                    delete_tentative_on_miss=cfg.delete_tentative_on_miss,
                                    report_tentative=(cfg.report_tentative_at_start
                                                      and state.frame < cfg.n_init),
                                    matched_scores=dets.scores.take(matches[:, 1]),
                                    born_scores=dets.scores.take(unmatched),
                                    confirm_score=cfg.confirm_score)
    assoc = Association.build(cap, matches, born_slots, unmatched,
                              table.alive if self._coasting else None)
    tracks = self._report(out, emit, assoc, dets, table)
    memory = None
    if self._cmc is not None and warp is None:  # what the next frame's estimate reads
      memory = self._cmc.remember(user_boxes, user_scores, tracks.boxes, image)
    # Built directly: a dataclass replace costs more than the rest of this line.
    new_state = TrackerState(slots=slots, table=table, pending=assoc, ctx=state.ctx,
                             next_id=next_id, frame=state.frame + 1,
                             image_size=state.image_size, cmc=memory, ages=ages)
    return new_state, tracks

  def _report(self, out, emit, assoc, dets, table) -> Tracks:
    """This frame's tracks: the output box of matched slots, the detection of new ones, the
    prediction for coasting ones (``output_max_misses``)."""
    slots = np.flatnonzero(emit)
    di = assoc.packed[0].take(slots)
    coast = di < 0
    j = np.maximum(di, 0)
    box = dets.boxes.take(j, axis=0)  # matched and new slots: the detection (a fresh copy)
    score = dets.scores.take(j).astype(np.float64)
    if coast.any():  # confirmed tracks reported while missed (output_max_misses)
      box[coast] = out.pred[slots[coast]]
      c = slots[coast]
      score[coast] = table.score.take(c) * self.cfg.coast_score_decay ** (
          table.time_since_update.take(c))
    if out.report is not None:
      m = ~coast & (assoc.packed[1].take(slots) == 0)  # births report their detection
      if m.any():
        s = slots[m]
        pred = out.pred[s] if self.output.reads_prediction else None
        box[m] = self.output.host(out.report[s], pred, box[m])
    return Tracks(ids=table.track_id.take(slots), boxes=self.geometry.to_user(box), scores=score,
                  classes=table.cls.take(slots).astype(np.int64))

  def _camera_motion(self, state, boxes, scores, image, warp):
    """Host: this frame's warp (the given one, else the compensator's estimate from the memory
    the previous frame left) and the image, decoded when the estimate reads it."""
    if self._cmc is None:
      raise InputError("warp= is given but this tracker has no camera-motion compensation "
                       "(cmc.method='none'): set cmc.method to take it")
    if warp is not None:
      return cmc.as_warp(warp), image
    if self._cmc.needs_image:
      if callable(image):
        image = image()
      if image is None:
        raise InputError("cmc.method='frames' estimates the camera's motion from the frames: "
                         "pass image= to step() (an [H, W, 3] uint8 BGR frame) or warp=")
      check_image(image, state.image_size)
    return self._cmc.estimate(state.cmc, boxes, scores, image, state.image_size[0]), image

  def _features(self, dets, image, d, image_size):
    """Stage 1 of the appearance pipeline: per-detection features {term: [D, ...]}."""
    # Only matchable detections need features; occluder-only rows (eq. 6) get zeros.
    n = int(dets.valid.sum())
    needs = self.needs_images
    if needs and callable(image):
      image = image()
    if needs and image is None and n:
      names = ", ".join(n for n, ex in self.extras.items() if ex.needs_image)
      raise InputError(f"the {names} cost term reads the frame's pixels: pass image= to "
                       f"step() (an [H, W, 3] uint8 BGR frame)")
    if needs and n:
      check_image(image, image_size)
    feats = {}
    user_boxes = self.geometry.to_user(dets.boxes[:n])
    b = det_bucket(n, 1) if n else 1
    for name, ex in self.extras.items():
      if ex.embed is None:
        feats[name] = empty_features({name: ex}, d)[name]
        continue
      aux = ex.prepare(image, user_boxes) if ex.prepare else None
      aux = jax.tree.map(lambda x: np.concatenate(
          [x, np.zeros((b - len(x),) + x.shape[1:], x.dtype)]), aux)
      fn, traces = self._embed[name]
      before = traces[0]
      feats[name] = fn(ex.params, aux, d)
      self._embed_traces += traces[0] - before
    return feats

  # ------------------------------------------------------------------ whole sequences
  def run(self, frames: Iterable, image_size=None, ctx=None,
          frame_rate: float | None = None) -> Results:
    """Tracks a sequence frame by frame through :meth:`step`, then fills the tracks' gaps
    of at most ``tracker.interpolate_max_gap`` frames (offline; 0, the default: none; scaled
    to ``frame_rate`` with ``tracker.reference_fps``).

    Args:
      frames: iterable over frames 1..N of :class:`Frame` or (boxes [n, B], scores [n]) pairs
        (user layout); consumed lazily.
      image_size, ctx, frame_rate: as for :meth:`init`.
    Returns:
      :class:`Results`, frames counted from 1.
    """
    state = self.init(image_size, ctx, frame_rate)
    per_frame = []
    for k, f in enumerate(frames, start=1):
      f = f if isinstance(f, Frame) else Frame(*f)
      state, tracks = self.step(state, f.boxes, f.scores, f.classes, f.image, f.warp)
      if len(tracks.ids):
        per_frame.append((k, tracks))
    res = Results.concat(per_frame, self.geometry.box_dim)
    return interpolate.fill_results(res, state.ages.interpolate_max_gap)  # (offline; 0: as is)

  def warmup(self, image_size=None, ctx=None, det_capacity: int | None = None) -> None:
    """Compiles the step for a detection capacity (default: the initial one) at the initial
    slot capacity. Benchmarks call this first so that the frames per second they report
    measure tracking, not compilation; the results do not depend on it."""
    # Any frame rate: the frame counts it scales are host-side, the step never reads them.
    state = self.init(image_size, ctx, self.cfg.reference_fps)
    d = det_capacity or self.cfg.min_det_bucket
    slots = state.slots
    if d > slots.det_capacity:
      slots = grow_dets(slots, self.extras, d, self._dummy)
    dets = Detections.empty(d, self._dummy)
    _, out = self._step(self.step_params, slots, state.pending.packed, dets.pack(),
                        empty_features(self.extras, d), state.ctx,
                        None if self._cmc is None else cmc.IDENTITY)
    jax.block_until_ready(out)
