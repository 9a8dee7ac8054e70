"""Training the 2D LSTM motion model: one jitted step, Orbax resume, JSONL metrics.

``train_and_evaluate(config, workdir)`` loads the gt tracklets of the training sequences, cuts
them into windows, resolves data-driven anchors, trains, exports the weights
(``<workdir>/lstm_2d.msgpack`` + ``.json``) and evaluates next-frame prediction on the held-out
sequences (:mod:`mot_jax.eval.prediction`). Rerunning the same command resumes from the last
checkpoint in ``<workdir>/checkpoints``; the batch of step k and its augmentation key depend only
on (seed, k), so a resumed run reproduces the uninterrupted one.

Data parallel: the batch is sharded along the 'data' axis of a mesh over all local devices,
the train state is replicated; XLA inserts the gradient all-reduce.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mot_jax import config_utils
from mot_jax.data import tracklets
from mot_jax.motion import lstm
from mot_jax.errors import InputError

log = logging.getLogger(__name__)

# Fields that may change between a run and its resumption (cadence and length only; a new
# num_steps re-spans the cosine schedule from the resumed step on).
RESUMABLE_FIELDS = ("num_steps", "log_every", "eval_every", "checkpoint_every", "max_to_keep")


@dataclasses.dataclass(frozen=True)
class OptimConfig:
  """AdamW with linear warmup and cosine decay, global-norm clipping."""
  learning_rate: float = 3e-3
  end_lr_fraction: float = 0.05
  warmup_steps: int = 100
  weight_decay: float = 1e-4
  grad_clip: float = 1.0


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Everything one training run depends on (the workdir's config.json)."""
  model: lstm.LSTMConfig = lstm.LSTMConfig()
  loss: lstm.LossConfig = lstm.LossConfig()
  data: tracklets.DataConfig = tracklets.DataConfig()
  optim: OptimConfig = OptimConfig()
  seed: int = 0
  batch_size: int = 256
  num_steps: int = 3000
  log_every: int = 50
  eval_every: int = 500
  checkpoint_every: int = 500
  max_to_keep: int = 2
  eval_windows: int = 2048  # fixed subset of held-out windows for the periodic val loss


@flax.struct.dataclass
class TrainState:
  step: jax.Array  # [] int32, steps done
  params: Any
  opt_state: Any
  bad_step: jax.Array  # [] int32: first step with a non-finite loss or gradient, -1 if none


def make_optimizer(cfg: OptimConfig, num_steps: int) -> optax.GradientTransformation:
  schedule = learning_rate_schedule(cfg, num_steps)
  return optax.chain(optax.clip_by_global_norm(cfg.grad_clip),
                     optax.adamw(schedule, weight_decay=cfg.weight_decay))


def learning_rate_schedule(cfg: OptimConfig, num_steps: int):
  """Linear warmup from 0 over warmup_steps (none when 0), then cosine decay to the end."""
  end = cfg.learning_rate * cfg.end_lr_fraction
  if cfg.warmup_steps <= 0:
    return optax.cosine_decay_schedule(cfg.learning_rate, max(num_steps, 1),
                                       alpha=cfg.end_lr_fraction)
  return optax.warmup_cosine_decay_schedule(0.0, cfg.learning_rate, cfg.warmup_steps,
                                            max(num_steps, cfg.warmup_steps + 1), end_value=end)


