"""The paper's LSTM anchor motion model (Sec. III-A, eq. 1-3) and its tracker-facing functions.

Per step the model reads one track's latest observation as a normalised delta and predicts the
next frame's delta as a classification over P anchors plus a regression offset, separately for
each of the four box parameters:

* **Input** x_t: (d cx / W, d cy / H, d w / W, d h / H) * ``target_scale`` of the observed box
  against the track's last box, the detection confidence, a missed-frame flag, and optionally
  the normalised box size (w / W, h / H) and position (cx / W, cy / H). Box parameters are
  ordered (cx, cy, w, h) everywhere (the paper writes (x, y, h, w)).
* **LSTM** (``flax.linen.OptimizedLSTMCell``) -> temporally aware feature F.
* **Four separate dense heads** (one per box parameter) -> P anchor logits and P offsets:
  ``C_out``, ``R_out`` of shape (P, 4).
* **Prediction** = anchor[argmax C] + R[argmax C] (the paper), or the mixture mean; the
  **predictive mean** sum_p softmax(C)_p (a_p + R_p) and **spread**
  sqrt(sum_p softmax(C)_p (a_p + R_p - mean)^2 + floor) give the "possible region of object
  presence" that widens the tracker's gate.

Scaling. Deltas normalised by the image size are ~1e-3 (MOT17 pedestrians: std 0.2-0.3 % of the
image per frame; KITTI: ~1 %). Targets and delta inputs are multiplied by
``LSTMConfig.target_scale`` (default 100: units of percent of the image), so that anchors and
the Huber delta are O(1). The paper's literal setting is ``target_scale=1`` with anchors
{0, 0.1, 0.5, 0.8}: then every delta falls in the 0 bin and the model is plain regression
(see ``experiments/ablate_2d.py``).

Loss (eq. 1-3): lambda_C * CE(C, true bin) + lambda_R * sum_p mask_p * Huber(R_p, y - a_p), with
the true bin = the anchor closest to the target y and the mask the one-hot of argmax(C_pred)
(``reg_mask="pred"``, eq. 2 as written) or of the true bin (``"true"``).

Coasting fallback (``coast_mode``, off by default; issue 10): after ``coast_after`` missed frames
in a row a track continues at its last LSTM-predicted box delta ("velocity"), stays put
("freeze"), or follows a constant-velocity Kalman filter (Deep SORT's, :mod:`mot_jax.motion.kalman`
with its default noise) that runs beside the LSTM on the same observations ("kalman": its
velocity is smoothed over the track's whole history, the LSTM's is one step's) instead of
following the LSTM's own rollout.

Filtered observations (``observe="filtered"``, off by default; issue 10): a matched frame feeds
the LSTM the posterior of that same filter instead of the raw detection. Training's rollout runs
the filter too (on the jittered ground truth), so the model learns the motion of filtered boxes.
A model with the filter reports its posterior as the tracker's "filtered" output box. The
committed weights use both (``mot_jax/weights/lstm_2d.json``).

Tracker contract (:mod:`mot_jax.motion.base`): :func:`init`, :func:`predict` and
:func:`update` work on ONE track and are jit/vmap-able; training (:func:`rollout`) scans the very
same :func:`update`, which calls the one cell function :func:`cell_step`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
from pathlib import Path
from typing import Any

import flax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from mot_jax import config_utils, registry, weights_io
from mot_jax.contracts import MotionModel
from mot_jax.motion import kalman
from mot_jax.errors import InputError

PARAM_NAMES = ("cx", "cy", "w", "h")
FEATURES = ("delta", "conf", "missed", "size", "position")
COAST_MODES = ("model", "velocity", "freeze", "kalman")
DELTA_NORMS = ("image", "box")
OBSERVATIONS = ("detection", "filtered")
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "lstm_2d.msgpack"
# The filter of coast_mode "kalman" / observe "filtered": Deep SORT's noise (KalmanConfig's
# defaults) as NumPy constants (no JAX arrays at import: the CPU dispatch mode is set later),
# used where the packed weights carry no "kalman" entry (training's rollout); the tracker's model
# carries the config's ``kalman.*`` settings there (:func:`make_lstm_motion_model`).
_KALMAN = {k: np.float32(v) for k, v in dataclasses.asdict(kalman.KalmanConfig()).items()}


def _kf(weights) -> dict:
  """The filter's noise parameters: the packed weights' ``kalman`` entry, or the defaults."""
  return weights.get("kalman", _KALMAN)


@dataclasses.dataclass(frozen=True)
class LSTMConfig:
  """Architecture, anchors and output scaling of the 2D LSTM motion model."""
  hidden_size: int = 64
  head_hidden: int = 32  # width of each head's hidden layer; 0 = one Dense per head
  # Anchors in scaled units (target_scale * normalised delta), shared by the 4 parameters.
  anchors: tuple[float, ...] = (0.0, 0.1, 0.5, 0.8)
  # "fixed": use `anchors`; "quantile" / "kmeans": num_anchors data-driven anchors per
  # parameter, resolved from the training targets by `resolve_anchors` into anchor_table.
  anchor_mode: str = "fixed"
  num_anchors: int = 7
  anchor_table: tuple[tuple[float, ...], ...] = ()  # resolved [P][4]; () = `anchors` for all
  target_scale: float = 1.0
  features: tuple[str, ...] = ("delta", "conf", "missed", "size")
  point_estimate: str = "argmax"  # "argmax" (the paper) or "mean" (mixture mean)
  spread_floor: float = 1e-4  # added to the variance, scaled units squared
  input_clip: float = 25.0  # |scaled delta input| clip: a bad match must not blow up the carry
  # Coasting fallback (off by default). "model": every missed frame's box is the LSTM's
  # prediction (the paper; training sees the same). "velocity": frames 1..coast_after of a run
  # of missed frames are the LSTM's, later ones repeat the box delta of frame coast_after
  # (constant velocity); "freeze": later ones keep frame coast_after's box; "kalman": later
  # ones are the prediction of a Kalman filter updated on every matched box. The cell still
  # steps on every missed frame (missed flag set), so the carry is the one training produces.
  coast_mode: str = "model"
  coast_after: int = 1
  # What a delta is normalised by (inputs, targets, anchors): "image": (W, H, W, H), the paper;
  # "box": (w, h, w, h) of the box the delta starts from (scale-free: a pedestrian's motion in
  # pixels grows with its apparent size, and small, slow, distant objects in a 1920-px frame
  # move ~0.05 % of the image per frame, below the image-unit model's precision).
  delta_norm: str = "image"
  # What a matched frame feeds the LSTM (its delta input and the box the next delta starts
  # from): "detection", the matched box (the paper), or "filtered", the posterior of a Kalman
  # filter (Deep SORT's, default noise) updated on the matched boxes, which smooths detection
  # jitter that training's jitter does not reach. Training's rollout runs the same filter.
  observe: str = "detection"

  def __post_init__(self):
    bad = set(self.features) - set(FEATURES)
    if bad or "delta" not in self.features:
      raise InputError(f"features must include 'delta' and come from {FEATURES}, got "
                       f"{self.features}")
    if self.anchor_mode not in ("fixed", "quantile", "kmeans"):
      raise InputError(f"anchor_mode must be 'fixed', 'quantile' or 'kmeans', got "
                       f"{self.anchor_mode!r}")
    if self.point_estimate not in ("argmax", "mean"):
      raise InputError(f"point_estimate must be 'argmax' or 'mean', got "
                       f"{self.point_estimate!r}")
    if self.anchor_table and any(len(r) != 4 for r in self.anchor_table):
      raise InputError("anchor_table must be [P][4]")
    if self.coast_mode not in COAST_MODES:
      raise InputError(f"model.coast_mode must be one of {COAST_MODES}, got "
                       f"{self.coast_mode!r}")
    if self.delta_norm not in DELTA_NORMS:
      raise InputError(f"model.delta_norm must be one of {DELTA_NORMS}, got "
                       f"{self.delta_norm!r}")
    if self.observe not in OBSERVATIONS:
      raise InputError(f"model.observe must be one of {OBSERVATIONS}, got {self.observe!r}")
    if self.coast_after < 1:
      raise InputError(f"model.coast_after must be >= 1 (missed frames predicted by the LSTM "
                       f"before the fallback), got {self.coast_after!r}")

  @property
  def uses_filter(self) -> bool:
    """Whether a track carries a Kalman filter (``MotionState.kf``)."""
    return self.coast_mode == "kalman" or self.observe == "filtered"

  @property
  def num_bins(self) -> int:
    return len(self.anchor_table) if self.anchor_table else len(self.anchors)

  def anchor_array(self) -> np.ndarray:
    """Anchors [P, 4] (scaled units), one column per box parameter."""
    if self.anchor_table:
      return np.asarray(self.anchor_table, np.float32)
    if self.anchor_mode != "fixed":
      raise InputError(f"anchor_mode={self.anchor_mode!r} needs resolve_anchors(config, "
                       "deltas) first")
    return np.tile(np.asarray(self.anchors, np.float32)[:, None], (1, 4))

  @property
  def input_size(self) -> int:
    sizes = {"delta": 4, "conf": 1, "missed": 1, "size": 2, "position": 2}
    return sum(sizes[f] for f in self.features)


@dataclasses.dataclass(frozen=True)
class LossConfig:
  """Eq. 3 weights and eq. 2's Huber delta (scaled units) and mask."""
  lambda_c: float = 1.0
  lambda_r: float = 1.0
  huber_delta: float = 1.0
  reg_mask: str = "pred"  # "pred": one-hot of argmax(C_pred) (eq. 2); "true": the true bin

  def __post_init__(self):
    if self.reg_mask not in ("pred", "true"):
      raise InputError(f"reg_mask must be 'pred' or 'true', got {self.reg_mask!r}")


