"""Training the BEV LSTM (paper Sec. III-E/F): eq. 1 per parameter + eq. 7-10, min-max eq. 11.

``train_and_evaluate(config, workdir)`` loads the KITTI gt 3D tracklets of ``train.seqmap``,
cuts them into scene windows (all objects of L + 1 frames, :mod:`mot_jax.data.tracklets3d`),
resolves the per-parameter delta scales and anchors, trains, exports the weights
(``<workdir>/bev_lstm.msgpack`` + ``.json``) and evaluates next-frame prediction on the
``val.seqmap`` tracklets against AB3DMOT's Kalman filter (:func:`evaluate`).

The machinery is the 2D trainer's (:mod:`mot_jax.training.train_motion`, reused by import):
one jitted step (augmentation, forward, loss, gradient, update), Orbax CheckpointManager with
resume (a rerun of the same command continues; the batch and augmentation of step k depend only
on (seed, k)), ``metrics.jsonl`` + ``config.json`` + ``training_curves.png``, the batch sharded
over a data-parallel mesh of all devices (windows along 'data'; eq. 9's pairs never cross
windows).

Loss of one batch, per predicted object-frame (object born, frame t + 1 labelled):
``lambda_c * CE`` (eq. 1, the true anchor bin of each of the 7 parameters) + eq. 10 =
eq. 7 on the regression value of the masked bin (``reg_mask``: the true bin, or argmax as
eq. 2 reads) + eq. 9 on the decoded predicted boxes of each frame. Parameters form one pytree
{"model": LSTM params, "loss": {"weights": alpha/beta/delta, "xi": [C, C]}}; one gradient, and
:func:`mot_jax.losses.bev.optimizer` descends on the model (AdamW, the 2D schedule and clipping)
and on the loss weights (Adam) and ascends on xi (dual ascent) in the default "dual" mode.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mot_jax import boxes3d
from mot_jax.data import tracklets as tracklets2d
from mot_jax.data import tracklets3d
from mot_jax.losses import bev as bev_loss
from mot_jax.motion import bev_lstm, kalman3d
from mot_jax.motion.base import MotionModel
from mot_jax.training import train_motion
from mot_jax.training.train_motion import OptimConfig, TrainState
from mot_jax.errors import InputError

log = logging.getLogger(__name__)

WEIGHTS_NAME = "bev_lstm"


@dataclasses.dataclass(frozen=True)
class BEVTrainConfig:
  """Everything one BEV training run depends on (the workdir's config.json)."""
  model: bev_lstm.BEVLSTMConfig = bev_lstm.BEVLSTMConfig()
  loss: bev_loss.BEVLossConfig = bev_loss.BEVLossConfig(num_classes=len(tracklets3d.CLASSES))
  data: tracklets3d.Data3DConfig = tracklets3d.Data3DConfig()
  optim: OptimConfig = OptimConfig()
  lambda_c: float = 1.0  # weight of eq. 1 (anchor classification)
  reg_mask: str = "true"  # eq. 7's bin: "true" (the target's) or "pred" (argmax, as eq. 2)
  weights_lr: float = 1e-2  # Adam on the loss weights alpha, beta, delta
  seed: int = 0
  batch_size: int = 32  # scene windows per step
  num_steps: int = 1500
  log_every: int = 50
  eval_every: int = 250
  checkpoint_every: int = 500
  max_to_keep: int = 2
  eval_windows: int = 256  # held-out windows for the periodic val loss

  def __post_init__(self):
    if self.loss.num_classes != len(tracklets3d.CLASSES):
      raise InputError(f"loss.num_classes must be {len(tracklets3d.CLASSES)} (the classes "
                       f"{tracklets3d.CLASSES}), got {self.loss.num_classes}")
    if self.reg_mask not in ("true", "pred"):
      raise InputError(f"reg_mask must be 'true' or 'pred', got {self.reg_mask!r}")
    if self.batch_size < 1 or self.num_steps < 0:
      raise InputError(f"batch_size must be >= 1 and num_steps >= 0, got {self.batch_size}, "
                       f"{self.num_steps}")


def _cross_entropy_and_value(model_cfg, logits, reg, target, reg_mask):
  """Eq. 1 per parameter and the regression value of the masked bin.

  Args:
    logits, reg: [..., P, 7]; target: [..., 7] normalised targets.

  Returns:
    (ce [...] summed over the 7 parameters, value [..., 7] anchor + offset of the masked bin,
    bin accuracy [...]).
  """
  anchors = jnp.asarray(model_cfg.anchor_array())
  p = anchors.shape[0]
  true_bin = jnp.argmin(jnp.abs(target[..., None, :] - anchors), axis=-2)
  onehot = jax.nn.one_hot(true_bin, p, axis=-2)
  ce = -jnp.sum(onehot * jax.nn.log_softmax(logits, axis=-2), axis=(-2, -1))
  pred_bin = jnp.argmax(logits, axis=-2)
  mask = onehot if reg_mask == "true" else jax.nn.one_hot(pred_bin, p, axis=-2)
  value = jnp.sum(mask * (anchors + reg), axis=-2)
  acc = jnp.mean((pred_bin == true_bin).astype(logits.dtype), axis=-1)
  return ce, value, acc


def window_loss(config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, params, batch, obs,
                seen):
  """The loss of a batch of scene windows (see the module docstring).

  Args:
    params: {"model": LSTM params, "loss": bev_loss.init_params structure}.
    batch: {"boxes" [B, K, L + 1, 7] true boxes, "valid" [B, K, L + 1], "cls" [B, K]}.
    obs, seen: [B, K, L + 1, (7)] observations (:func:`tracklets3d.augment`).

  Returns:
    (loss [], aux dict of [] metrics).
  """
  run = jax.vmap(jax.vmap(functools.partial(bev_lstm.rollout, model_cfg),
                          in_axes=(None, 0, 0)), in_axes=(None, 0, 0))
  out = run(params["model"], obs, seen)
  last = out["last_box"][:, :, :-1]  # [B, K, L, 7]
  true_next = batch["boxes"][:, :, 1:]
  mask = out["started"][:, :, :-1] & batch["valid"][:, :, 1:]
  logits, reg = out["logits"][:, :, :-1], out["reg"][:, :, :-1]
  target = jax.lax.stop_gradient(bev_lstm.targets(model_cfg, last, true_next))
  ce, value, acc = _cross_entropy_and_value(model_cfg, logits, reg, target, config.reg_mask)
  scale = jnp.asarray(model_cfg.scale_array())
  q_pred = last + value * scale  # eq. 7's p_pred and theta_pred
  point = bev_lstm.decode(model_cfg, logits, reg)["point"]
  boxes_pred = bev_lstm.apply_delta(model_cfg, last, point)  # eq. 9's predicted boxes
  cls = jnp.broadcast_to(batch["cls"][:, :, None], mask.shape)
  # [B, L, K, ...]: one pair budget per scene window (its frames never mix with others').
  by_frame = [jnp.swapaxes(x, 1, 2) for x in (q_pred, true_next, cls, mask, boxes_pred)]
  total, aux = bev_loss.total_loss(config.loss, params["loss"], *by_frame, scale[:6],
                                   boxes_true=by_frame[1])
  weight = mask.astype(ce.dtype)
  n = jnp.maximum(jnp.sum(weight), 1.0)
  ce_mean = jnp.sum(ce * weight) / n
  err = jnp.abs(boxes_pred - true_next)
  err = err.at[..., 6].set(jnp.abs(bev_lstm.wrap_angle(boxes_pred[..., 6] - true_next[..., 6])))
  aux.update({"ce": ce_mean, "bin_acc": jnp.sum(acc * weight) / n, "objects": jnp.sum(weight)})
  for j, name in enumerate(bev_lstm.PARAM_NAMES):
    aux[f"mae_{name}"] = jnp.sum(err[..., j] * weight) / n
  return config.lambda_c * ce_mean + total, aux


def _weight_metrics(config: BEVTrainConfig, loss_params) -> dict:
  w = bev_loss.loss_weights(config.loss, loss_params["weights"])
  xi = bev_loss.symmetric_xi(loss_params["xi"])
  out = {f"alpha_{n}": w["alpha"][j] for j, n in enumerate(bev_loss.PARAM_NAMES)}
  out.update({f"delta_{n}": w["delta"][j] for j, n in enumerate(bev_loss.PARAM_NAMES)})
  out.update({f"beta_{c}": w["beta"][j] for j, c in enumerate(tracklets3d.CLASSES)})
  out.update({"alpha_ry": w["alpha_theta"], "xi_abs_mean": jnp.mean(jnp.abs(jnp.triu(xi))),
              "xi_abs_max": jnp.max(jnp.abs(xi)), "xi_car_car": jnp.abs(xi[0, 0])})
  return out


def make_optimizer(config: BEVTrainConfig) -> optax.GradientTransformation:
  """eq. 10-11's min-max: the 2D AdamW schedule on the model, Adam on the loss weights, xi by
  its penalty mode (:func:`mot_jax.losses.bev.optimizer`)."""
  model_tx = train_motion.make_optimizer(config.optim, config.num_steps)
  return bev_loss.optimizer(config.loss, model_tx, optax.adam(config.weights_lr))


def train_step(config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, state: TrainState,
               batch):
  """ONE training step: augmentation, forward, loss (eq. 1 + 10), gradient, min-max update."""
  optimizer = make_optimizer(config)
  key = jax.random.fold_in(jax.random.key(config.seed), state.step)
  obs, seen = tracklets3d.augment(key, batch["boxes"], batch["valid"], config.data)

  def loss_fn(params):
    return window_loss(config, model_cfg, params, batch, obs, seen)

  (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
  updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
  params = optax.apply_updates(state.params, updates)
  grad_norm = optax.global_norm(grads["model"])
  finite = jnp.isfinite(loss) & jnp.isfinite(grad_norm)
  bad = jnp.where((state.bad_step < 0) & ~finite, state.step, state.bad_step)
  lr = train_motion.learning_rate_schedule(config.optim, config.num_steps)(state.step)
  metrics = {"loss": loss, **aux, "grad_norm": grad_norm,
             "param_norm": optax.global_norm(params["model"]), "lr": lr,
             **_weight_metrics(config, params["loss"])}
  return TrainState(step=state.step + 1, params=params, opt_state=opt_state,
                    bad_step=bad), metrics


def eval_step(config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, params, batch):
  """The loss on exact observations (nothing dropped): the held-out curve."""
  loss, aux = window_loss(config, model_cfg, params, batch, batch["boxes"], batch["valid"])
  return {"loss": loss, **aux}


@functools.lru_cache(maxsize=16)
def _compiled_steps(config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, devices: tuple):
  return train_motion.data_parallel_steps(functools.partial(train_step, config, model_cfg),
                                          functools.partial(eval_step, config, model_cfg),
                                          devices)


class Trainer:
  """Jitted train / eval steps on a data-parallel mesh, with the state helpers that
  :func:`train_motion.restore_or_init` uses (init_state, abstract_state, replicated)."""

  def __init__(self, config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, devices=None):
    if not model_cfg.resolved:
      raise InputError("model config has unresolved delta_scale / anchors (build_model_config)")
    self.config = config
    self.model_cfg = model_cfg
    devices = tuple(jax.devices() if devices is None else devices)
    if config.batch_size % len(devices):
      raise InputError(f"batch_size {config.batch_size} is not divisible by the "
                       f"{len(devices)} devices")
    (self.mesh, self.replicated, self.data_sharding, self.train_step,
     self.eval_step) = _compiled_steps(config, model_cfg, devices)
    self.optimizer = make_optimizer(config)

  def init_state(self, key: jax.Array) -> TrainState:
    params = {"model": bev_lstm.init_params(self.model_cfg, key),
              "loss": bev_loss.init_params(self.config.loss)}
    return TrainState(step=jnp.zeros((), jnp.int32), params=params,
                      opt_state=self.optimizer.init(params), bad_step=-jnp.ones((), jnp.int32))

  def abstract_state(self) -> TrainState:
    shapes = jax.eval_shape(self.init_state, jax.random.key(0))
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype,
                                                       sharding=self.replicated), shapes)

  def put_batch(self, batch: dict[str, np.ndarray]):
    """The global batch sharded over 'data' (each process contributes its slice)."""
    if jax.process_count() == 1:
      return jax.device_put(batch, self.data_sharding)
    n, i = jax.process_count(), jax.process_index()

    def local(x):
      per = x.shape[0] // n
      return jax.make_array_from_process_local_data(self.data_sharding,
                                                    x[i * per:(i + 1) * per], x.shape)

    return jax.tree.map(local, batch)