def window_loss(config: TrainConfig, model_cfg: lstm.LSTMConfig, params, batch, obs, conf,
                missed):
  """Eq. 3 over a batch of windows, the predictions coming from :func:`lstm.rollout`.

  Args:
    batch: {"boxes" [B, L + 1, 4] true boxes, "valid" [B, L + 1], "image_size" [B, 2]}.
    obs, conf, missed: [B, L + 1, (4)] observations (see ``tracklets.augment``).

  Returns:
    (loss, aux) as :func:`lstm.motion_loss`, plus "mae" (mean |point - target| in scaled
    units over valid steps and parameters).
  """
  run = jax.vmap(functools.partial(lstm.rollout, model_cfg), in_axes=(None, 0, 0, 0, 0))
  out = run(params, obs, conf, missed, batch["image_size"])
  size = batch["image_size"][:, None, :]
  tgt = jax.lax.stop_gradient(
      lstm.targets(model_cfg, out["last_box"][:, :-1], batch["boxes"][:, 1:], size))
  weight = batch["valid"][:, 1:]
  logits, reg = out["logits"][:, :-1], out["reg"][:, :-1]
  loss, aux = lstm.motion_loss(config.loss, model_cfg.anchor_array(), logits, reg, tgt, weight)
  point = lstm.decode(model_cfg, logits, reg)["point"]
  err = jnp.mean(jnp.abs(point - tgt), axis=-1)
  aux["mae"] = jnp.sum(err * weight) / jnp.maximum(jnp.sum(weight), 1)
  return loss, aux


def clean_observations(batch):
  """Exact observations: the true boxes, confidence 1, nothing missed (the val setting)."""
  b, n = batch["valid"].shape
  return batch["boxes"], jnp.ones((b, n), jnp.float32), jnp.zeros((b, n), bool)


def train_step(config: TrainConfig, model_cfg: lstm.LSTMConfig, state: TrainState, batch):
  """ONE training step: augmentation, forward, loss (eq. 3), gradient and AdamW update.

  The augmentation key is fold_in(key(seed), step), so step k is the same in every run.
  """
  optimizer = make_optimizer(config.optim, config.num_steps)
  key = jax.random.fold_in(jax.random.key(config.seed), state.step)
  obs, conf, missed = tracklets.augment(key, batch["boxes"], config.data)

  def loss_fn(params):
    return window_loss(config, model_cfg, params, batch, obs, conf, missed)

  (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params)
  updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
  params = optax.apply_updates(state.params, updates)
  grad_norm = optax.global_norm(grads)
  finite = jnp.isfinite(loss) & jnp.isfinite(grad_norm)
  bad = jnp.where((state.bad_step < 0) & ~finite, state.step, state.bad_step)
  lr = learning_rate_schedule(config.optim, config.num_steps)(state.step)
  metrics = {"loss": loss, **aux, "grad_norm": grad_norm,
             "param_norm": optax.global_norm(params), "lr": lr}
  return TrainState(step=state.step + 1, params=params, opt_state=opt_state,
                    bad_step=bad), metrics


def eval_step(config: TrainConfig, model_cfg: lstm.LSTMConfig, params, batch):
  """The loss on clean observations (no augmentation): the held-out curve."""
  obs, conf, missed = clean_observations(batch)
  loss, aux = window_loss(config, model_cfg, params, batch, obs, conf, missed)
  return {"loss": loss, **aux}


@functools.lru_cache(maxsize=16)
def _compiled_steps(config: TrainConfig, model_cfg: lstm.LSTMConfig, devices: tuple):
  """The jitted steps for one (config, model, devices), built once per process.

  Cached so that every Trainer of the same setting (a resumed run, tests) reuses one
  compilation instead of jitting a fresh bound method.
  """
  return data_parallel_steps(functools.partial(train_step, config, model_cfg),
                             functools.partial(eval_step, config, model_cfg), devices)


def data_parallel_steps(train_fn, eval_fn, devices: tuple):
  """A 1-D ``data`` mesh over ``devices`` and the jitted steps on it: ``train_fn(state,
  batch) -> (state, metrics)`` with the state replicated (and donated) and the batch sharded,
  ``eval_fn(params, batch) -> metrics`` likewise. Shared by the three trainers.

  Returns:
    (mesh, replicated sharding, data sharding, jitted train, jitted eval).
  """
  mesh = Mesh(np.asarray(devices), ("data",))
  replicated = NamedSharding(mesh, PartitionSpec())
  data = NamedSharding(mesh, PartitionSpec("data"))
  train = jax.jit(train_fn, in_shardings=(replicated, data),
                  out_shardings=(replicated, replicated), donate_argnums=0)
  evaluate = jax.jit(eval_fn, in_shardings=(replicated, data), out_shardings=replicated)
  return mesh, replicated, data, train, evaluate