def with_explicit_anchors(overrides: list[str]) -> list[str]:
  """Command-line overrides where ``model.anchors=[...]`` also means ``anchor_mode='fixed'``.

  A user who types ``--set model.anchors=[-0.1,0,0.1]`` wants those anchors; under the default
  data-driven anchor mode they would otherwise be silently unused. An explicit
  ``model.anchor_mode`` override is left alone.
  """
  keys = {o.partition("=")[0].strip() for o in overrides}
  if "model.anchors" in keys and "model.anchor_mode" not in keys:
    logging.getLogger(__name__).warning("model.anchors given: using them (anchor_mode 'fixed')")
    return list(overrides) + ["model.anchor_mode='fixed'"]
  return list(overrides)


def resolve_anchors(config: LSTMConfig, deltas: np.ndarray) -> LSTMConfig:
  """Fills ``anchor_table`` for the data-driven anchor modes (no-op for "fixed").

  * "quantile": per-parameter quantiles (i + 0.5) / P of the scaled training deltas. Real
    deltas pile up at exactly 0 (static objects, whole-pixel gt), so several quantiles can
    coincide; they are nudged apart by 1e-4 to keep the nearest-anchor bin well defined.
  * "kmeans": per-parameter 1-D k-means (Lloyd, initialised at those quantiles), i.e. the
    anchors that minimise the squared distance of a target to its bin's anchor (YOLO's
    anchor recipe in one dimension); they spread into the tails instead of piling up at 0.

  Args:
    config: model config.
    deltas: [M, 4] normalised training deltas (see ``tracklets.true_deltas``), ideally drawn
      with the training sampler's source weights.

  Returns:
    the config with anchor_table [P][4] (scaled units, rounded to 1e-5, sorted per parameter).
  """
  if config.anchor_mode == "fixed":
    return config
  x = np.asarray(deltas, np.float64) * config.target_scale
  p = config.num_anchors
  table = np.quantile(x, (np.arange(p) + 0.5) / p, axis=0)
  table = table + np.arange(p)[:, None] * 1e-4
  if config.anchor_mode == "kmeans":
    for j in range(4):
      c = table[:, j].copy()
      # In 1-D each centre's points are the sorted values between the midpoints to its
      # neighbours (a value on a midpoint goes to the lower centre), so an iteration is P
      # binary searches and prefix sums instead of an [M, P] distance matrix.
      xs = np.sort(x[:, j])
      prefix = np.concatenate([[0.0], np.cumsum(xs)])
      for _ in range(100):
        order = np.argsort(c, kind="stable")
        cs = c[order]
        mids = cs[:-1] + (cs[1:] - cs[:-1]) / 2
        ends = np.concatenate([[0], np.searchsorted(xs, mids, side="right"), [len(xs)]])
        counts = np.zeros(p, np.int64)
        sums = np.zeros(p)
        counts[order] = np.diff(ends)
        sums[order] = prefix[ends[1:]] - prefix[ends[:-1]]
        new = np.where(counts > 0, sums / np.maximum(counts, 1), c)
        if np.allclose(new, c):
          break
        c = new
      table[:, j] = np.sort(c)
  return dataclasses.replace(config, anchor_table=tuple(tuple(round(float(v), 5) for v in row)
                                                        for row in table))