def plot_metrics(workdir: str | os.PathLike) -> Path | None:
  """Draws ``training_curves.png`` (losses, penalty, weights, xi) from metrics.jsonl."""
  try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
  except ImportError:
    log.warning("matplotlib is not installed: skipping training_curves.png")
    return None
  rows = train_motion.read_metrics(workdir)
  for r in rows:  # the raw overlap, without the (1 + xi^2) multiplier
    for p in ("", "val_"):
      if f"{p}overlap_area" in r and r.get(f"{p}objects"):
        r[f"{p}overlap_per_object"] = r[f"{p}overlap_area"] / r[f"{p}objects"]
  panels = [("loss (eq. 1 + eq. 10)", ["loss", "val_loss"], False),
            ("eq. 7 (+ normaliser)", ["loss_pred", "val_loss_pred"], False),
            ("eq. 9 per object", ["penalty", "val_penalty", "overlap_per_object",
                                  "val_overlap_per_object"], True),
            ("MAE x, z (m)", ["mae_x", "mae_z", "val_mae_x", "val_mae_z"], False),
            ("alpha", [f"alpha_{n}" for n in bev_loss.PARAM_NAMES] + ["alpha_ry"], True),
            ("xi", ["xi_abs_mean", "xi_abs_max", "xi_car_car"], False)]
  fig, axes = plt.subplots(2, 3, figsize=(13, 6))
  for ax, (title, keys, logy) in zip(axes.flat, panels):
    for k in keys:
      pts = [(r["step"], r[k]) for r in rows if k in r and (not logy or r[k] > 0)]
      if pts:
        ax.plot(*zip(*pts), label=k, marker="." if k.startswith("val") else None)
    ax.set_title(title)
    ax.set_xlabel("step")
    ax.legend(fontsize=7)
    if logy:
      ax.set_yscale("log")
  fig.tight_layout()
  out = Path(workdir) / "training_curves.png"
  fig.savefig(out, dpi=80)
  plt.close(fig)
  return out


