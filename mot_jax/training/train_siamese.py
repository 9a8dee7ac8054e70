"""Training the Siamese appearance embedding by similarity learning on identity-labelled crops.

Loss: SiamFC's balanced logistic loss, applied to the score the tracker actually thresholds.
For every pair (i, j) of a batch of P identities x K crops the score is ``s_ij = sum f`` of eq. 4
(:func:`mot_jax.appearance.siamese.pairwise_similarity`, the very function the tracker's cost
uses) and the loss is ``0.5 mean_pos softplus(-z) + 0.5 mean_neg softplus(z)`` with the logit
``z = w s + b`` (w > 0 and b learned with the network). Why this loss rather than SiamFC's
loss over map positions or a triplet loss:

* SiamFC's per-position labels need an exemplar inside a larger search image; a tracker here
  compares two already-localised detections, so the decision is one bit per pair (same person or
  not) made on ``sum f``: the logistic loss trains exactly that decision.
* The logistic's learned (w, b) calibrate eq. 4 for free: with ``k = w`` and ``A = exp(-b)``,
  ``A exp(-k sum f) = exp(-z)`` is the odds that the pair are *different* people (balanced
  prior), so ``max_cost = 1`` is the even-odds decision boundary. The exported config carries
  these A, k and max_cost (:func:`calibrated_config`).
* Balancing the two means keeps the many easy negatives of a PK batch (P (P - 1) K^2 negative
  pairs against P K (K - 1) positive ones) from drowning the positives. A batch-hard triplet loss
  (``loss.kind = "triplet"``, margin on the same s) is the alternative; it needs no calibration
  but gives no meaning to A and k.

Batches come from :class:`mot_jax.data.reid.PKSampler` (deterministic in (seed, step)); each
crop is augmented inside the jitted step (:func:`augment`: box scale/shift jitter within the
stored margin, horizontal flip, brightness / contrast / saturation, grey, and a strip of another
identity pasted over one side as an occluder), keyed by fold_in(key(seed), step), so a resumed
run reproduces the uninterrupted one. Checkpoints, metrics.jsonl and config.json use the LSTM
trainer's helpers (:mod:`mot_jax.training.train_motion`).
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

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mot_jax.appearance import siamese
from mot_jax.data import reid
from mot_jax.training import train_motion
from mot_jax.training.train_motion import OptimConfig
from mot_jax.errors import InputError

log = logging.getLogger(__name__)

LOSS_KINDS = ("logistic", "triplet")


@dataclasses.dataclass(frozen=True)
class AugmentConfig:
  """Per-crop augmentation inside the train step (see :func:`augment`)."""
  scale_jitter: float = 0.1  # box width / height times exp(U(-a, a)), independently
  shift_jitter: float = 0.05  # box centre moved by U(-a, a) * box size per axis
  flip: bool = True  # horizontal flip with probability 0.5
  brightness: float = 0.25  # pixels times U(1 - a, 1 + a)
  contrast: float = 0.25  # deviation from the crop's mean times U(1 - a, 1 + a)
  saturation: float = 0.3  # colour deviation from grey times U(1 - a, 1 + a)
  p_gray: float = 0.05  # probability of a grey crop
  p_occlude: float = 0.3  # probability of a pasted occluder strip
  occlude_max: float = 0.45  # largest fraction of the box the strip covers

  def __post_init__(self):
    for key in ("scale_jitter", "shift_jitter", "brightness", "contrast", "saturation"):
      if not 0.0 <= getattr(self, key) < 1.0:
        raise InputError(f"augment.{key}: expected a number in [0, 1), got {getattr(self, key)}")
    for key in ("p_gray", "p_occlude", "occlude_max"):
      if not 0.0 <= getattr(self, key) <= 1.0:
        raise InputError(f"augment.{key}: expected a number in [0, 1], got {getattr(self, key)}")


@dataclasses.dataclass(frozen=True)
class LossConfig:
  """The pair loss on eq. 4's score s = sum f."""
  kind: str = "logistic"  # "logistic" (balanced, learned w, b) or "triplet" (batch-hard)
  init_scale: float = 10.0  # w at step 0 (logistic)
  init_threshold: float = 0.5  # -b / w at step 0 (logistic)
  triplet_margin: float = 0.2  # (triplet)

  def __post_init__(self):
    if self.kind not in LOSS_KINDS:
      raise InputError(f"loss.kind: expected one of {LOSS_KINDS}, got {self.kind!r}")
    if not self.init_scale > 0:
      raise InputError(f"loss.init_scale: expected > 0, got {self.init_scale}")
    if not -1.0 < self.init_threshold < 1.0:
      raise InputError(f"loss.init_threshold: expected in (-1, 1), got {self.init_threshold}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Everything one training run depends on (the workdir's config.json)."""
  name: str = "default"  # recorded in the weights' provenance
  model: siamese.SiameseConfig = siamese.SiameseConfig()
  data: reid.DataConfig = reid.DataConfig()
  # Monitoring only (val loss / AUC in metrics.jsonl), never used to pick anything.
  val_data: reid.DataConfig = reid.DataConfig(mot17=(), kitti=(),
                                              synthetic_seeds=(2000, 2001, 2002))
  augment: AugmentConfig = AugmentConfig()
  loss: LossConfig = LossConfig()
  optim: OptimConfig = OptimConfig(learning_rate=2e-3, warmup_steps=100, weight_decay=1e-4,
                                   grad_clip=5.0)
  seed: int = 0
  num_ids: int = 16  # P identities per batch
  per_id: int = 4  # K crops per identity
  groups: int = 4  # each group of P / groups identities comes from one sequence
  num_steps: int = 2000
  log_every: int = 50
  eval_every: int = 500
  checkpoint_every: int = 500
  max_to_keep: int = 2
  val_pairs: int = 4000  # positive and as many negative pairs for the val AUC

  @property
  def batch_size(self) -> int:
    return self.num_ids * self.per_id


@flax.struct.dataclass
class TrainState:
  step: jax.Array  # [] int32, steps done
  params: Any  # {"net": embedding params, "head": {"log_scale", "bias"}}
  opt_state: Any
  bad_step: jax.Array  # [] int32: first step with a non-finite loss or gradient, -1 if none


# --------------------------------------------------------------------------------------------
# Augmentation (in JAX, per crop, vmapped over the batch)


def augment_one(key, crop, other, cfg: AugmentConfig, size: int, margin: float):
  """One training crop: [S0, S0, 3] uint8 with margin -> [S, S, 3] float32 (0..255).

  Args:
    key: PRNG key.
    crop: the stored crop (box grown by ``margin`` on every side).
    other: a stored crop of another identity, the source of the pasted occluder.
    cfg: augmentation settings.
    size: S.
    margin: the stored crops' margin.
  """
  ks = jax.random.split(key, 10)
  s0 = crop.shape[0]
  box = s0 / (1 + 2 * margin)  # side of the box in stored pixels
  x = crop.astype(jnp.float32)
  # Occluder: a strip of `other` over one side of the box (left, right, top or bottom).
  frac = jax.random.uniform(ks[0], (), minval=0.15, maxval=max(cfg.occlude_max, 0.15))
  side = jax.random.randint(ks[1], (), 0, 4)
  lo, hi = (s0 - box) / 2, (s0 + box) / 2
  grid = jnp.arange(s0, dtype=jnp.float32) + 0.5
  cut = lo + frac * box
  cut_hi = hi - frac * box
  rows, cols = grid[:, None], grid[None, :]
  strip = jnp.select([side == 0, side == 1, side == 2],
                     [jnp.broadcast_to(cols < cut, (s0, s0)),
                      jnp.broadcast_to(cols > cut_hi, (s0, s0)),
                      jnp.broadcast_to(rows < cut, (s0, s0))],
                     jnp.broadcast_to(rows > cut_hi, (s0, s0)))
  occlude = jax.random.uniform(ks[2]) < cfg.p_occlude
  x = jnp.where((strip & occlude)[..., None], other.astype(jnp.float32), x)
  # Box jitter: the region [c - L/2, c + L/2] of the stored crop maps onto the S x S output.
  sig = jnp.exp(jax.random.uniform(ks[3], (2,), minval=-cfg.scale_jitter,
                                   maxval=cfg.scale_jitter))
  # Keep the region inside the stored crop (jax.image darkens samples beyond its edge).
  length = jnp.minimum(box * sig, s0)
  slack = (s0 - length) / 2
  shift = jnp.clip(jax.random.uniform(ks[4], (2,), minval=-1, maxval=1) * cfg.shift_jitter * box,
                   -slack, slack)
  start = s0 / 2 + shift - length / 2
  scale = size / length
  x = jax.image.scale_and_translate(x, (size, size, 3), (0, 1), scale, -start * scale,
                                    method="linear", antialias=True)
  if cfg.flip:
    x = jnp.where(jax.random.uniform(ks[5]) < 0.5, x[:, ::-1], x)
  # Photometric: brightness, contrast, saturation, grey.
  u = jax.random.uniform(ks[6], (3,), minval=-1, maxval=1)
  x = x * (1 + cfg.brightness * u[0])
  mean = jnp.mean(x)
  x = mean + (x - mean) * (1 + cfg.contrast * u[1])
  grey = jnp.mean(x, axis=-1, keepdims=True)
  x = grey + (x - grey) * (1 + cfg.saturation * u[2])
  x = jnp.where(jax.random.uniform(ks[7]) < cfg.p_gray, jnp.broadcast_to(grey, x.shape), x)
  return jnp.clip(x, 0.0, 255.0)


def augment(key, crops, cfg: AugmentConfig, size: int, margin: float, per_id: int):
  """A batch of stored crops [B, S0, S0, 3] uint8 (K consecutive per identity) -> [B, S, S, 3].

  The occluder of crop i comes from crop i + K (another identity of the batch).
  """
  keys = jax.random.split(key, crops.shape[0])
  others = jnp.roll(crops, per_id, axis=0)
  return jax.vmap(functools.partial(augment_one, cfg=cfg, size=size, margin=margin))(
      keys, crops, others)


# --------------------------------------------------------------------------------------------
# Loss


def init_head(cfg: LossConfig) -> dict[str, jax.Array]:
  """The logistic's log w and b, initialised to w = init_scale, -b / w = init_threshold."""
  return {"log_scale": jnp.asarray(math.log(cfg.init_scale), jnp.float32),
          "bias": jnp.asarray(-cfg.init_scale * cfg.init_threshold, jnp.float32)}


def pair_loss(cfg: LossConfig, head, sim, labels):
  """The pair loss on the [B, B] similarity matrix of a batch.

  Args:
    cfg: loss settings.
    head: {"log_scale", "bias"} of the logistic.
    sim: [B, B] s_ij = sum f (eq. 4).
    labels: [B] identities.

  Returns:
    (loss, aux) with the mean positive / negative similarity, the fraction of pairs on the
    wrong side of the boundary (logistic) and the logistic's w and threshold -b / w.
  """
  b = sim.shape[0]
  eye = jnp.eye(b, dtype=bool)
  same = (labels[:, None] == labels[None, :]) & ~eye
  diff = labels[:, None] != labels[None, :]
  n_pos, n_neg = jnp.maximum(same.sum(), 1), jnp.maximum(diff.sum(), 1)
  w = jnp.exp(head["log_scale"])
  z = w * sim + head["bias"]
  aux = {"pos_sim": jnp.sum(jnp.where(same, sim, 0)) / n_pos,
         "neg_sim": jnp.sum(jnp.where(diff, sim, 0)) / n_neg,
         "scale": w, "threshold": -head["bias"] / w,
         "pair_err": 0.5 * (jnp.sum(same & (z < 0)) / n_pos + jnp.sum(diff & (z >= 0)) / n_neg)}
  if cfg.kind == "logistic":
    loss = 0.5 * (jnp.sum(jnp.where(same, jax.nn.softplus(-z), 0)) / n_pos
                  + jnp.sum(jnp.where(diff, jax.nn.softplus(z), 0)) / n_neg)
  else:  # batch-hard triplet: hardest positive vs hardest negative of each anchor
    hard_pos = jnp.min(jnp.where(same, sim, jnp.inf), axis=1)
    hard_neg = jnp.max(jnp.where(diff, sim, -jnp.inf), axis=1)
    ok = same.any(axis=1) & diff.any(axis=1)
    per = jax.nn.relu(cfg.triplet_margin + hard_neg - hard_pos)
    loss = jnp.sum(jnp.where(ok, per, 0)) / jnp.maximum(ok.sum(), 1)
  return loss, aux


# --------------------------------------------------------------------------------------------
# Steps


def make_optimizer(cfg: OptimConfig, num_steps: int) -> optax.GradientTransformation:
  return train_motion.make_optimizer(cfg, num_steps)


def batch_loss(config: TrainConfig, params, crops, labels):
  """Forward + loss of augmented crops [B, S, S, 3] float32."""
  templates = siamese.embed(params["net"], config.model, crops)
  sim = siamese.pairwise_similarity(config.model, templates, templates)
  return pair_loss(config.loss, params["head"], sim, labels)


def train_step(config: TrainConfig, state: TrainState, batch):
  """ONE training step: augmentation, forward, pair loss, gradient and AdamW update.

  Args:
    batch: {"crops": [B, S0, S0, 3] uint8 stored crops, "labels": [B] int32 identities}.
  """
  optimizer = make_optimizer(config.optim, config.num_steps)
  key = jax.random.fold_in(jax.random.key(config.seed), state.step)
  x = augment(key, batch["crops"], config.augment, config.model.crop_size, config.data.margin,
              config.per_id)

  def loss_fn(params):
    return batch_loss(config, params, x, batch["labels"])

  (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
  updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
  params = optax.apply_updates(state.params, updates)
  grad_norm = optax.global_norm(grads)
  finite = jnp.isfinite(loss) & jnp.isfinite(grad_norm)
  bad = jnp.where((state.bad_step < 0) & ~finite, state.step, state.bad_step)
  lr = train_motion.learning_rate_schedule(config.optim, config.num_steps)(state.step)
  metrics = {"loss": loss, **aux, "grad_norm": grad_norm,
             "param_norm": optax.global_norm(params["net"]), "lr": lr}
  return TrainState(step=state.step + 1, params=params, opt_state=opt_state,
                    bad_step=bad), metrics


@functools.lru_cache(maxsize=16)
def _compiled_steps(config: TrainConfig, devices: tuple):
  """The jitted train step and embed for one (config, devices), built once per process."""
  mesh = Mesh(np.asarray(devices), ("data",))
  replicated = NamedSharding(mesh, PartitionSpec())
  data = NamedSharding(mesh, PartitionSpec("data"))
  train = jax.jit(functools.partial(train_step, config), in_shardings=(replicated, data),
                  out_shardings=(replicated, replicated), donate_argnums=0)
  embed = jax.jit(lambda params, crops: siamese.embed(params, config.model, crops))
  return mesh, replicated, data, train, embed


class Trainer:
  """The jitted steps of a config on a data-parallel mesh (batch sharded, state replicated)."""

  def __init__(self, config: TrainConfig, devices=None):
    self.config = config
    devices = tuple(jax.devices() if devices is None else devices)
    if config.batch_size % len(devices):
      raise InputError(f"batch size {config.batch_size} (num_ids * per_id) is not divisible "
                       f"by the {len(devices)} devices")
    (self.mesh, self.replicated, self.data_sharding, self.train_step,
     self.embed) = _compiled_steps(config, devices)
    self.optimizer = make_optimizer(config.optim, config.num_steps)

  def init_state(self, key: jax.Array) -> TrainState:
    params = {"net": siamese.init_params(self.config.model, key),
              "head": init_head(self.config.loss)}
    return TrainState(step=jnp.zeros((), jnp.int32), params=params,
                      opt_state=self.optimizer.init(params), bad_step=-jnp.ones((), jnp.int32))

  def abstract_state(self) -> TrainState:
    shapes = jax.eval_shape(self.init_state, jax.random.key(0))
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype,
                                                       sharding=self.replicated), shapes)

  def put_batch(self, batch: dict[str, np.ndarray]):
    return jax.device_put(batch, self.data_sharding)

  def templates(self, params, crops: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Unaugmented templates of [N, S, S, 3] crops, in fixed-size chunks (one compile)."""
    return embed_all(self.embed, params, crops, chunk)


def embed_all(embed_fn, params, crops: np.ndarray, chunk: int = 256) -> np.ndarray:
  """``embed_fn(params, crops)`` over [N, S, S, 3] crops in chunks padded to ``chunk``."""
  n = len(crops)
  out = []
  for i in range(0, max(n, 1), chunk):
    part = crops[i:i + chunk]
    pad = chunk - len(part)
    if pad:
      part = np.concatenate([part, np.zeros((pad,) + crops.shape[1:], crops.dtype)])
    out.append(np.asarray(jax.device_get(embed_fn(params, part)))[:chunk - pad])
  return np.concatenate(out)[:n]


# --------------------------------------------------------------------------------------------
# Verification metrics


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
  """Area under the ROC curve (ties count half): P(score of a positive > score of a negative)."""
  scores = np.asarray(scores, np.float64)
  labels = np.asarray(labels, bool)
  n_pos, n_neg = int(labels.sum()), int((~labels).sum())
  if n_pos == 0 or n_neg == 0:
    raise InputError("roc_auc needs positives and negatives")
  order = np.argsort(scores, kind="mergesort")
  ranks = np.empty(len(scores))
  s = scores[order]
  # Average ranks over ties.
  bounds = np.concatenate([[0], np.nonzero(np.diff(s))[0] + 1, [len(s)]])
  for a, b in zip(bounds[:-1], bounds[1:]):
    ranks[order[a:b]] = 0.5 * (a + b - 1) + 1
  return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def tmr_at_fmr(scores: np.ndarray, labels: np.ndarray, fmr: float = 0.01) -> tuple[float, float]:
  """True-match rate at the threshold that lets at most ``fmr`` of the negatives through.

  Returns:
    (TMR, threshold): pairs with score > threshold are accepted.
  """
  scores = np.asarray(scores, np.float64)
  labels = np.asarray(labels, bool)
  neg = np.sort(scores[~labels])[::-1]
  k = int(math.floor(fmr * len(neg)))  # negatives allowed above the threshold
  thr = neg[k] if k < len(neg) else -np.inf
  return float(np.mean(scores[labels] > thr)), float(thr)


def verification_metrics(scores: np.ndarray, labels: np.ndarray) -> dict[str, float]:
  tmr, thr = tmr_at_fmr(scores, labels, 0.01)
  return {"auc": roc_auc(scores, labels), "tmr_at_1pct_fmr": tmr, "threshold_1pct": thr,
          "num_pos": int(np.sum(labels)), "num_neg": int(np.sum(~np.asarray(labels, bool)))}


def pair_scores(config: siamese.SiameseConfig, templates: np.ndarray,
                pairs: np.ndarray) -> np.ndarray:
  """``sum f`` of the listed pairs of templates [N, h, w, c]."""
  one = jax.jit(jax.vmap(lambda a, b: jnp.sum(siamese.xcorr(a, b, config.xcorr_radius))))
  out = []
  for i in range(0, len(pairs), 4096):
    p = pairs[i:i + 4096]
    out.append(np.asarray(one(templates[p[:, 0]], templates[p[:, 1]])))
  return np.concatenate(out) if out else np.zeros(0)


# --------------------------------------------------------------------------------------------
# The run


def calibrated_config(config: TrainConfig, head) -> siamese.SiameseConfig:
  """The model config with eq. 4's A, k and max_cost from the trained logistic (module doc).

  Logistic: k = w, A = exp(-b), max_cost = 1 (even odds). The triplet loss learns no scale or
  boundary, so the model config's own A, k and max_cost are kept.
  """
  if config.loss.kind != "logistic":
    return config.model
  head = jax.device_get(head)
  w, b = float(np.exp(head["log_scale"])), float(head["bias"])
  return dataclasses.replace(config.model, amplitude=math.exp(-b), rate=w, max_cost=1.0)


def plot_metrics(workdir: str | os.PathLike) -> Path | None:
  """``training_curves.png`` of the Siamese metrics (matplotlib; skipped when missing)."""
  try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
  except ImportError:
    log.warning("matplotlib is not installed: skipping training_curves.png")
    return None
  rows = train_motion.read_metrics(workdir)
  panels = [("loss", ["loss"]), ("similarity", ["pos_sim", "neg_sim", "threshold"]),
            ("val verification", ["val_auc", "val_tmr_at_1pct_fmr"]),
            ("pair error", ["pair_err"]), ("grad norm", ["grad_norm"]), ("learning rate", ["lr"])]
  fig, axes = plt.subplots(2, 3, figsize=(12, 6))
  for ax, (title, keys) in zip(axes.flat, panels):
    for k in keys:
      pts = [(r["step"], r[k]) for r in rows if k in r]
      if pts:
        ax.plot(*zip(*pts), label=k, marker="." if k.startswith("val") else None)
    ax.set_title(title)
    ax.set_xlabel("step")
    ax.legend(fontsize=8)
    if title in ("loss", "grad norm"):
      ax.set_yscale("log")
  fig.tight_layout()
  out = Path(workdir) / "training_curves.png"
  fig.savefig(out, dpi=80)
  plt.close(fig)
  return out


def train(config: TrainConfig, workdir: str | os.PathLike, train_set: reid.CropSet,
          val_set: reid.CropSet | None = None, *, stop_after: int | None = None,
          devices=None) -> tuple[Any, dict]:
  """Trains (or resumes) in ``workdir``.

  Args:
    config: the run's config.
    workdir: holds config.json, metrics.jsonl, checkpoints/, training_curves.png.
    train_set: training crops (stored with ``config.data.margin``).
    val_set: held-out crops for the periodic val AUC (monitoring only).
    stop_after: stop (after checkpointing) once this many steps are done; rerun to continue.
    devices: devices of the data-parallel mesh (default: all local devices).

  Returns:
    (params {"net", "head"} on the host, summary: steps, seconds, last metrics).
  """
  workdir = Path(workdir)
  trainer = Trainer(config, devices)
  sampler = reid.PKSampler(train_set, config.data.source_weights, config.num_ids,
                           config.per_id, config.groups, config.seed)
  val = None
  if val_set is not None and len(val_set):
    pairs, labels = reid.verification_pairs(val_set, config.val_pairs, config.val_pairs,
                                            seed=config.seed)
    if labels.any() and (~labels).any():
      val = (val_set.centre(config.model.crop_size), pairs, labels)
  mngr = train_motion.checkpoint_manager(workdir, config)
  writer = train_motion.MetricWriter(workdir, config, mngr.latest_step() or 0)
  state = train_motion.restore_or_init(mngr, trainer, jax.random.key(config.seed))
  start = int(jax.device_get(state.step))
  end = config.num_steps if stop_after is None else min(stop_after, config.num_steps)

  def next_batch(step):
    idx = sampler.indices(step)
    return trainer.put_batch({"crops": train_set.crops[idx],
                              "labels": train_set.ids[idx].astype(np.int32)})

  def evaluate(st):
    m = verification_metrics(pair_scores(config.model, trainer.templates(st.params["net"],
                                                                         val[0]), val[1]), val[2])
    return {"auc": m["auc"], "tmr_at_1pct_fmr": m["tmr_at_1pct_fmr"]}

  state, t0 = train_motion.run_steps(config, mngr, writer, state, start, end, next_batch,
                                     trainer.train_step, None if val is None else evaluate)
  return train_motion.finish_run(mngr, state, workdir, t0, plot_metrics)


def provenance(config: TrainConfig, train_set: reid.CropSet, steps: int) -> dict:
  """What the weights were trained on, for the exported JSON."""
  per_seq = {name: int(np.sum(train_set.seq == i)) for i, name in enumerate(train_set.seq_names)}
  return {"config": config.name, "steps": steps, "seed": config.seed,
          "loss": config.loss.kind, "trained_on": config.data.describe(),
          "num_crops": len(train_set), "num_identities": train_set.num_ids,
          "crops_per_sequence": per_seq,
          "never_seen": "every sequence not listed in trained_on"}


def train_and_export(config: TrainConfig, workdir: str | os.PathLike,
                     data_root: str | os.PathLike | None = None, *,
                     stop_after: int | None = None) -> dict:
  """Builds the crop sets, trains (resuming if possible), writes ``<workdir>/siamese.*``.

  Returns:
    summary dict (training summary, data counts, wall seconds).
  """
  workdir = Path(workdir)
  t0 = time.perf_counter()
  train_set = reid.build_crop_set(config.data, config.model.crop_size, data_root)
  val_set = reid.build_crop_set(config.val_data, config.model.crop_size, data_root)
  data_s = time.perf_counter() - t0
  log.info("data: %d crops of %d identities in %d sequences; val %d crops (%.1f s)",
           len(train_set), train_set.num_ids, len(train_set.seq_names), len(val_set), data_s)
  params, summary = train(config, workdir, train_set, val_set, stop_after=stop_after)
  model = calibrated_config(config, params["head"])
  siamese.save_weights(workdir / "siamese", params["net"], model,
                       provenance(config, train_set, summary["steps"]))
  summary.update({"data_seconds": data_s, "num_crops": len(train_set),
                  "num_identities": train_set.num_ids,
                  "model": json.loads(siamese.config_to_json(model)),
                  "wall_seconds": time.perf_counter() - t0})
  return summary