class AnchorLSTM(nn.Module):
  """One LSTM step for one track (or any leading batch shape).

  Maps (carry, x [..., F]) to (carry, logits [..., P, 4], reg [..., P, 4]).
  """
  hidden_size: int
  head_hidden: int
  num_bins: int

  @nn.compact
  def __call__(self, carry, x):
    carry, feat = nn.OptimizedLSTMCell(self.hidden_size, name="lstm")(carry, x)
    logits, reg = [], []
    for name in PARAM_NAMES:  # four separate dense heads (Sec. III-A)
      h = feat
      if self.head_hidden:
        h = nn.relu(nn.Dense(self.head_hidden, name=f"head_{name}_hidden")(h))
      out = nn.Dense(2 * self.num_bins, name=f"head_{name}")(h)
      logits.append(out[..., :self.num_bins])
      reg.append(out[..., self.num_bins:])
    return carry, jnp.stack(logits, axis=-1), jnp.stack(reg, axis=-1)


def _module(config: LSTMConfig) -> AnchorLSTM:
  return AnchorLSTM(config.hidden_size, config.head_hidden, config.num_bins)


@flax.struct.dataclass
class MotionState:
  """Per-track LSTM motion state (add a leading [T] axis for T tracker slots)."""
  carry: tuple[jax.Array, jax.Array]  # LSTM (c, h), each [hidden]
  last_box: jax.Array  # [4] cx, cy, w, h pixels: last observation, or prediction when coasting
  logits: jax.Array  # [P, 4] pending anchor logits for the next frame
  reg: jax.Array  # [P, 4] pending regression offsets for the next frame
  # The optional fields are packed few and wide: every array of the slot state crosses the
  # tracker's jitted call each frame, and each costs dispatch time there.
  # Only with coast_mode "velocity" / "freeze" (else None: no leaves): [5] = [:4] the box delta
  # (pixels) of the last LSTM-predicted missed frame, [4] the consecutive missed frames so far.
  hold: jax.Array | None = None
  # Only with LSTMConfig.uses_filter (coast_mode "kalman" or observe "filtered"): [6, 4] = rows
  # 0-4 the Kalman filter's state (mot_jax.motion.kalman) predicted into the next frame, the
  # prior the next update corrects (one filter predict per frame, at the end of update); row 5,
  # column 0 the consecutive missed frames (with coast_mode "kalman"; else 0).
  kf: jax.Array | None = None

  @property
  def misses(self) -> jax.Array | None:
    """[...] consecutive missed frames so far (float32), or None in coast_mode "model"."""
    if self.kf is not None:
      return self.kf[..., 5, 0]
    return None if self.hold is None else self.hold[..., 4]