def train(config: BEVTrainConfig, model_cfg: bev_lstm.BEVLSTMConfig, workdir: str | os.PathLike,
          train_windows: tracklets3d.SceneWindows,
          val_windows: tracklets3d.SceneWindows | None = None, *, stop_after: int | None = None,
          devices=None) -> tuple[Any, dict]:
  """Trains (or resumes) in ``workdir``; see :func:`train_motion.train` (same contract).

  Returns:
    (params {"model", "loss"} on the host, summary dict: steps, seconds, last metrics).
  """
  workdir = Path(workdir)
  trainer = Trainer(config, model_cfg, devices)
  sampler = tracklets2d.WindowSampler(train_windows, (("kitti", 1.0),), config.seed)
  val_batch = None
  if val_windows is not None:
    n_dev = trainer.mesh.devices.size
    n = min(config.eval_windows, len(val_windows)) // n_dev * n_dev
    idx = np.random.default_rng(config.seed).permutation(len(val_windows))[:n]
    val_batch = trainer.put_batch(val_windows.take(idx)) if n else None
  mngr = train_motion.checkpoint_manager(workdir, config)
  writer = train_motion.MetricWriter(workdir, config, mngr.latest_step() or 0)
  state = train_motion.restore_or_init(mngr, trainer, jax.random.key(config.seed))
  start = int(jax.device_get(state.step))
  (workdir / "model_config.json").write_text(bev_lstm.config_to_json(model_cfg) + "\n")
  end = config.num_steps if stop_after is None else min(stop_after, config.num_steps)
  evaluate = None
  if val_batch is not None:
    evaluate = lambda st: jax.device_get(trainer.eval_step(st.params, val_batch))  # noqa: E731
  state, t0 = train_motion.run_steps(
      config, mngr, writer, state, start, end,
      lambda step: trainer.put_batch(sampler.batch(step, config.batch_size)), trainer.train_step,
      evaluate, log_keys=("loss", "ce", "loss_pred", "penalty", "mae_x", "mae_z", "xi_abs_max",
                          "steps_per_s"))
  return train_motion.finish_run(mngr, state, workdir, t0, plot_metrics)