class Trainer:
  """The jitted train/eval steps of a config on a data-parallel mesh, and state helpers."""

  def __init__(self, config: TrainConfig, model_cfg: lstm.LSTMConfig, devices=None):
    self.config = config
    self.model_cfg = model_cfg
    # All devices of all processes: under jax.distributed the mesh spans the hosts.
    devices = tuple(jax.devices() if devices is None else devices)
    if config.batch_size % len(devices):
      raise InputError(f"batch_size {config.batch_size} is not divisible by the "
                       f"{len(devices)} devices")
    (self.mesh, self.replicated, self.data_sharding, self.train_step,
     self.eval_step) = _compiled_steps(config, model_cfg, devices)
    self.optimizer = make_optimizer(config.optim, config.num_steps)

  def init_state(self, key: jax.Array) -> TrainState:
    params = lstm.init_params(self.model_cfg, key)
    return TrainState(step=jnp.zeros((), jnp.int32), params=params,
                      opt_state=self.optimizer.init(params), bad_step=-jnp.ones((), jnp.int32))

  def abstract_state(self) -> TrainState:
    """The state's shapes, dtypes and (replicated) shardings, for Orbax restore."""
    shapes = jax.eval_shape(self.init_state, jax.random.key(0))
    return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype,
                                                       sharding=self.replicated), shapes)

  def put_batch(self, batch: dict[str, np.ndarray]):
    """The global batch as arrays sharded over the mesh's 'data' axis.

    Under jax.distributed every process draws the same global batch (the sampler is
    deterministic in the step) and contributes its contiguous slice of it.
    """
    if jax.process_count() == 1:
      return jax.device_put(batch, self.data_sharding)
    n, i = jax.process_count(), jax.process_index()

    def local(x):
      per = x.shape[0] // n
      return jax.make_array_from_process_local_data(self.data_sharding,
                                                    x[i * per:(i + 1) * per], x.shape)

    return jax.tree.map(local, batch)


class MetricWriter:
  """One metric writer: ``config.json`` and ``metrics.jsonl`` (one JSON object a line).

  Raises on a non-finite value, naming the step and the metric.
  """

  def __init__(self, workdir: str | os.PathLike, config: TrainConfig, resume_step: int):
    self.workdir = Path(workdir)
    self.workdir.mkdir(parents=True, exist_ok=True)
    cfg_path = self.workdir / "config.json"
    new = json.loads(json.dumps(config_utils.to_dict(config)))  # tuples -> lists, as on disk
    if resume_step > 0:
      check_resumable(self.workdir, config)
    cfg_path.write_text(json.dumps(new, indent=2) + "\n")
    self.path = self.workdir / "metrics.jsonl"
    # Drop lines written after the checkpoint we resume from (an interrupted run's tail).
    if self.path.exists():
      keep = [l for l in self.path.read_text().splitlines()
              if l.strip() and json.loads(l)["step"] <= resume_step]
      self.path.write_text("".join(l + "\n" for l in keep))

  def write(self, step: int, metrics: dict[str, Any]) -> None:
    row = {"step": int(step)}
    for k, v in metrics.items():
      v = float(v)
      if not math.isfinite(v):
        raise FloatingPointError(f"step {step}: metric {k!r} is {v}")
      row[k] = v
    with self.path.open("a") as f:
      f.write(json.dumps(row) + "\n")


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
  if not isinstance(d, dict):
    return {prefix[:-1]: d}
  out = {}
  for k, v in d.items():
    out.update(_flat(v, f"{prefix}{k}."))
  return out


def has_checkpoint(workdir: str | os.PathLike) -> bool:
  """Whether ``workdir/checkpoints`` holds a step (Orbax names step folders by number)."""
  ckpt = Path(workdir) / "checkpoints"
  return ckpt.is_dir() and any(p.name.isdigit() for p in ckpt.iterdir())