def init_params(config: LSTMConfig, key: jax.Array) -> Any:
  """Random parameters of the model described by ``config``."""
  carry = zero_carry(config)
  return _module(config).init(key, carry, jnp.zeros((config.input_size,)))["params"]


def zero_carry(config: LSTMConfig) -> tuple[jax.Array, jax.Array]:
  z = jnp.zeros((config.hidden_size,), jnp.float32)
  return (z, z)


def cell_step(config: LSTMConfig, params, carry, x):
  """THE recurrent step, shared by the tracker (init/update) and training (rollout).

  Args:
    config: model config.
    params: Flax params pytree.
    carry: LSTM (c, h), each [hidden] (or [..., hidden]).
    x: [input_size] (or [..., input_size]) features, see :func:`features`.

  Returns:
    (carry, logits [P, 4], reg [P, 4]).

  This is :class:`AnchorLSTM` (which creates the parameters) evaluated on its weights packed by
  :func:`pack_params` (same numbers, tested against ``AnchorLSTM.apply``).
  """
  return packed_cell_step(config, pack_params(config, params), carry, x)


def pack_params(config: LSTMConfig, params) -> dict[str, jax.Array]:
  """AnchorLSTM's weights concatenated for :func:`packed_cell_step` (six arrays).

  gates [F + H, 4H] and gates_b [4H] (order i, f, g, o); hidden [H, 4 * head_hidden] and
  hidden_b (the four heads' hidden layers side by side); out [4, in, 2P] and out_b [4, 2P]
  (each head's own output layer). The heads stay separate: each keeps its own weights.
  """
  lp = params["lstm"]
  packed = {
      "gates": jnp.concatenate([jnp.concatenate([lp[f"i{g}"]["kernel"], lp[f"h{g}"]["kernel"]],
                                                axis=0) for g in _GATES], axis=1),
      "gates_b": jnp.concatenate([lp[f"h{g}"]["bias"] for g in _GATES]),
      "out": jnp.stack([params[f"head_{n}"]["kernel"] for n in PARAM_NAMES]),
      "out_b": jnp.stack([params[f"head_{n}"]["bias"] for n in PARAM_NAMES]),
  }
  if config.head_hidden:
    packed["hidden"] = jnp.concatenate([params[f"head_{n}_hidden"]["kernel"]
                                        for n in PARAM_NAMES], axis=1)
    packed["hidden_b"] = jnp.concatenate([params[f"head_{n}_hidden"]["bias"]
                                          for n in PARAM_NAMES])
  return packed