def observed_targets(windows: tracklets3d.SceneWindows, data_cfg: tracklets3d.Data3DConfig,
                     seed: int, num_windows: int = 4096) -> np.ndarray:
  """Training targets as the model meets them: true next box minus an augmented observation.

  Drawn from the training windows with the training augmentation (a stream of its own), over
  steps whose observation is seen and whose next frame is labelled -> [M, 7].
  """
  rng = np.random.default_rng([seed, 1, 0])
  idx = rng.integers(0, len(windows), min(num_windows, 4 * len(windows)))
  batch = windows.take(idx)
  obs, seen = jax.jit(functools.partial(tracklets3d.augment, cfg=data_cfg))(
      jax.random.key(seed + 1), batch["boxes"], batch["valid"])
  obs, seen = np.asarray(obs, np.float64), np.asarray(seen)
  d = batch["boxes"][:, :, 1:].astype(np.float64) - obs[:, :, :-1]
  d[..., 6] = tracklets3d.wrap_angle(d[..., 6])
  # Observations more than 90 degrees off are flipped by the model (its heading correction).
  d[..., 6] = np.where(np.abs(d[..., 6]) > np.pi / 2, tracklets3d.wrap_angle(d[..., 6] + np.pi),
                       d[..., 6])
  ok = seen[:, :, :-1] & batch["valid"][:, :, 1:]
  return d[ok]