def check_resumable(workdir: str | os.PathLike, config: TrainConfig) -> None:
  """Checks that a workdir's run can resume under ``config``.

  Raises:
    DataFormatError: ``config.json`` is missing or not JSON.
    ValueError: a field other than :data:`RESUMABLE_FIELDS` differs (each named, with the
      workdir's value and the new one). A field the workdir's config.json lacks (it was
      written before the field existed) counts as the field's default: a run resumes under
      a config that leaves such a field at its default.
  """
  from mot_jax.errors import DataFormatError
  path = Path(workdir) / "config.json"
  try:
    old = _flat(json.loads(path.read_text()))
  except FileNotFoundError:
    raise DataFormatError(path, None, "file not found (the workdir has checkpoints but no "
                          "config.json: use a new --workdir)") from None
  except json.JSONDecodeError as e:
    raise DataFormatError(path, e.lineno, f"expected JSON ({e.msg})") from None
  new = _flat(json.loads(json.dumps(config_utils.to_dict(config))))
  defaults = _flat(json.loads(json.dumps(config_utils.to_dict(type(config)()))))
  for k in set(new) - set(old):
    if k in defaults and new[k] == defaults[k]:
      old[k] = new[k]
  diff = sorted(k for k in set(old) | set(new)
                if k.split(".")[0] not in RESUMABLE_FIELDS and old.get(k) != new.get(k))
  if diff:
    shown = ", ".join(f"{k} {old.get(k)!r} -> {new.get(k)!r}" for k in diff[:4])
    more = f" and {len(diff) - 4} more" if len(diff) > 4 else ""
    raise InputError(f"{workdir} holds a run with a different config ({shown}{more}): use a new "
                     "--workdir, or the same settings to resume (only "
                     f"{', '.join(RESUMABLE_FIELDS)} may change)")


def read_metrics(workdir: str | os.PathLike) -> list[dict]:
  path = Path(workdir) / "metrics.jsonl"
  return [json.loads(l) for l in path.read_text().splitlines() if l.strip()]


def plot_metrics(workdir: str | os.PathLike) -> Path | None:
  """Draws ``training_curves.png`` from metrics.jsonl.

  Uses matplotlib (a declared dependency); where it is missing the plot is skipped (logged).
  """
  try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
  except ImportError:
    log.warning("matplotlib is not installed: skipping training_curves.png")
    return None
  rows = read_metrics(workdir)
  panels = [("loss", ["loss", "val_loss"]), ("MAE (scaled)", ["mae", "val_mae"]),
            ("bin accuracy", ["bin_acc", "val_bin_acc"]), ("grad norm", ["grad_norm"]),
            ("param norm", ["param_norm"]), ("learning rate", ["lr"])]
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


def checkpoint_manager(workdir: str | os.PathLike, config: TrainConfig) -> ocp.CheckpointManager:
  return ocp.CheckpointManager(
      Path(workdir).absolute() / "checkpoints",
      options=ocp.CheckpointManagerOptions(max_to_keep=config.max_to_keep, create=True))


def restore_or_init(mngr: ocp.CheckpointManager, trainer: Trainer, key: jax.Array) -> TrainState:
  """The latest checkpoint restored into the abstract state, or a fresh state."""
  step = mngr.latest_step()
  if step is None:
    return jax.device_put(trainer.init_state(key), trainer.replicated)
  state = mngr.restore(step, args=ocp.args.StandardRestore(trainer.abstract_state()))
  log.info("resumed from checkpoint step %d", step)
  return state


def _mean_metrics(rows: list[dict]) -> dict[str, float]:
  return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


@contextlib.contextmanager
def _ctrl_c_as_flag():
  """Within the block, the first Ctrl-C (SIGINT) sets the yielded event instead of raising
  (a KeyboardInterrupt raised inside a JAX or garbage-collector callback is swallowed by
  Python, and training would run on); a second one raises at once. Main thread only."""
  flag = threading.Event()
  if threading.current_thread() is not threading.main_thread():
    yield flag
    return

  def handler(signum, frame):
    if flag.is_set():
      raise KeyboardInterrupt
    flag.set()
    log.warning("Ctrl-C: finishing this step and saving a checkpoint (Ctrl-C again to stop now)")

  previous = signal.signal(signal.SIGINT, handler)
  try:
    yield flag
  finally:
    signal.signal(signal.SIGINT, previous)