def packed_cell_step(config: LSTMConfig, packed, carry, x):
  """:func:`cell_step` on weights from :func:`pack_params`.

  One matmul for the four gates, one for the four heads' hidden layers and one batched matmul
  for their outputs, instead of Flax's twelve small ones; the tracker packs the weights once,
  so its jitted step also takes six weight buffers instead of twenty-four. On these CPUs a
  frame's cost is mostly the count of small kernels and buffers, not their FLOPs.
  """
  c, h = carry
  z = jnp.concatenate([x, h], axis=-1) @ packed["gates"] + packed["gates_b"]
  i, f, g, o = jnp.split(z, 4, axis=-1)
  c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
  h = jax.nn.sigmoid(o) * jnp.tanh(c)
  heads = len(PARAM_NAMES)
  if config.head_hidden:
    hid = jax.nn.relu(h @ packed["hidden"] + packed["hidden_b"])  # [..., 4 * head_hidden]
    feat = hid.reshape(hid.shape[:-1] + (heads, config.head_hidden))
  else:
    feat = jnp.broadcast_to(h[..., None, :], h.shape[:-1] + (heads, h.shape[-1]))
  out = jnp.einsum("...ki,kio->...ko", feat, packed["out"]) + packed["out_b"]  # [..., 4, 2P]
  p = config.num_bins
  logits = jnp.swapaxes(out[..., :p], -1, -2)  # [..., P, 4]
  reg = jnp.swapaxes(out[..., p:], -1, -2)
  return (c, h), logits, reg


_GATES = ("i", "f", "g", "o")


def delta_unit(config: LSTMConfig, last_box, image_size):
  """Pixels per normalised delta unit [..., 4] (before ``target_scale``).

  "image": (W, H, W, H); "box": (w, h, w, h) of ``last_box`` [..., 4] (the box the delta
  starts from), at least 1 pixel.
  """
  if config.delta_norm == "image":
    return jnp.tile(image_size, 2)
  wh = jnp.maximum(last_box[..., 2:], 1.0)
  return jnp.concatenate([wh, wh], axis=-1)


def features(config: LSTMConfig, delta_px, conf, missed, box, image_size, last_box=None):
  """The model input [input_size] for one observation.

  Args:
    config: model config.
    delta_px: [4] observed box minus last box (pixels).
    conf: [] detection confidence in [0, 1] (0 when coasting; clipped to [0, 1]).
    missed: [] bool, True when coasting on the model's own prediction.
    box: [4] the observed (or coasted) box, pixels.
    image_size: [2] (W, H).
    last_box: [4] the box the delta starts from (needed with ``delta_norm="box"``).
  """
  if config.delta_norm != "image" and last_box is None:
    raise InputError(f"features: delta_norm={config.delta_norm!r} needs last_box")
  wh = delta_unit(config, last_box, image_size)
  delta = jnp.clip(delta_px / wh * config.target_scale, -config.input_clip, config.input_clip)
  # Confidences are trained in [0, 1]; clip so an unnormalised detector score cannot push
  # the input out of the training range.
  parts = {"delta": delta, "conf": jnp.clip(jnp.reshape(conf, (1,)), 0.0, 1.0),
           "missed": jnp.reshape(missed, (1,)).astype(delta.dtype),
           "size": box[2:] / image_size, "position": box[:2] / image_size}
  return jnp.concatenate([parts[f].astype(jnp.float32) for f in config.features])


def decode(config: LSTMConfig, logits, reg):
  """Point prediction, predictive mean, spread and confidence from the anchor distribution.

  Args:
    config: model config.
    logits: [..., P, 4] anchor logits C_out.
    reg: [..., P, 4] regression offsets R_out.

  Returns:
    dict of [..., 4] arrays in scaled units: "point" (argmax anchor + its offset, or the mean
    when point_estimate="mean"), "mean", "std", and "conf" (max softmax probability).
  """
  anchors = jnp.asarray(config.anchor_array())
  values = anchors + reg  # [..., P, 4]
  prob = jax.nn.softmax(logits, axis=-2)
  best = jnp.argmax(logits, axis=-2)
  argmax_value = jnp.take_along_axis(values, best[..., None, :], axis=-2)[..., 0, :]
  mean = jnp.sum(prob * values, axis=-2)
  var = jnp.sum(prob * jnp.square(values - mean[..., None, :]), axis=-2)
  std = jnp.sqrt(var + config.spread_floor)
  point = argmax_value if config.point_estimate == "argmax" else mean
  return {"point": point, "mean": mean, "std": std, "conf": jnp.max(prob, axis=-2)}


def init(config: LSTMConfig, weights, box, score, image_size) -> MotionState:
  """Starts a track on its first detection (no velocity yet: a zero delta input).

  Args:
    config: model config.
    weights: ``pack_params(config, params)``.
    box: [4] cx, cy, w, h pixels.
    score: [] detection confidence.
    image_size: [2] (W, H) float32.
  """
  box = jnp.asarray(box, jnp.float32)
  image_size = jnp.asarray(image_size, jnp.float32)
  x = features(config, jnp.zeros(4, jnp.float32), score, False, box, image_size, last_box=box)
  carry, logits, reg = packed_cell_step(config, weights, zero_carry(config), x)
  return MotionState(carry=carry, last_box=box, logits=logits, reg=reg,
                     **_fresh_coast(config, weights, box, score))