def build_model_config(config: BEVTrainConfig,
                       train_windows: tracklets3d.SceneWindows) -> bev_lstm.BEVLSTMConfig:
  """The model config with delta scales and anchors resolved from the training targets."""
  if config.model.resolved:
    return config.model
  return bev_lstm.resolve_data_scales(config.model, observed_targets(
      train_windows, config.data, config.seed))


# ------------------------------------------------------------------ held-out evaluation ---


def _pad_tracklets(tracks: list[tracklets3d.Tracklet3D], length: int):
  boxes = np.zeros((len(tracks), length, 7), np.float32)
  valid = np.zeros((len(tracks), length), bool)
  for i, tr in enumerate(tracks):
    n = len(tr.boxes)
    boxes[i, :n] = tr.boxes
    boxes[i, n:] = tr.boxes[-1]
    valid[i, :n] = True
  return boxes, valid


@functools.partial(jax.jit, static_argnums=(0,))
def _run_tracks(fns, params, obs):
  """A motion model over tracklets: init on obs[0], then per frame predict and update.

  Returns:
    pred [N, T, 7] (index t: the prediction for frame t from frames < t; t = 0 is obs[0]).
  """
  init, predict, update = fns
  ctx = jnp.zeros((2,), jnp.float32)

  def one(track):
    ms = init(params, track[0], jnp.float32(1.0), ctx)

    def step(ms, box):
      ms, pred, _ = predict(params, ms, ctx)
      return update(params, ms, box, jnp.float32(1.0), True, ctx), pred

    _, preds = jax.lax.scan(step, ms, track[1:])
    return jnp.concatenate([track[:1], preds])

  return jax.vmap(one)(obs)


