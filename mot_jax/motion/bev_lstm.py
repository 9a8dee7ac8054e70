"""The BEV LSTM (paper Sec. III-E): next-frame deltas of q = (x, y, z, h, w, l, ry) in 3D.

The 2D model of :mod:`mot_jax.motion.lstm` carried to KITTI camera coordinates:

* **Input** per step: the observed box minus the track's last box, each parameter divided by
  its ``delta_scale`` (the normalised 3D deltas; the heading difference wrapped to [-pi, pi)),
  a missed-frame flag, and optionally the box size (h, w, l) / (2, 2, 5) m, its position
  (x, y, z) / (20, 2, 50) m (without ego-motion the apparent motion of a static object depends
  on where it is) and the detection confidence.
* **LSTM** (``flax.linen.OptimizedLSTMCell``) -> feature F.
* **Seven separate dense heads**, one per parameter -> P anchor logits and P offsets each:
  ``logits``, ``reg`` of shape (P, 7). Anchors are per parameter (k-means of the normalised
  training targets, :func:`resolve_data_scales`).
* **Prediction** = anchor + offset of the argmax bin, or the mixture mean; the anchor
  distribution's spread gives a per-parameter 1-sigma.

Orientation. KITTI detectors often report a heading off by pi. Like AB3DMOT's orientation
correction, an observation whose heading differs from the track's by more than 90 degrees is
flipped by pi before it is used, so the model always sees small heading deltas; a track keeps
the heading it was born with (mod 2 pi).

Training (eq. 1 per parameter + eq. 7-10, :mod:`mot_jax.training.train_bev`) scans the very
same :func:`update_or_init` the tracker calls. Tracker contract
(:mod:`mot_jax.motion.base`) on B = 7 boxes; ``ctx`` is ignored and the score only feeds the
"conf" feature (clipped to [0, 1]; pass a probability, not PointRCNN's raw logit).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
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
from mot_jax.errors import InputError

PARAM_NAMES = ("x", "y", "z", "h", "w", "l", "ry")
FEATURES = ("delta", "conf", "missed", "size", "position")
SIZE_NORM = (2.0, 2.0, 5.0)  # metres: h, w, l of the "size" feature
POSITION_NORM = (20.0, 2.0, 50.0)  # metres: x, y, z of the "position" feature
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "bev_lstm.msgpack"
_GATES = ("i", "f", "g", "o")


@dataclasses.dataclass(frozen=True)
class BEVLSTMConfig:
  """Architecture, anchors and normalisation of the BEV LSTM."""
  hidden_size: int = 32
  head_hidden: int = 16  # width of each head's hidden layer; 0 = one Dense per head
  # Anchors in normalised units. "fixed": `anchors` for every parameter; "kmeans" /
  # "quantile": num_anchors per parameter from the training targets (resolve_data_scales).
  anchor_mode: str = "kmeans"
  anchors: tuple[float, ...] = (-2.0, -0.5, 0.0, 0.5, 2.0)
  num_anchors: int = 7
  anchor_table: tuple[tuple[float, ...], ...] = ()  # resolved [P][7]
  # Per-parameter divisor of the deltas (metres, radians); () = resolve from the training data.
  delta_scale: tuple[float, ...] = ()
  features: tuple[str, ...] = ("delta", "missed", "size", "position")
  point_estimate: str = "mean"  # "mean" (mixture mean) or "argmax" (the paper's decoding)
  spread_floor: float = 1e-4  # added to the variance (normalised units squared)
  input_clip: float = 10.0  # |normalised delta input| clip
  min_size: float = 0.1  # metres: predicted h, w, l never fall below this

  def __post_init__(self):
    bad = set(self.features) - set(FEATURES)
    if bad or "delta" not in self.features:
      raise InputError(f"model.features must include 'delta' and come from {FEATURES}, got "
                       f"{self.features}")
    if self.anchor_mode not in ("fixed", "quantile", "kmeans"):
      raise InputError(f"model.anchor_mode must be 'fixed', 'quantile' or 'kmeans', got "
                       f"{self.anchor_mode!r}")
    if self.point_estimate not in ("argmax", "mean"):
      raise InputError(f"model.point_estimate must be 'argmax' or 'mean', got "
                       f"{self.point_estimate!r}")
    if self.anchor_table and any(len(r) != 7 for r in self.anchor_table):
      raise InputError("model.anchor_table must be [P][7]")
    if self.delta_scale and (len(self.delta_scale) != 7 or min(self.delta_scale) <= 0):
      raise InputError(f"model.delta_scale must be 7 positive numbers (or () to resolve), got "
                       f"{self.delta_scale}")
    if self.hidden_size < 1 or self.head_hidden < 0 or self.num_anchors < 1:
      raise InputError("model.hidden_size and model.num_anchors must be >= 1, "
                       "model.head_hidden >= 0")

  @property
  def num_bins(self) -> int:
    return len(self.anchor_table) if self.anchor_table else (
        len(self.anchors) if self.anchor_mode == "fixed" else self.num_anchors)

  @property
  def resolved(self) -> bool:
    return bool(self.delta_scale) and (self.anchor_mode == "fixed" or bool(self.anchor_table))

  def anchor_array(self) -> np.ndarray:
    """Anchors [P, 7] (normalised units), one column per parameter."""
    if self.anchor_table:
      return np.asarray(self.anchor_table, np.float32)
    if self.anchor_mode != "fixed":
      raise InputError(f"anchor_mode={self.anchor_mode!r} needs resolve_data_scales first")
    return np.tile(np.asarray(self.anchors, np.float32)[:, None], (1, 7))

  def scale_array(self) -> np.ndarray:
    if not self.delta_scale:
      raise InputError("model.delta_scale is not resolved (resolve_data_scales)")
    return np.asarray(self.delta_scale, np.float32)

  @property
  def input_size(self) -> int:
    sizes = {"delta": 7, "conf": 1, "missed": 1, "size": 3, "position": 3}
    return sum(sizes[f] for f in self.features)


def resolve_data_scales(config: BEVLSTMConfig, targets: np.ndarray) -> BEVLSTMConfig:
  """Fills ``delta_scale`` (if empty) and the data-driven ``anchor_table``.

  Args:
    config: model config.
    targets: [M, 7] training targets in metres / radians (true next box minus the box the
      prediction is made from, heading wrapped), as the training loop forms them.

  Returns:
    the config with delta_scale = the per-parameter standard deviation (floored at 1e-2 so a
    parameter that hardly moves keeps O(1) normalised values) and, for "kmeans" / "quantile",
    anchor_table [P][7] of the normalised targets (per-parameter quantiles (i + 0.5) / P,
    nudged apart by 1e-4, refined by 1-D k-means for "kmeans"); rounded to 1e-5.
  """
  x = np.asarray(targets, np.float64)
  cfg = config
  if not cfg.delta_scale:
    scale = np.maximum(x.std(axis=0), 1e-2)
    cfg = dataclasses.replace(cfg, delta_scale=tuple(round(float(s), 5) for s in scale))
  if cfg.anchor_mode == "fixed":
    return cfg
  z = x / np.asarray(cfg.delta_scale)
  p = cfg.num_anchors
  table = np.quantile(z, (np.arange(p) + 0.5) / p, axis=0) + np.arange(p)[:, None] * 1e-4
  if cfg.anchor_mode == "kmeans":
    for j in range(7):
      c = table[:, j].copy()
      for _ in range(100):
        assign = np.argmin(np.abs(z[:, j, None] - c[None, :]), axis=1)
        sums = np.bincount(assign, z[:, j], minlength=p)
        counts = np.bincount(assign, minlength=p)
        new = np.where(counts > 0, sums / np.maximum(counts, 1), c)
        if np.allclose(new, c):
          break
        c = new
      table[:, j] = np.sort(c)
  return dataclasses.replace(cfg, anchor_table=tuple(tuple(round(float(v), 5) for v in row)
                                                     for row in table))


class BEVAnchorLSTM(nn.Module):
  """One LSTM step: (carry, x [..., F]) -> (carry, logits [..., P, 7], reg [..., P, 7])."""
  hidden_size: int
  head_hidden: int
  num_bins: int

  @nn.compact
  def __call__(self, carry, x):
    carry, feat = nn.OptimizedLSTMCell(self.hidden_size, name="lstm")(carry, x)
    logits, reg = [], []
    for name in PARAM_NAMES:  # one head per parameter (Sec. III-A, carried to q)
      h = feat
      if self.head_hidden:
        h = nn.relu(nn.Dense(self.head_hidden, name=f"head_{name}_hidden")(h))
      out = nn.Dense(2 * self.num_bins, name=f"head_{name}")(h)
      logits.append(out[..., :self.num_bins])
      reg.append(out[..., self.num_bins:])
    return carry, jnp.stack(logits, axis=-1), jnp.stack(reg, axis=-1)


def _module(config: BEVLSTMConfig) -> BEVAnchorLSTM:
  return BEVAnchorLSTM(config.hidden_size, config.head_hidden, config.num_bins)


@flax.struct.dataclass
class MotionState:
  """Per-track BEV LSTM state (a leading [T] axis for T tracker slots)."""
  carry: tuple[jax.Array, jax.Array]  # LSTM (c, h), each [hidden]
  last_box: jax.Array  # [7] last observation (heading corrected), or prediction when coasting
  logits: jax.Array  # [P, 7] pending anchor logits for the next frame
  reg: jax.Array  # [P, 7] pending offsets for the next frame


def zero_carry(config: BEVLSTMConfig):
  z = jnp.zeros((config.hidden_size,), jnp.float32)
  return (z, z)


def init_params(config: BEVLSTMConfig, key: jax.Array) -> Any:
  """Random parameters of the model described by ``config``."""
  return _module(config).init(key, zero_carry(config),
                              jnp.zeros((config.input_size,)))["params"]


def pack_params(config: BEVLSTMConfig, params) -> dict[str, jax.Array]:
  """The module's weights concatenated for :func:`packed_cell_step`.

  gates [F + H, 4H], gates_b [4H] (order i, f, g, o); hidden [H, 7 * head_hidden], hidden_b
  (the seven heads' hidden layers side by side); out [7, in, 2P], out_b [7, 2P].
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


def packed_cell_step(config: BEVLSTMConfig, packed, carry, x):
  """The recurrent step on :func:`pack_params` weights (= ``BEVAnchorLSTM.apply``, tested).

  Three matmuls (gates, the heads' hidden layers, their outputs) instead of Flax's
  seventeen small ones: on CPU a tracking frame's cost is mostly the count of kernels.

  Returns:
    (carry, logits [..., P, 7], reg [..., P, 7]).
  """
  c, h = carry
  z = jnp.concatenate([x, h], axis=-1) @ packed["gates"] + packed["gates_b"]
  i, f, g, o = jnp.split(z, 4, axis=-1)
  c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
  h = jax.nn.sigmoid(o) * jnp.tanh(c)
  heads = len(PARAM_NAMES)
  if config.head_hidden:
    hid = jax.nn.relu(h @ packed["hidden"] + packed["hidden_b"])
    feat = hid.reshape(hid.shape[:-1] + (heads, config.head_hidden))
  else:
    feat = jnp.broadcast_to(h[..., None, :], h.shape[:-1] + (heads, h.shape[-1]))
  out = jnp.einsum("...ki,kio->...ko", feat, packed["out"]) + packed["out_b"]  # [..., 7, 2P]
  p = config.num_bins
  return (c, h), jnp.swapaxes(out[..., :p], -1, -2), jnp.swapaxes(out[..., p:], -1, -2)


def wrap_angle(theta):
  """theta mapped to [-pi, pi)."""
  return jnp.mod(theta + math.pi, 2 * math.pi) - math.pi


def correct_heading(box, reference_ry):
  """``box`` with its heading flipped by pi if it is more than 90 degrees from the reference,
  and expressed within pi of it (so the difference is the wrapped one)."""
  d = wrap_angle(box[..., 6] - reference_ry)
  d = jnp.where(jnp.abs(d) > math.pi / 2, wrap_angle(d + math.pi), d)
  return box.at[..., 6].set(reference_ry + d)


def features(config: BEVLSTMConfig, delta, conf, missed, box):
  """The model input [input_size] for one observation.

  Args:
    config: model config (with delta_scale resolved).
    delta: [7] observed box minus the last box (metres, radians; heading wrapped).
    conf: [] detection confidence (clipped to [0, 1]).
    missed: [] bool, True when coasting on the model's own prediction.
    box: [7] the observed (or coasted) box.
  """
  scale = jnp.asarray(config.scale_array())
  parts = {"delta": jnp.clip(delta / scale, -config.input_clip, config.input_clip),
           "conf": jnp.clip(jnp.reshape(conf, (1,)), 0.0, 1.0),
           "missed": jnp.reshape(missed, (1,)).astype(jnp.float32),
           "size": box[3:6] / jnp.asarray(SIZE_NORM), "position": box[:3] / jnp.asarray(
               POSITION_NORM)}
  return jnp.concatenate([parts[f].astype(jnp.float32) for f in config.features])


def decode(config: BEVLSTMConfig, logits, reg):
  """Point prediction, predictive mean, spread and confidence from the anchor distribution.

  Args:
    logits, reg: [..., P, 7].

  Returns:
    dict of [..., 7] arrays in normalised units: "point", "mean", "std", "conf".
  """
  values = jnp.asarray(config.anchor_array()) + reg
  prob = jax.nn.softmax(logits, axis=-2)
  best = jnp.argmax(logits, axis=-2)
  argmax_value = jnp.take_along_axis(values, best[..., None, :], axis=-2)[..., 0, :]
  mean = jnp.sum(prob * values, axis=-2)
  var = jnp.sum(prob * jnp.square(values - mean[..., None, :]), axis=-2)
  point = argmax_value if config.point_estimate == "argmax" else mean
  return {"point": point, "mean": mean, "std": jnp.sqrt(var + config.spread_floor),
          "conf": jnp.max(prob, axis=-2)}


def apply_delta(config: BEVLSTMConfig, last_box, delta_norm):
  """The box ``last_box`` moved by a normalised delta (heading wrapped, sizes floored)."""
  box = last_box + delta_norm * jnp.asarray(config.scale_array())
  box = box.at[..., 3:6].set(jnp.maximum(box[..., 3:6], config.min_size))
  return box.at[..., 6].set(wrap_angle(box[..., 6]))


def predict(config: BEVLSTMConfig, weights, mstate: MotionState, ctx):
  """Predicted box (x, y, z, h, w, l, ry) for the current frame and its 1-sigma spread.

  Returns:
    (mstate unchanged, pred_box [7], spread [7] in metres / radians).
  """
  del weights, ctx  # the pending prediction was computed by the last init / update
  out = decode(config, mstate.logits, mstate.reg)
  return (mstate, apply_delta(config, mstate.last_box, out["point"]),
          out["std"] * jnp.asarray(config.scale_array()))


def update(config: BEVLSTMConfig, weights, mstate: MotionState, box, score, matched,
           ctx) -> MotionState:
  """Advances a track by one frame (matched: the detection is the input; unmatched: the model
  coasts on its own prediction, without gradient, with the missed flag set)."""
  _, pred_box, _ = predict(config, weights, mstate, ctx)
  matched = jnp.asarray(matched, bool)
  box = correct_heading(jnp.asarray(box, jnp.float32), mstate.last_box[6])
  obs = jnp.where(matched, box, jax.lax.stop_gradient(pred_box))
  conf = jnp.where(matched, jnp.asarray(score, jnp.float32), 0.0)
  delta = obs - mstate.last_box
  delta = delta.at[6].set(wrap_angle(delta[6]))
  obs = obs.at[6].set(wrap_angle(obs[6]))
  x = features(config, delta, conf, ~matched, obs)
  carry, logits, reg = packed_cell_step(config, weights, mstate.carry, x)
  return MotionState(carry=carry, last_box=obs, logits=logits, reg=reg)


def init(config: BEVLSTMConfig, weights, box, score, ctx) -> MotionState:
  """Starts a track on its first detection (a zero delta input)."""
  box = jnp.asarray(box, jnp.float32)
  box = box.at[6].set(wrap_angle(box[6]))
  x = features(config, jnp.zeros(7, jnp.float32), score, False, box)
  carry, logits, reg = packed_cell_step(config, weights, zero_carry(config), x)
  del ctx
  return MotionState(carry=carry, last_box=box, logits=logits, reg=reg)


def update_or_init(config: BEVLSTMConfig, weights, mstate: MotionState, box, score, matched,
                   birth, ctx) -> MotionState:
  """:func:`update`, or :func:`init` on ``box`` where ``birth``, in ONE cell pass (a birth is
  an update from a zero carry whose last box is the detection: a zero delta input)."""
  birth = jnp.asarray(birth, bool)
  box = jnp.asarray(box, jnp.float32)
  fresh = mstate.replace(carry=zero_carry(config), last_box=box.at[6].set(wrap_angle(box[6])))
  start = jax.tree.map(lambda f, s: jnp.where(birth, f, s), fresh, mstate)
  return update(config, weights, start, box, score, jnp.asarray(matched, bool) | birth, ctx)


def empty_state(config: BEVLSTMConfig) -> MotionState:
  """A placeholder state (for slots before their birth)."""
  p = config.num_bins
  return MotionState(carry=zero_carry(config), last_box=jnp.zeros(7, jnp.float32),
                     logits=jnp.zeros((p, 7), jnp.float32), reg=jnp.zeros((p, 7), jnp.float32))


def rollout(config: BEVLSTMConfig, params, obs, seen, score=None):
  """One object of a scene window through the tracker's :func:`update_or_init` (training).

  The object is born on its first seen frame; afterwards an unseen frame is a miss (coast).

  Args:
    config: model config (resolved).
    params: Flax params.
    obs: [T, 7] observed boxes (ignored where not seen).
    seen: [T] bool.
    score: optional [T] confidences (default 1).

  Returns:
    dict of per-frame outputs after seeing frame t: "logits", "reg" [T, P, 7] (pending
    predictions for frame t + 1), "last_box" [T, 7] (the box they are relative to) and
    "started" [T] bool (the object has been born by frame t).
  """
  weights = pack_params(config, params)
  score = jnp.ones(seen.shape, jnp.float32) if score is None else score
  ctx = jnp.zeros((2,), jnp.float32)

  def step(carry, inp):
    ms, started = carry
    box, s, c = inp
    birth = s & ~started
    new = update_or_init(config, weights, ms, box, c, s, birth, ctx)
    active = started | birth
    ms = jax.tree.map(lambda n, o: jnp.where(active, n, o), new, ms)
    return (ms, active), (ms.logits, ms.reg, ms.last_box, active)

  (_, _), (logits, reg, last, started) = jax.lax.scan(
      step, (empty_state(config), jnp.zeros((), bool)), (obs, seen, score))
  return {"logits": logits, "reg": reg, "last_box": last, "started": started}


def targets(config: BEVLSTMConfig, last_box, true_next):
  """Normalised target deltas (true next box - the box the prediction is relative to)."""
  d = true_next - last_box
  d = d.at[..., 6].set(wrap_angle(d[..., 6]))
  return d / jnp.asarray(config.scale_array())


def make_bev_lstm_motion_model(params, config: BEVLSTMConfig) -> MotionModel:
  """The tracker-facing motion model (:mod:`mot_jax.motion.base`) on packed weights."""
  if not config.resolved:
    raise InputError("the BEV LSTM config has unresolved delta_scale / anchors")
  return MotionModel(name="bev_lstm", params=pack_params(config, params),
                     init=functools.partial(init, config),
                     predict=functools.partial(predict, config),
                     update=functools.partial(update, config),
                     update_or_init=functools.partial(update_or_init, config))


def config_to_json(config: BEVLSTMConfig) -> str:
  return json.dumps(config_utils.to_dict(config), indent=2)


def config_from_json(text: str) -> BEVLSTMConfig:
  return config_utils.from_dict(BEVLSTMConfig, json.loads(text))


def save_weights(path: str | os.PathLike, params, config: BEVLSTMConfig) -> None:
  """Writes ``<path>.msgpack`` (flax.serialization) and ``<path>.json`` (the config)."""
  weights_io.save(path, params, config_utils.to_dict(config))


def load_weights(path: str | os.PathLike) -> tuple[Any, BEVLSTMConfig]:
  """Reads weights written by :func:`save_weights`, checked against the config's shapes."""
  return weights_io.load(path, lambda d: config_utils.from_dict(BEVLSTMConfig, d), init_params)


def load_default(path: str | os.PathLike | None = None) -> MotionModel:
  """The committed default weights (``mot_jax/weights/bev_lstm``), or ``path``, as a model."""
  params, config = load_weights(DEFAULT_WEIGHTS if path is None else path)
  return make_bev_lstm_motion_model(params, config)


@dataclasses.dataclass(frozen=True)
class BEVLSTMSettings:
  """The ``bev_lstm.*`` settings of the ``bev_lstm`` motion part."""
  weights: str = ""  # PATH of PATH.msgpack + PATH.json; "" = the committed mot_jax/weights/bev_lstm


def _settings_path(settings: BEVLSTMSettings) -> Path:
  return weights_io.weights_files(settings.weights or DEFAULT_WEIGHTS, "bev_lstm.weights")


registry.register(registry.PartSpec(
    kind="motion", name="bev_lstm", settings=BEVLSTMSettings, geometries=("box3d",),
    build=lambda settings, ctx: load_default(_settings_path(settings)),
    resolve=lambda s: (_settings_path(s), s)[1],
    doc="the paper's BEV LSTM over 3D box deltas (Sec. III-E/F); weights bev_lstm.weights"))