def _fresh_coast(config: LSTMConfig, weights, box, score) -> dict[str, Any]:
  """The coasting-fallback and filter fields of a track born on ``box`` (none by default)."""
  fields = {}
  if config.coast_mode in ("velocity", "freeze"):
    fields["hold"] = jnp.zeros((5,), jnp.float32)
  if config.uses_filter:
    kf, _, _ = kalman.predict(_kf(weights), kalman.init(_kf(weights), box, score, None), None)
    fields["kf"] = jnp.concatenate([kf, jnp.zeros((1, 4), jnp.float32)])
  return fields



def predict(config: LSTMConfig, weights, mstate: MotionState, image_size):
  """Predicted box for the current frame and its per-parameter spread (pixels).

  Returns:
    (mstate unchanged, pred_box [4] cx, cy, w, h, spread [4] std in pixels).

  With ``coast_mode`` "velocity" / "freeze" / "kalman", a track that has missed ``coast_after``
  or more frames in a row predicts ``last_box + hold`` / ``last_box`` / the Kalman filter's
  predicted box instead of the LSTM's box.
  """
  # The pending prediction was computed by the last init/update: only the filter reads weights.
  image_size = jnp.asarray(image_size, jnp.float32)
  out = decode(config, mstate.logits, mstate.reg)
  px = delta_unit(config, mstate.last_box, image_size) / config.target_scale
  delta = out["point"] * px
  if config.coast_mode == "kalman":
    kf_box = kalman.output(_kf(weights), mstate.kf[:5])  # the filter's predicted box
    delta = jnp.where(mstate.misses >= config.coast_after, kf_box - mstate.last_box, delta)
  elif config.coast_mode != "model":
    fallback = mstate.hold[:4] if config.coast_mode == "velocity" else jnp.zeros_like(delta)
    delta = jnp.where(mstate.misses >= config.coast_after, fallback, delta)
  box = mstate.last_box + delta
  box = box.at[2:].set(jnp.maximum(box[2:], 1.0))
  return mstate, box, out["std"] * px


def update(config: LSTMConfig, weights, mstate: MotionState, box, score, matched,
           image_size) -> MotionState:
  """Advances a track by one frame.

  Matched: the observed box is the input (delta vs the last box, its confidence, missed 0);
  with ``observe="filtered"`` the observed box is the Kalman posterior after this box.
  Unmatched: the model coasts on its own prediction (predicted delta, confidence 0, missed 1);
  the coasted box carries no gradient (training treats it as given, like scheduled sampling).
  With ``coast_mode`` other than "model" the coasted box follows :func:`predict`'s fallback
  and the state counts the missed frames (``misses``) and keeps the delta to repeat (``hold``).

  Args:
    config: model config.
    weights: ``pack_params(config, params)``.
    mstate: the track's state.
    box: [4] matched detection cx, cy, w, h pixels (ignored when not matched).
    score: [] its confidence.
    matched: [] bool.
    image_size: [2] (W, H).
  """
  image_size = jnp.asarray(image_size, jnp.float32)
  _, pred_box, _ = predict(config, weights, mstate, image_size)
  matched = jnp.asarray(matched, bool)
  box = jnp.asarray(box, jnp.float32)
  coast = {}
  if config.uses_filter:
    post = kalman.update(_kf(weights), mstate.kf[:5], box, score, matched, None)
    if config.observe == "filtered":
      box = kalman.output(_kf(weights), post)
    kf_next, _, _ = kalman.predict(_kf(weights), post, None)
  obs = jnp.where(matched, box, jax.lax.stop_gradient(pred_box))
  conf = jnp.where(matched, jnp.asarray(score, jnp.float32), 0.0)
  x = features(config, obs - mstate.last_box, conf, ~matched, obs, image_size,
               last_box=mstate.last_box)
  carry, logits, reg = packed_cell_step(config, weights, mstate.carry, x)
  misses = jnp.zeros((), jnp.float32)
  if config.coast_mode != "model":
    misses = jnp.where(matched, 0.0, mstate.misses + 1.0).astype(jnp.float32)
  if config.coast_mode in ("velocity", "freeze"):
    # Remember the delta of the missed frames the LSTM still predicts (1..coast_after).
    held = (~matched) & (mstate.misses < config.coast_after)
    hold = jnp.where(matched, 0.0, jnp.where(held, obs - mstate.last_box, mstate.hold[:4]))
    coast["hold"] = jnp.concatenate([hold.astype(jnp.float32), misses[None]])
  if config.uses_filter:
    coast["kf"] = jnp.concatenate([kf_next, jnp.zeros((1, 4), jnp.float32).at[0, 0].set(misses)])
  return MotionState(carry=carry, last_box=obs, logits=logits, reg=reg, **coast)