def run_model(model: MotionModel, tracks: list[tracklets3d.Tracklet3D],
              obs: np.ndarray | None = None, chunk: int = 512) -> np.ndarray:
  """One-step predictions of a motion model along each tracklet -> [N, T_max, 7].

  Args:
    model: any MotionModel on B = 7 boxes.
    tracks: tracklets (fed one box a time, confidence 1).
    obs: optional [N, T_max, 7] observations to feed instead of the true boxes.
  """
  length = max(len(t.boxes) for t in tracks)
  boxes, _ = _pad_tracklets(tracks, length)
  obs = boxes if obs is None else np.asarray(obs, np.float32)
  t_pad = int(math.ceil(length / 64) * 64)  # chunks share compilations
  obs = np.pad(obs, [(0, 0), (0, t_pad - length), (0, 0)], mode="edge")
  out = np.zeros((len(tracks), length, 7), np.float32)
  fns = (model.init, model.predict, model.update)
  for s in range(0, len(tracks), chunk):
    part = obs[s:s + chunk]
    n = len(part)
    if n < chunk and len(tracks) > chunk:  # pad the last chunk: one compilation
      part = np.concatenate([part, np.repeat(part[-1:], chunk - n, axis=0)])
    out[s:s + n] = np.asarray(jax.device_get(_run_tracks(fns, model.params, part)))[:n, :length]
  return out


def last_box_predictions(tracks: list[tracklets3d.Tracklet3D],
                         obs: np.ndarray | None = None) -> np.ndarray:
  """The no-motion predictor: next box = last observed box."""
  length = max(len(t.boxes) for t in tracks)
  boxes, _ = _pad_tracklets(tracks, length)
  obs = boxes if obs is None else obs
  return np.concatenate([obs[:, :1], obs[:, :-1]], axis=1)


def noisy_observations(tracks: list[tracklets3d.Tracklet3D], data_cfg: tracklets3d.Data3DConfig,
                       seed: int = 0) -> np.ndarray:
  """The tracklets' boxes with the training jitter (level ~ U(0, 1), no drops) -> [N, T, 7]."""
  length = max(len(t.boxes) for t in tracks)
  boxes, valid = _pad_tracklets(tracks, length)
  cfg = dataclasses.replace(data_cfg, p_clean=0.0, p_drop=0.0, p_gap=0.0)
  obs, _ = jax.jit(functools.partial(tracklets3d.augment, cfg=cfg))(
      jax.random.key(seed), boxes[:, None], valid[:, None])
  return np.asarray(obs)[:, 0]


def score(tracks: list[tracklets3d.Tracklet3D], pred: np.ndarray,
          overlap_threshold: float = 0.01) -> dict[str, float]:
  """Per-parameter next-frame error, IoUs, and the rate of overlapping predicted BEV boxes.

  Errors: mean |pred - true| per parameter over every frame t >= 1 of every tracklet (metres;
  the heading error wrapped to [0, pi]), mean 3D / BEV IoU of predicted and true boxes.
  Overlaps: in each (sequence, frame), every pair of objects with a prediction there whose TRUE
  BEV boxes do not intersect; "overlap_rate" is the fraction of those pairs whose predicted BEV
  boxes intersect by more than ``overlap_threshold`` m^2, "overlap_area" the mean intersection
  (m^2) over the pairs.
  """
  length = pred.shape[1]
  boxes, valid = _pad_tracklets(tracks, length)
  t = np.arange(length)[None, :]
  m = valid & (t >= 1)
  p, g = pred[m].astype(np.float64), boxes[m].astype(np.float64)
  err = np.abs(p - g)
  err[:, 6] = np.abs(tracklets3d.wrap_angle(p[:, 6] - g[:, 6]))
  iou3 = _pairwise_diag(boxes3d.iou3d, p, g)
  ioub = _pairwise_diag(boxes3d.bev_iou, p, g)
  out = {"n": int(m.sum())}
  out.update({f"mae_{n}": float(err[:, j].mean()) for j, n in enumerate(bev_lstm.PARAM_NAMES)})
  out["mae_centre_bev"] = float(np.mean(np.hypot(p[:, 0] - g[:, 0], p[:, 2] - g[:, 2])))
  out["iou3d"] = float(100 * iou3.mean())
  out["iou_bev"] = float(100 * ioub.mean())
  out.update(_overlap_stats(tracks, pred, boxes, valid, overlap_threshold))
  return out