def run_steps(config, mngr: ocp.CheckpointManager, writer: MetricWriter, state, start: int,
              end: int, next_batch: Callable[[int], Any], train_step: Callable,
              evaluate: Callable[[Any], dict] | None = None,
              log_keys: tuple[str, ...] | None = None):
  """The step loop of the three trainers: steps ``start .. end``; every ``log_every`` steps
  (and at each checkpoint) the mean of the step metrics, plus ``val_*`` from
  ``evaluate(state)`` every ``eval_every``, goes to ``writer``; a checkpoint every
  ``checkpoint_every`` steps and at ``end``.

  Ctrl-C finishes the running step, writes its metrics, checkpoints it and raises
  KeyboardInterrupt: rerunning the same command resumes from that step.

  Raises:
    FloatingPointError: a non-finite loss or gradient (the state's ``bad_step`` >= 0).
  Returns:
    (the final state, the loop's start time for :func:`finish_run`).
  """
  pending = []
  t0 = time.perf_counter()
  with _ctrl_c_as_flag() as stop:
    for step in range(start, end):
      state, metrics = train_step(state, next_batch(step))
      pending.append(metrics)
      done = step + 1
      stopping = stop.is_set()
      save = done % config.checkpoint_every == 0 or done == end or stopping
      if done % config.log_every == 0 or save:
        rows, bad = jax.device_get((pending, state.bad_step))
        pending = []
        if bad >= 0:
          raise FloatingPointError(f"non-finite loss or gradient at step {int(bad)}")
        row = _mean_metrics(rows)
        if evaluate is not None and (done % config.eval_every == 0 or done == end):
          row.update({f"val_{k}": float(v) for k, v in evaluate(state).items()})
        row["steps_per_s"] = (done - start) / (time.perf_counter() - t0)
        writer.write(done, row)
        keys = [k for k in (log_keys or row) if k in row]
        log.info("step %d: %s", done, " ".join(f"{k}={row[k]:.4g}" for k in keys))
      if save:
        mngr.save(done, args=ocp.args.StandardSave(state))
      if stopping:
        mngr.wait_until_finished()
        log.warning("interrupted after step %d: checkpoint saved; rerun the same command to "
                    "resume", done)
        raise KeyboardInterrupt
  return state, t0


def train(config: TrainConfig, model_cfg: lstm.LSTMConfig, workdir: str | os.PathLike,
          train_windows: tracklets.Windows, val_windows: tracklets.Windows | None = None, *,
          stop_after: int | None = None, devices=None) -> tuple[Any, dict]:
  """Trains (or resumes) in ``workdir``.

  Args:
    config: the run's config.
    model_cfg: the model config with anchors resolved.
    workdir: holds config.json, metrics.jsonl, checkpoints/, training_curves.png.
    train_windows: training windows.
    val_windows: held-out windows for the periodic val loss (clean observations).
    stop_after: stop (after checkpointing) once this many steps are done: simulates an
      interruption; rerunning without it continues.
    devices: devices of the data-parallel mesh (default: all local devices).

  Returns:
    (params on the host, summary dict: steps, seconds, last train/val metrics).
  """
  workdir = Path(workdir)
  trainer = Trainer(config, model_cfg, devices)
  sampler = tracklets.WindowSampler(train_windows, config.data.source_weights, config.seed)
  val_batch = None
  if val_windows is not None:
    n_dev = trainer.mesh.devices.size
    n = min(config.eval_windows, len(val_windows)) // n_dev * n_dev
    idx = np.random.default_rng(config.seed).permutation(len(val_windows))[:n]
    val_batch = trainer.put_batch(val_windows.take(idx)) if n else None
  mngr = checkpoint_manager(workdir, config)
  # The writer checks config.json against this config before anything is restored.
  writer = MetricWriter(workdir, config, mngr.latest_step() or 0)
  state = restore_or_init(mngr, trainer, jax.random.key(config.seed))
  start = int(jax.device_get(state.step))
  (workdir / "model_config.json").write_text(lstm.config_to_json(model_cfg) + "\n")
  end = config.num_steps if stop_after is None else min(stop_after, config.num_steps)
  evaluate = None
  if val_batch is not None:
    evaluate = lambda st: jax.device_get(trainer.eval_step(st.params, val_batch))  # noqa: E731
  state, t0 = run_steps(
      config, mngr, writer, state, start, end,
      lambda step: trainer.put_batch(sampler.batch(step, config.batch_size)), trainer.train_step,
      evaluate)
  return finish_run(mngr, state, workdir, t0, plot_metrics)


