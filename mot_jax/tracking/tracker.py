"""The online tracker: one jitted step per frame around a thin NumPy/SciPy host loop.

Per frame k the host makes ONE jitted call, which
  1. applies frame k-1's association (motion update for matched slots, coasting for the rest,
     births in free slots, lifecycle: hits, confirmation, deletion), and reports frame k-1;
  2. predicts every slot into frame k and computes the [T, D] IoU of predictions against
     frame k's detections (padded to a bucketed D);
then ONE ``device_get`` brings the packed result to the host, where the Hungarian matching
cascade runs. Fusing the update of k-1 with the prediction of k halves the dispatches per frame
(see DESIGN.md, "Measuring"). Shapes depend only on (capacity, D bucket), so nothing recompiles
in steady state.

Host to device, the two packed NumPy inputs go straight into the jitted call: jit's argument
path is about 70 us per frame cheaper on these CPUs than a separate ``jax.device_put``. Device
to host, the loop reads only the packed result, through one explicit ``jax.device_get``
(tests/test_tracker.py proves it under ``jax.transfer_guard_device_to_host("disallow")``).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax import boxes as bx
from mot_jax.motion.base import MotionModel, update_or_init
from mot_jax.tracking import association
from mot_jax.tracking.state import TrackerState, empty_state, grow

# Columns of the packed per-slot block returned with the cost matrix.
_BOX, _EMIT, _ID, _SCORE, _ALIVE, _CONF, _TSU = slice(0, 4), 4, 5, 6, 7, 8, 9
_NCOLS = 10


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
  """Association and lifecycle settings (Deep SORT's names where they exist)."""
  capacity: int = 64  # initial track slots; doubles when full (MOT17 peaks at 43 live)
  min_det_bucket: int = 32  # detections are padded to the next power of two >= this
  det_score_threshold: float = 0.5  # detections below are dropped before association
  iou_gate: float = 0.7  # T of eq. 5: a pair is admissible iff IoU distance < T
  gating_constant: float = association.INFTY_COST  # K of eq. 5
  n_init: int = 3  # matches before a tentative track is confirmed
  max_age: int = 30  # missed frames before a confirmed track is deleted
  cascade: bool = True  # Deep SORT matching cascade (recent tracks choose first)
  # "filtered" (the motion model's posterior), "detection", or "fused" (prediction and
  # detection weighted by the prediction's spread and det_noise)
  output_box: str = "filtered"
  det_noise: float = 0.05  # detection box sigma as a fraction of its height ("fused")
  output_max_misses: int = 0  # also report confirmed tracks missed for up to this many frames
  gate_spread_scale: float = 0.0  # k > 0: gate on IoU with the prediction grown by k sigma

  def __post_init__(self):
    if self.output_box not in ("filtered", "detection", "fused"):
      raise ValueError(f"tracker.output_box must be 'filtered', 'detection' or 'fused', "
                       f"got {self.output_box!r}")
    if self.capacity < 1 or self.min_det_bucket < 1:
      raise ValueError("tracker.capacity and tracker.min_det_bucket must be >= 1")


def det_bucket(n: int, minimum: int) -> int:
  """The padded detection count for n detections: a power of two >= max(n, minimum)."""
  return max(minimum, 1 << max(0, int(n - 1).bit_length()))


def _step(params, state: TrackerState, slot_in, det_in, image_size, *, model: MotionModel,
          cfg: TrackerConfig):
  """Update with frame k-1's association, report k-1, predict into k, cost against k.

  Args:
    slot_in: [T, 8] per slot: observed box (cx, cy, w, h), score, matched, birth, new id.
    det_in: [D, 5] frame k's detections (cx, cy, w, h) and valid flag, zero-padded.
  Returns:
    (state, packed [T, 10 + D] or [T, 10 + 2D]): per slot the reported box of frame k-1, emit
    flag, id, score, then alive, confirmed and time_since_update after predicting into k, then
    IoU with frame k's detections (and, with gate_spread_scale > 0, the gating IoU). Inputs
    and outputs are packed so a frame costs one transfer each way.
  """
  obs_box, obs_score = slot_in[:, :4], slot_in[:, 4]
  matched, birth = slot_in[:, 5] > 0, slot_in[:, 6] > 0
  birth_ids = slot_in[:, 7].astype(jnp.int32)
  next_boxes, next_valid = det_in[:, :4], det_in[:, 4] > 0
  obs_box = jnp.where((matched | birth)[:, None], obs_box, state.pred)
  step_fn = jax.vmap(update_or_init(model), in_axes=(None, 0, 0, 0, 0, 0, None))
  motion = step_fn(params, state.motion, obs_box, obs_score, matched, birth, image_size)
  alive = state.alive | birth
  hits = jnp.where(birth, 1, state.hits + matched.astype(jnp.int32))
  tsu = jnp.where(birth | matched, 0, state.time_since_update)
  confirmed = alive & (state.confirmed | (hits >= cfg.n_init))
  if cfg.output_box == "filtered" and model.output is not None:
    post = jax.vmap(model.output, in_axes=(None, 0))(params, motion)
  elif cfg.output_box == "fused":
    # Precision-weighted mean of the motion model's prediction (sigma = its spread) and the
    # detection (sigma = det_noise * height): a posterior for models without a filter.
    w_pred = 1.0 / (jnp.square(state.spread) + 1e-6)
    w_det = 1.0 / jnp.square(cfg.det_noise * obs_box[:, 3:4])
    fused = (w_pred * state.pred + w_det * obs_box) / (w_pred + w_det)
    post = jnp.where(birth[:, None], obs_box, fused)
  else:
    post = obs_box
  box = jnp.where((matched | birth)[:, None], post, state.pred)
  score = jnp.where(matched | birth, obs_score, 0.0)
  track_id = jnp.where(birth, birth_ids, state.track_id)
  emit = alive & confirmed & (tsu <= cfg.output_max_misses)
  # Deep SORT's mark_missed: tentative tracks die on their first miss, confirmed ones after
  # max_age consecutive misses.
  missed = alive & ~matched & ~birth
  dead = (missed & ~confirmed) | (tsu > cfg.max_age)
  alive = alive & ~dead
  report = jnp.concatenate([box, emit[:, None], track_id[:, None], score[:, None]], axis=1)

  motion, pred, spread = jax.vmap(model.predict, in_axes=(None, 0, None))(params, motion,
                                                                          image_size)
  alive_i = alive.astype(jnp.int32)
  state = TrackerState(motion=motion, pred=pred, spread=spread, alive=alive,
                       confirmed=confirmed & alive, hits=hits, time_since_update=tsu + alive_i,
                       age=state.age * alive_i + alive_i,
                       track_id=jnp.where(alive, track_id, TrackerState.EMPTY))
  pair_ok = alive[:, None] & next_valid[None, :]
  mats = [jnp.where(pair_ok, bx.iou_matrix(pred, next_boxes), 0.0)]
  if cfg.gate_spread_scale > 0:
    # The predictive spread widens the gate ("a possible region of object presence"): gate on
    # the best IoU of the detection with the prediction moved by up to k sigma of its centre;
    # the matching cost stays the plain IoU distance.
    reach = cfg.gate_spread_scale * spread[:, :2]
    mats.append(jnp.where(pair_ok, bx.iou_within_reach(pred, next_boxes, reach), 0.0))
  info = jnp.concatenate([report, state.alive[:, None], state.confirmed[:, None],
                          state.time_since_update[:, None]], axis=1).astype(jnp.float32)
  return state, jnp.concatenate([info] + mats, axis=1)


class Tracker:
  """Online multi-object tracker over one sequence at a time.

  Usage: ``tracker.run(frames)`` where ``frames`` is a list of (boxes_xywh [n, 4], scores [n])
  per frame, frame 1 first. Returns result rows (frame, id, x, y, w, h, score).
  """

  def __init__(self, model: MotionModel, cfg: TrackerConfig = TrackerConfig()):
    self.model = model
    self.cfg = cfg
    # Built once; jax.jit caches one executable per (capacity, detection bucket).
    self._step = jax.jit(functools.partial(_step, model=model, cfg=cfg), donate_argnums=(1,))

  def warmup(self, frames, image_size) -> None:
    """Compiles the step for every detection bucket these frames need (at the initial capacity).

    Benchmarks call this first so that the frames per second they report measure tracking,
    not compilation; the results do not depend on it.
    """
    cfg = self.cfg
    size = jnp.asarray(image_size, jnp.float32)
    state = empty_state(self.model, cfg.capacity, size)
    buckets = {det_bucket(int(np.sum(np.asarray(s) >= cfg.det_score_threshold)),
                          cfg.min_det_bucket) for _, s in frames}
    buckets.add(cfg.min_det_bucket)
    for d in sorted(buckets):
      state, packed = self._step(self.model.params, state,
                                 np.zeros((cfg.capacity, 8), np.float32),
                                 np.zeros((d, 5), np.float32), size)
    jax.block_until_ready(packed)

  def run(self, frames, image_size) -> np.ndarray:
    """Tracks a whole sequence.

    Args:
      frames: list over frames 1..N of (boxes [n, 4] top-left x, y, w, h pixels, scores [n]).
      image_size: (W, H) of the sequence.
    Returns:
      [R, 7] float64 rows: frame, id, x, y, w, h, score (MOTChallenge order, frame from 1).
    """
    cfg = self.cfg
    size = jnp.asarray(image_size, jnp.float32)
    cap = cfg.capacity
    state = empty_state(self.model, cap, size)
    slot_in = np.zeros((cap, 8), np.float32)
    next_id = 1
    reports = []
    inputs = self._prepare(frames)
    for k, (det_in, s) in enumerate(inputs):
      state, packed = self._step(self.model.params, state, slot_in, det_in, size)
      packed = jax.device_get(packed)
      if k > 0:
        reports.append((k, packed[packed[:, _EMIT] > 0, :_ALIVE]))
      if k == len(frames):
        break
      n = len(s)
      alive = packed[:, _ALIVE] > 0
      d = len(det_in)
      gate_iou = packed[:, _NCOLS + d:] if cfg.gate_spread_scale > 0 else None
      matches, unmatched = association.associate(
          packed[:, _NCOLS:_NCOLS + d], alive, packed[:, _CONF] > 0,
          packed[:, _TSU].astype(np.int64), n, iou_gate=cfg.iou_gate, cascade=cfg.cascade,
          max_age=cfg.max_age, gating_constant=cfg.gating_constant, gate_iou=gate_iou)
      free = np.flatnonzero(~alive)
      if len(unmatched) > len(free):  # grow by doubling; never drop a track
        new_cap = cap
        while new_cap - cap + len(free) < len(unmatched):
          new_cap *= 2
        state = grow(state, self.model, new_cap, size)
        free = np.concatenate([free, np.arange(cap, new_cap)])
        cap = new_cap
      slot_in = np.zeros((cap, 8), np.float32)
      slots, di = matches[:, 0], matches[:, 1]
      slot_in[slots, :4], slot_in[slots, 4], slot_in[slots, 5] = det_in[di, :4], s[di], 1.0
      new = free[:len(unmatched)]
      slot_in[new, :4], slot_in[new, 4], slot_in[new, 6] = det_in[unmatched, :4], s[unmatched], 1.0
      slot_in[new, 7] = np.arange(next_id, next_id + len(unmatched))
      next_id += len(unmatched)
    return _rows(reports)

  def _prepare(self, frames):
    """Per frame: (det_in [D, 5] padded cx, cy, w, h, valid; scores [n]) after the score
    threshold, plus one empty frame at the end whose call reports the last real frame."""
    cfg = self.cfg
    out = []
    for b, s in list(frames) + [(np.zeros((0, 4)), np.zeros((0,)))]:
      keep = np.asarray(s) >= cfg.det_score_threshold
      b = np.asarray(b, np.float32)[keep]
      n = len(b)
      det_in = np.zeros((det_bucket(n, cfg.min_det_bucket), 5), np.float32)
      det_in[:n, :2] = b[:, :2] + b[:, 2:] / 2
      det_in[:n, 2:4] = b[:, 2:]
      det_in[:n, 4] = 1.0
      out.append((det_in, np.asarray(s, np.float32)[keep]))
    return out


def _rows(reports) -> np.ndarray:
  """(frame, packed report rows) pairs -> [R, 7] frame, id, x, y, w, h, score."""
  if not reports:
    return np.zeros((0, 7))
  frame = np.concatenate([np.full(len(r), k) for k, r in reports])
  rep = np.concatenate([r for _, r in reports]).astype(np.float64)
  return np.column_stack([frame, rep[:, _ID], bx.cxcywh_to_xywh(rep[:, _BOX]), rep[:, _SCORE]])