def update_or_init(config: LSTMConfig, weights, mstate: MotionState, box, score, matched, birth,
                   image_size) -> MotionState:
  """:func:`update`, or :func:`init` on ``box`` where ``birth``, in ONE cell pass.

  A birth is an update from a zero carry whose last box is the detection itself: the input is
  then exactly init's (zero delta, the score, missed 0). The tracker calls this for every slot
  every frame, so sharing the cell halves the LSTM's cost per frame.
  """
  birth = jnp.asarray(birth, bool)
  box = jnp.asarray(box, jnp.float32)
  fresh = mstate.replace(carry=zero_carry(config), last_box=box,
                         **_fresh_coast(config, weights, box, score))
  start = jax.tree.map(lambda f, s: jnp.where(birth, f, s), fresh, mstate)
  new = update(config, weights, start, box, score, jnp.asarray(matched, bool) | birth,
               image_size)
  if config.uses_filter:  # a new filter starts as init + predict leave it (no update yet)
    new = new.replace(kf=jnp.where(birth, fresh.kf, new.kf))
  return new


def rollout(config: LSTMConfig, params, obs, conf, missed, image_size):
  """Runs one track through init + a ``lax.scan`` of :func:`update` (the training path).

  Args:
    obs: [T, 4] observed boxes (pixels); obs[t] is ignored where missed[t].
    conf: [T] confidences.
    missed: [T] bool (missed[0] must be False).
    image_size: [2].

  Returns:
    dict with "logits", "reg" [T, P, 4] (pending predictions for frame t + 1 after seeing
    frame t) and "last_box" [T, 4] (the box those predictions are relative to).
  """
  weights = pack_params(config, params)
  ms = init(config, weights, obs[0], conf[0], image_size)

  def step(ms, inp):
    box, c, m = inp
    ms = update(config, weights, ms, box, c, ~m, image_size)
    return ms, (ms.logits, ms.reg, ms.last_box)

  _, (logits, reg, last) = jax.lax.scan(step, ms, (obs[1:], conf[1:], missed[1:]))
  return {"logits": jnp.concatenate([ms.logits[None], logits]),
          "reg": jnp.concatenate([ms.reg[None], reg]),
          "last_box": jnp.concatenate([ms.last_box[None], last])}


def targets(config: LSTMConfig, last_box, true_next, image_size):
  """Scaled target deltas: (true next box - the box the prediction is relative to)."""
  return (true_next - last_box) / delta_unit(config, last_box, image_size) * config.target_scale


def huber(x, delta):
  """Elementwise Huber: 0.5 x^2 for |x| <= delta, delta (|x| - delta / 2) beyond."""
  a = jnp.abs(x)
  return jnp.where(a <= delta, 0.5 * jnp.square(x), delta * (a - 0.5 * delta))


def motion_loss(loss_cfg: LossConfig, anchors, logits, reg, target, weight):
  """Eq. 1-3 averaged over the weighted steps.

  Args:
    loss_cfg: lambda_c, lambda_r, huber_delta, reg_mask.
    anchors: [P, 4] (scaled units).
    logits: [..., P, 4] C_out (pre-softmax).
    reg: [..., P, 4] R_out.
    target: [..., 4] scaled target deltas y.
    weight: [...] step weights (the valid mask).

  Returns:
    (total loss [], aux dict of [] arrays: "ce", "reg" (per valid step, summed over the 4
    parameters) and "bin_acc" (fraction of parameters whose argmax is the true bin)).
  """
  anchors = jnp.asarray(anchors, logits.dtype)
  p = anchors.shape[0]
  true_bin = jnp.argmin(jnp.abs(target[..., None, :] - anchors), axis=-2)  # [..., 4]
  onehot_true = jax.nn.one_hot(true_bin, p, axis=-2)  # [..., P, 4]
  ce = -jnp.sum(onehot_true * jax.nn.log_softmax(logits, axis=-2), axis=(-2, -1))  # eq. 1
  pred_bin = jnp.argmax(logits, axis=-2)
  mask = onehot_true if loss_cfg.reg_mask == "true" else jax.nn.one_hot(pred_bin, p, axis=-2)
  r_true = target[..., None, :] - anchors  # offset from each bin's anchor
  lr = jnp.sum(mask * huber(reg - r_true, loss_cfg.huber_delta), axis=(-2, -1))  # eq. 2
  total = loss_cfg.lambda_c * ce + loss_cfg.lambda_r * lr  # eq. 3
  weight = weight.astype(logits.dtype)
  denom = jnp.maximum(jnp.sum(weight), 1.0)

  def mean(v):
    return jnp.sum(v * weight) / denom

  acc = jnp.mean((pred_bin == true_bin).astype(logits.dtype), axis=-1)
  return mean(total), {"ce": mean(ce), "reg": mean(lr), "bin_acc": mean(acc)}