def finish_run(mngr: ocp.CheckpointManager, state, workdir, t0: float, plot) -> tuple[Any, dict]:
  """The end of a training run, shared by the three trainers: waits for the checkpoints,
  plots the metrics log (``plot(workdir)``) and returns (params on the host, summary)."""
  mngr.wait_until_finished()
  mngr.close()
  seconds = time.perf_counter() - t0
  rows = read_metrics(workdir)
  if rows:
    plot(workdir)
  summary = {"steps": int(jax.device_get(state.step)), "seconds_this_run": seconds,
             "last": rows[-1] if rows else {}}
  return jax.device_get(state.params), summary


def build_model_config(config: TrainConfig, train_windows: tracklets.Windows,
                       num_windows: int = 20000) -> lstm.LSTMConfig:
  """The model config with data-driven anchors resolved from the training deltas.

  The deltas come from windows drawn by the training sampler (its source weights), so the
  anchors fit the mixture the model is trained on, not the largest sequence.
  """
  if config.model.anchor_mode == "fixed":
    return config.model
  sampler = tracklets.WindowSampler(train_windows, config.data.source_weights, config.seed)
  # A stream of its own (training batches use default_rng([seed, step])).
  idx = sampler.draw(np.random.default_rng([config.seed, 1, 0]), num_windows)
  sub = dataclasses.replace(train_windows, boxes=train_windows.boxes[idx],
                            valid=train_windows.valid[idx],
                            image_size=train_windows.image_size[idx],
                            source=train_windows.source[idx])
  return lstm.resolve_anchors(config.model, tracklets.true_deltas(sub, config.model.delta_norm))


def train_and_evaluate(config: TrainConfig, workdir: str | os.PathLike,
                       data_root: str | os.PathLike | None = None, *,
                       stop_after: int | None = None, evaluate: bool = True) -> dict:
  """Loads the gt tracklets, trains (resuming if possible), exports and evaluates.

  Returns:
    summary dict (training summary, and the held-out evaluation when ``evaluate``).
  """
  workdir = Path(workdir)
  if workdir.exists() and not workdir.is_dir():
    raise InputError(f"{workdir}: expected a workdir folder, got a file")
  if has_checkpoint(workdir):  # before the data is loaded: a changed config fails at once
    check_resumable(workdir, config)
  t0 = time.perf_counter()
  train_tr = tracklets.load_tracklets(data_root, config.data, "train")
  val_tr = tracklets.load_tracklets(data_root, config.data, "val")
  d = config.data
  train_w = tracklets.make_windows(train_tr, d.window_len, d.window_stride)
  val_w = tracklets.make_windows(val_tr, d.window_len, d.window_len)
  model_cfg = build_model_config(config, train_w)
  log.info("data: %d training windows %s, %d held-out windows (%.1f s)", len(train_w),
           dict(zip(train_w.sources, np.bincount(train_w.source).tolist())), len(val_w),
           time.perf_counter() - t0)
  params, summary = train(config, model_cfg, workdir, train_w, val_w, stop_after=stop_after)
  lstm.save_weights(workdir / "lstm_2d", params, model_cfg)
  if evaluate and summary["steps"] >= config.num_steps:
    from mot_jax.eval import prediction as predict_eval
    results = predict_eval.evaluate(params, model_cfg, val_tr)
    (workdir / "eval.json").write_text(json.dumps(results, indent=2) + "\n")
    (workdir / "eval.md").write_text(predict_eval.markdown_table(results) + "\n")
    summary["eval"] = results
  summary["wall_seconds"] = time.perf_counter() - t0
  return summary
