"""The work of one cell, run in a worker process (local pool or Ray): plain arguments in, a
plain result out; the driver writes the cache.

A worker keeps the trackers it built (a few, by config), so the cells of one config on
different sequences reuse the compiled steps; JAX's persistent compilation cache
(:func:`mot_jax.cpu_affinity.setup_process`) serves the first build of each config.
"""

from __future__ import annotations

import collections
import tempfile
import time
from pathlib import Path

_STATE = {"ready": False, "claim": None, "trackers": collections.OrderedDict()}
_MAX_TRACKERS = 4  # built trackers kept per worker (appearance models hold their weights)


def setup(compile_cache, pin: bool) -> None:
  """Once per worker process: inline dispatch, the compile cache, a core of its own."""
  if _STATE["ready"]:
    return
  from mot_jax.cpu_affinity import claim_core, setup_process
  setup_process(compile_cache)
  _STATE["claim"] = claim_core() if pin else None
  _STATE["ready"] = True


def _tracker(kind: str, config: str, overrides: tuple):
  key = (kind, config, overrides)
  cached = _STATE["trackers"]
  if key in cached:
    cached.move_to_end(key)
    return cached[key]
  if kind == "mot":
    from mot_jax.config import build_tracker, load_config
    tracker = build_tracker(load_config(config, list(overrides)))
  else:
    from mot_jax import kitti_runner
    three_d = kind == "kitti3d"
    tracker = kitti_runner.kitti_tracker(
        kitti_runner.kitti_config(config, overrides, three_d=three_d), three_d)
  cached[key] = tracker
  while len(cached) > _MAX_TRACKERS:
    cached.popitem(last=False)
  return tracker


def track_cell(kind: str, config: str, overrides: list, seq: dict) -> dict:
  """Tracks one sequence with one config and scores it.

  Returns:
    {"metrics": the evaluator's metrics, "files": {"<name>.txt": result text}, "stats":
    frames, tracking and warm-up seconds, compilations}.
  """
  from mot_jax.cpu_affinity import pinned_to
  from mot_jax.sweep import scoring
  claim = _STATE["claim"]
  tracker = _tracker(kind, config, tuple(overrides))
  with tempfile.TemporaryDirectory(prefix="mot_jax-cell-") as tmp:
    with pinned_to(claim.core if claim is not None else None):
      if kind == "mot":
        from mot_jax import runner
        stats = runner.track_sequence(tracker, seq["path"], tmp)
      else:
        from mot_jax import kitti_runner
        stats = kitti_runner.track_sequence(tracker, seq["path"], seq["name"], tmp,
                                            kind == "kitti3d")
    metrics = scoring.score_cell(kind, seq["name"], seq["path"], Path(tmp))
    name = f"{seq['name']}.txt"
    text = (Path(tmp) / name).read_text()
  return {"metrics": metrics, "files": {name: text},
          "stats": {"frames": stats.frames, "seconds": stats.seconds,
                    "warmup_seconds": stats.warmup_seconds, "compiled": stats.compiled,
                    "cache_hits": stats.cache_hits}}


def train_job(trainer: str, config, run_dir: str, data_root: str) -> dict:
  # Not pinned: a training step is compute-bound and XLA's threads use the cores well; the
  # pinning is for the tracker's latency-bound loop.
  from mot_jax.sweep import train
  return train.run_job(trainer, config, run_dir, data_root)


def eval_cell(trainer: str, weights: str, config, data_root: str, done: str,
              reevaluate: bool) -> dict:
  """A "train" sweep's cell: the job's evaluation, or that of its re-configured weights."""
  import json
  from mot_jax.sweep import train
  t0 = time.perf_counter()
  if reevaluate:
    ev = train.evaluate_variant(trainer, weights, config, data_root)
  else:
    ev = json.loads(Path(done).read_text())["eval"]
  return {"metrics": ev, "files": {}, "stats": {"seconds": time.perf_counter() - t0}}


FUNCTIONS = {"track": track_cell, "train": train_job, "eval": eval_cell}


def execute(name: str, args: tuple, compile_cache, pin: bool):
  """The one entry point of every backend: sets the worker up once, runs ``FUNCTIONS[name]``."""
  setup(compile_cache, pin)
  return FUNCTIONS[name](*args)