def output(weights, mstate: MotionState):
  """The filtered box after a matched update (``observe="filtered"`` only): the box the LSTM
  was fed, the Kalman filter's posterior."""
  del weights
  return mstate.last_box


def report(weights, mstate: MotionState, image_size):
  """The Kalman filter's :func:`mot_jax.motion.kalman.report` on its prediction into this
  frame (``observe="filtered"`` only), from which the host computes :func:`output`."""
  del image_size
  return kalman.report(_kf(weights), mstate.kf[:5], None)


def mahalanobis(config: LSTMConfig, weights, mstate: MotionState, boxes, image_size):
  """[D] squared Mahalanobis distances of boxes [D, 4] to this frame's predicted box (the
  LSTM's, or the filter's while coasting: :func:`predict`) under the Kalman filter's innovation
  covariance (``uses_filter`` only): Deep SORT's gating distance about the LSTM's prediction,
  for the ``mahalanobis`` cost term."""
  _, box, _ = predict(config, weights, mstate, image_size)
  z = jnp.stack([box[0], box[1], box[2] / box[3], box[3]])
  return kalman.squared_mahalanobis(z, kalman.projected_variance(_kf(weights), mstate.kf[:5]),
                                    boxes)


def make_lstm_motion_model(params, config: LSTMConfig,
                           kalman_config: kalman.KalmanConfig | None = None) -> MotionModel:
  """The tracker-facing motion model (see :mod:`mot_jax.contracts`) on packed weights.

  A model fed its Kalman filter's posterior (``observe="filtered"``) reports that posterior
  (``output="posterior"``); a model with the filter has Deep SORT's Mahalanobis distance under
  its covariance (the ``mahalanobis`` cost term). The filter's noise is ``kalman_config`` (the
  config's ``kalman.*``; default Deep SORT's)."""
  optional = {}
  if config.observe == "filtered":
    optional = {"output": output, "report": report, "output_host": kalman.output_host}
  weights = pack_params(config, params)
  if config.uses_filter:
    optional["mahalanobis"] = functools.partial(mahalanobis, config)
    weights = {**weights, "kalman": kalman.filter_params(kalman_config or kalman.KalmanConfig())}
  return MotionModel(name="lstm", params=weights,
                     init=functools.partial(init, config),
                     predict=functools.partial(predict, config),
                     update=functools.partial(update, config),
                     update_or_init=functools.partial(update_or_init, config), **optional)


def config_to_json(config: LSTMConfig) -> str:
  return json.dumps(config_utils.to_dict(config), indent=2)


def config_from_json(text: str) -> LSTMConfig:
  return config_utils.from_dict(LSTMConfig, json.loads(text))


def save_weights(path: str | os.PathLike, params, config: LSTMConfig) -> None:
  """Writes ``<path>.msgpack`` (flax.serialization) and ``<path>.json`` (the LSTMConfig)."""
  weights_io.save(path, params, config_utils.to_dict(config))


def load_weights(path: str | os.PathLike) -> tuple[Any, LSTMConfig]:
  """Reads weights written by :func:`save_weights`; checks them against the config's shapes."""
  return weights_io.load(path, lambda d: config_utils.from_dict(LSTMConfig, d), init_params)


def load_default_lstm(path: str | os.PathLike | None = None) -> MotionModel:
  """The committed default 2D weights (``mot_jax/weights/lstm_2d``) as a MotionModel."""
  params, config = load_weights(DEFAULT_WEIGHTS if path is None else path)
  return make_lstm_motion_model(params, config)


@dataclasses.dataclass(frozen=True)
class LSTMSettings:
  """The ``lstm.*`` settings of the ``lstm`` motion part."""
  weights: str = ""  # PATH of PATH.msgpack + PATH.json; "" = the committed mot_jax/weights/lstm_2d


def _settings_path(settings: LSTMSettings) -> Path:
  return weights_io.weights_files(settings.weights or DEFAULT_WEIGHTS, "lstm.weights")


def _stored_config(settings: LSTMSettings) -> LSTMConfig:
  return config_utils.from_dict(LSTMConfig, weights_io.read_doc(_settings_path(settings)))


def _build_part(settings: LSTMSettings, ctx) -> MotionModel:
  params, config = load_weights(_settings_path(settings))
  return make_lstm_motion_model(params, config, ctx.settings.get("kalman"))


registry.register(registry.PartSpec(
    kind="motion", name="lstm", build=_build_part, settings=LSTMSettings,
    geometries=("box2d",),
    # the filter beside the LSTM (coast_mode "kalman" / observe "filtered") reads kalman.*
    reads=lambda s: ("kalman",) if _stored_config(s).uses_filter else (),
    resolve=lambda s: (_settings_path(s), s)[1],
    doc="the paper's anchor LSTM (Sec. III-A, eq. 1-3); weights lstm.weights"))