_diag = {}


def _pairwise_diag(fn, a, b, chunk=4096):
  """fn(a[i], b[i]) for every row (jitted once per function and chunk size)."""
  if fn not in _diag:
    _diag[fn] = jax.jit(fn)
  out = np.zeros(len(a))
  for s in range(0, len(a), chunk):
    x, y = a[s:s + chunk], b[s:s + chunk]
    n = len(x)
    pad = chunk - n
    x = np.pad(x, [(0, pad), (0, 0)], mode="edge").astype(np.float32)
    y = np.pad(y, [(0, pad), (0, 0)], mode="edge").astype(np.float32)
    out[s:s + n] = np.asarray(_diag[fn](x, y))[:n]
  return out


_frame_inter = jax.jit(lambda b: boxes3d.bev_intersection(b[:, :, None], b[:, None, :]))


def _overlap_stats(tracks, pred, boxes, valid, threshold):
  """Overlap rate of predicted boxes among pairs whose true boxes are disjoint (see score)."""
  cells: dict[tuple[str, int], list[tuple[np.ndarray, np.ndarray]]] = {}
  for i, tr in enumerate(tracks):
    for t in range(1, len(tr.boxes)):
      cells.setdefault((tr.seq, tr.first_frame + t), []).append((pred[i, t], boxes[i, t]))
  frames = [v for v in cells.values() if len(v) >= 2]
  if not frames:
    return {"overlap_rate": float("nan"), "overlap_area": float("nan"), "pairs": 0,
            "gt_overlap_rate": float("nan")}
  k = max(len(v) for v in frames)
  k = int(math.ceil(k / 4) * 4)
  f = len(frames)
  pb = np.tile(tracklets3d._PAD_BOX, (f, k, 1))
  gb = pb.copy()
  present = np.zeros((f, k), bool)
  for r, v in enumerate(frames):
    for j, (p, g) in enumerate(v):
      pb[r, j], gb[r, j], present[r, j] = p, g, True
  inter_p, inter_g = [], []
  chunk = 256
  for s in range(0, f, chunk):
    a, b = pb[s:s + chunk], gb[s:s + chunk]
    n = len(a)
    if n < chunk:
      a = np.concatenate([a, np.tile(tracklets3d._PAD_BOX, (chunk - n, k, 1))])
      b = np.concatenate([b, np.tile(tracklets3d._PAD_BOX, (chunk - n, k, 1))])
    inter_p.append(np.asarray(_frame_inter(a))[:n])
    inter_g.append(np.asarray(_frame_inter(b))[:n])
  inter_p, inter_g = np.concatenate(inter_p), np.concatenate(inter_g)
  iu = np.triu(np.ones((k, k), bool), 1)
  pair = present[:, :, None] & present[:, None, :] & iu[None]
  gt_disjoint = pair & (inter_g <= 1e-6)
  return {"overlap_rate": float(np.mean(inter_p[gt_disjoint] > threshold)),
          "overlap_area": float(np.mean(inter_p[gt_disjoint])),
          "pairs": int(gt_disjoint.sum()),
          "gt_overlap_rate": float(np.mean(inter_g[pair] > threshold))}


def evaluate(models: dict[str, MotionModel], tracks: list[tracklets3d.Tracklet3D],
             data_cfg: tracklets3d.Data3DConfig = tracklets3d.Data3DConfig(),
             include_baselines: bool = True, seed: int = 0) -> dict[str, Any]:
  """{"clean" / "noisy": {predictor: metrics}} on the same held-out tracklets.

  "clean" feeds the exact gt boxes; "noisy" feeds them with the training jitter (the same
  draw for every predictor). Baselines: AB3DMOT's Kalman filter ("kalman3d") and the
  no-motion "last_box" predictor.
  """
  tracks = [t for t in tracks if len(t.boxes) >= 2]
  noisy = noisy_observations(tracks, data_cfg, seed)
  models = dict(models)
  if include_baselines:
    models["kalman3d"] = kalman3d.make_kalman3d_motion_model()
  results: dict[str, Any] = {"tracklets": len(tracks)}
  for setting, obs in (("clean", None), ("noisy", noisy)):
    res = {name: score(tracks, run_model(model, tracks, obs)) for name, model in models.items()}
    if include_baselines:
      res["last_box"] = score(tracks, last_box_predictions(tracks, obs))
    results[setting] = res
  return results


