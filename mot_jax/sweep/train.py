"""Training jobs of a sweep: their configs (one per fold or one in all), cache keys, the job
itself (run in a worker) and the trained weights with tracking-time model overrides.

A job trains into ``WORKDIR/train/<key>`` (the trainer's own checkpoints: a killed job resumes
there) and is done when ``done.json`` exists, written atomically after training and its
held-out evaluation.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path

from mot_jax.sweep import cache
from mot_jax.sweep.spec import Train

WEIGHTS = {"motion2d": "lstm_2d", "bev": "bev_lstm"}  # file names the trainers write
BENCHMARKS = {"MOT17": "mot17", "MOT15": "mot15"}  # folder -> DataConfig source prefix


def base_config(train: Train):
  """The training config of a :class:`Train` job with its overrides."""
  from mot_jax import config_utils
  cfg = config_utils.load_config_file(train.config)
  over = list(train.overrides)
  if train.trainer == "motion2d":
    from mot_jax.motion import lstm
    over = lstm.with_explicit_anchors(over)
  return config_utils.apply_overrides(cfg, over)


def kitti_twin(seq) -> str | None:
  """The KITTI tracking sequence a MOT15 ``KITTI-NN`` sequence was cut from (``00NN``)."""
  if seq.group == "MOT15" and seq.name.startswith("KITTI-"):
    return seq.name.split("-", 1)[1].zfill(4)
  return None


def fold_config(base, train_seqs: Sequence, held_out: Sequence, data_root: Path,
                workdir: Path):
  """A 2D motion model's training config for one fold, and what its key names.

  Training: the fold's MOT sequences (``train_seqs``) and the config's KITTI train sequences
  minus the KITTI twins of held-out MOT15 ``KITTI-NN`` sequences (a seqmap written under
  ``workdir/seqmaps``); held out (the trainer's next-frame evaluation): ``held_out``.

  Returns:
    (config, key material: the config with the KITTI sequences themselves in place of the
    seqmap's path).
  """
  from mot_jax import config_utils
  from mot_jax.data import kitti
  from mot_jax.data.motchallenge import write_atomic
  lists = {}
  for bench, source in BENCHMARKS.items():
    lists[f"{source}_train"] = tuple(s.name for s in train_seqs if s.group == bench)
    lists[f"{source}_val"] = tuple(s.name for s in held_out if s.group == bench)
  seqmap = base.data.kitti_train_seqmap
  kitti_train = kitti.read_seqmap(data_root / seqmap) if seqmap else []
  excluded = {kitti_twin(s) for s in held_out} - {None}
  kept = [k for k in kitti_train if k not in excluded]
  if kept != kitti_train:
    path = (workdir / "seqmaps" / f"kitti_train_{cache.digest(kept)}.seqmap").absolute()
    if not path.is_file():
      write_atomic(path, "".join(f"{k} empty 000000 000000\n" for k in kept))
    seqmap = str(path)  # absolute: data_root / path is the path itself
  elif not kept:
    seqmap = ""
  data = dataclasses.replace(base.data, kitti_train_seqmap=seqmap, kitti_val_seqmap="",
                             **lists)
  config = dataclasses.replace(base, data=data)
  keyed = config_utils.to_dict(config)
  keyed["data"]["kitti_train_seqmap"] = kept
  return config, keyed


def job_key(trainer: str, keyed, data_root: Path) -> str:
  return cache.digest({"trainer": trainer, "config": keyed, "data_root": str(data_root),
                       "code": cache.code_version()})


def run_job(trainer: str, config, run_dir: str, data_root: str) -> dict:
  """Trains (resuming a killed run) and evaluates; writes ``done.json``. Runs in a worker."""
  from mot_jax.data.motchallenge import write_atomic
  run_dir = Path(run_dir)
  done = run_dir / "done.json"
  if done.is_file():
    return json.loads(done.read_text())
  if trainer == "motion2d":
    from mot_jax.training import train_motion as trainer_module
  else:
    from mot_jax.training import train_bev as trainer_module
  t0 = time.perf_counter()
  summary = trainer_module.train_and_evaluate(config, run_dir, data_root)
  out = {"steps": summary["steps"], "seconds": time.perf_counter() - t0,
         "eval": summary.get("eval", {})}
  write_atomic(done, json.dumps(out, indent=1, default=str) + "\n")
  return out


def weights_variant(trainer: str, run_dir: Path, model_overrides: Sequence[str],
                    workdir: Path) -> Path:
  """The trained weights (path without suffix), or a copy under ``workdir/variants`` whose JSON
  carries ``model_overrides`` (the model's tracking-time keys; the msgpack is the same bytes)."""
  weights = run_dir / WEIGHTS[trainer]
  if not model_overrides:
    return weights
  from mot_jax import config_utils
  if trainer == "motion2d":
    from mot_jax.motion import lstm as model_module
  else:
    from mot_jax.motion import bev_lstm as model_module
  params, cfg = model_module.load_weights(weights)
  new = config_utils.apply_overrides(cfg, list(model_overrides))
  out = workdir / "variants" / f"{run_dir.name}-{cache.digest(config_utils.to_dict(new))}"
  target = out / WEIGHTS[trainer]
  if not target.with_suffix(".json").is_file():
    model_module.save_weights(target, params, new)
  return target


def evaluate_variant(trainer: str, weights: str, config, data_root: str) -> dict:
  """The held-out next-frame evaluation of (possibly re-configured) trained weights, on the
  training config's held-out tracklets. Runs in a worker."""
  if trainer != "motion2d":
    from mot_jax.errors import ConfigError
    raise ConfigError("model_overrides in a 'train' sweep are supported for the 2D motion "
                      "model only")
  from mot_jax.data import tracklets
  from mot_jax.eval import prediction
  from mot_jax.motion import lstm
  params, model_cfg = lstm.load_weights(weights)
  return prediction.evaluate(params, model_cfg,
                             tracklets.load_tracklets(data_root, config.data, "val"))