def markdown_table(results: dict[str, Any]) -> str:
  """The evaluation as one markdown table (rows: input setting x predictor)."""
  params = bev_lstm.PARAM_NAMES
  head = ("| inputs | predictor | " + " | ".join(f"err {p}" for p in params) +
          " | BEV centre err (m) | 3D IoU % | BEV IoU % | overlap rate % | overlap m^2 |")
  lines = [head, "|" + "---|" * (head.count("|") - 1)]
  for setting in ("clean", "noisy"):
    for name, m in results.get(setting, {}).items():
      errs = " | ".join(f"{m[f'mae_{p}']:.3f}" for p in params)
      lines.append(f"| {setting} | {name} | {errs} | {m['mae_centre_bev']:.3f} | "
                   f"{m['iou3d']:.2f} | {m['iou_bev']:.2f} | {100 * m['overlap_rate']:.3f} | "
                   f"{m['overlap_area']:.4f} |")
  return "\n".join(lines)


def load_data(config: BEVTrainConfig, data_root: str | os.PathLike | None):
  """(train tracklets, val tracklets, train windows, val windows)."""
  d = config.data
  train_tr = tracklets3d.load_tracklets3d(data_root, d.train_seqmap, d.min_len)
  val_tr = tracklets3d.load_tracklets3d(data_root, d.val_seqmap, d.min_len)
  train_w = tracklets3d.make_scene_windows(train_tr, d.window_len, d.window_stride,
                                           d.max_objects)
  val_w = tracklets3d.make_scene_windows(val_tr, d.window_len, d.window_len, 0)
  return train_tr, val_tr, train_w, val_w


def train_and_evaluate(config: BEVTrainConfig, workdir: str | os.PathLike,
                       data_root: str | os.PathLike | None = None, *,
                       stop_after: int | None = None, evaluate_after: bool = True) -> dict:
  """Loads the gt tracklets, trains (resuming if possible), exports and evaluates.

  Returns:
    summary dict (training summary, and the held-out evaluation when finished and
    ``evaluate_after``).
  """
  workdir = Path(workdir)
  if workdir.exists() and not workdir.is_dir():
    raise InputError(f"{workdir}: expected a workdir folder, got a file")
  if train_motion.has_checkpoint(workdir):
    train_motion.check_resumable(workdir, config)
  t0 = time.perf_counter()
  _, val_tr, train_w, val_w = load_data(config, data_root)
  model_cfg = build_model_config(config, train_w)
  log.info("data: %d training windows (K = %d objects, L = %d), %d held-out windows (%.1f s)",
           len(train_w), train_w.boxes.shape[1], train_w.boxes.shape[2] - 1, len(val_w),
           time.perf_counter() - t0)
  params, summary = train(config, model_cfg, workdir, train_w, val_w, stop_after=stop_after)
  bev_lstm.save_weights(workdir / WEIGHTS_NAME, params["model"], model_cfg)
  (workdir / "loss_weights.json").write_text(json.dumps(
      {k: np.asarray(v).tolist() for k, v in _weight_metrics(config, params["loss"]).items()}
      | {"xi": np.asarray(bev_loss.symmetric_xi(params["loss"]["xi"])).tolist(),
         "classes": list(tracklets3d.CLASSES)}, indent=1) + "\n")
  if evaluate_after and summary["steps"] >= config.num_steps:
    model = bev_lstm.make_bev_lstm_motion_model(params["model"], model_cfg)
    results = evaluate({"bev_lstm": model}, val_tr, config.data, seed=config.seed)
    (workdir / "eval.json").write_text(json.dumps(results, indent=2) + "\n")
    (workdir / "eval.md").write_text(markdown_table(results) + "\n")
    summary["eval"] = results
  summary["wall_seconds"] = time.perf_counter() - t0
  return summary
