"""Cross-validation by sequence of the LSTM tracker against the Kalman tracker (issue 10).

    python experiments/cv_2d.py --steps 300 --workdir runs/cv_2d --out out/cv_2d.md

Protocol: **leave one MOT sequence out**. Every MOTChallenge training sequence in the data root
(here 5 MOT17 + 8 MOT15) is held out once. Its fold's LSTM trains (``--steps`` steps of the
config in experiments/configs/lstm_2d.py) on the gt tracklets of the other 12 MOT sequences
and of the KITTI ``train.seqmap`` sequences; then the held-out sequence is tracked with the
``lstm`` tracker on that fold's weights and with the ``kalman`` tracker
(:func:`mot_jax.runner.track_many`) and scored (:func:`mot_jax.eval.metrics.evaluate_folders`).
A MOT15 ``KITTI-NN`` sequence is KITTI tracking sequence 00NN: when it is held out, its KITTI
twin leaves the training set too. The KITTI sequences are training data only: this script
tracks MOTChallenge sequences (KITTI tracking is scored by another protocol), so leaving a
KITTI sequence out would shrink the training set without adding a test point.

Why leave-one-out rather than k-fold: there are only 13 test units, and the interval is a
bootstrap over folds; 13 paired differences give a far better interval than 5, and each fold's
model sees 12/13 of the MOT data, the closest to the final model trained on everything.
``--folds K`` switches to K folds by sequence (a seeded shuffle dealt round-robin) when
training is too slow for 13 folds.

Reported: per fold (held-out sequence) HOTA / IDF1 / IDsw of both trackers and their
difference (LSTM - Kalman), the LSTM's and Kalman's next-frame IoU on that sequence's gt
tracklets, and pooled rows (all sequences, MOT17, MOT15): the difference of the pooled metrics
(counts summed over the sequences, as TrackEval combines them) with a paired bootstrap 95 %
interval: folds are resampled with replacement (seeded), the same resample for both trackers,
and the pooled difference recomputed; the interval is the 2.5 / 97.5 percentiles.

Resumable: every trained model and every tracking run is cached under ``--workdir`` in a
folder named by the hash of everything it depends on (the full training config, its steps and
training sequences; the full tracker config and the model's hash), never by a fold index, so a
rerun skips what is done and any change of settings trains and tracks anew.

Design choices of the LSTM tracker are compared on these pooled numbers: ``--train-set``
overrides the training config (``--train-set model.point_estimate=argmax``), ``--lstm-set`` the
LSTM tracker (``--lstm-set output=detection``), ``--kalman-set`` the Kalman one,
``--lstm-model-set`` the fold models' own config at tracking time (``--lstm-model-set
coast_mode=velocity``: a tracking-time key of ``LSTMConfig``; the trained weights are reused,
copied with the changed config under ``workdir/variants``).

Run time, measured with ``--steps 300`` on 2 CPU cores shared with other jobs: 21.6 min wall
(11 min CPU) for the 13 folds, ~65-130 s per fold (training at ~4 steps/s under that load);
a rerun with only tracker overrides (trained models cached) took 2.0 min. That run printed,
pooled over the 13 sequences: HOTA 43.2 (LSTM) vs 44.5 (Kalman), d -1.3 [-2.2, +0.2]; IDF1
51.6 vs 53.0, d -1.5 [-2.9, +0.1]; IDsw 783 vs 699, d +84 [+32, +141]. 300 steps is a tenth
of the default schedule: on 2 of the 5 MOT17 folds (MOT17-02, -04) that model predicts the
next frame of the held-out gt tracklets worse than Kalman (avg IoU 92.0 / 92.7 vs 95.7 / 96.6).

Levers measured with this protocol (issue 10; ``--steps 300``, the same 13 folds; pooled d =
LSTM - Kalman with its 95 % interval; Kalman 44.5 HOTA / 53.0 IDF1 / 699 IDsw):

* baseline: d HOTA -1.3 [-2.2, +0.2], d IDF1 -1.5 [-2.9, +0.1], d IDsw +84.
* ``--train-set data.max_gap=30``: -2.0 [-3.0, -0.2], -1.8 [-3.3, -0.3], +88.
* ``--lstm-model-set coast_mode=velocity --lstm-model-set coast_after=1`` (baseline models):
  -1.5 [-2.4, +0.1], -1.7 [-3.3, -0.0], +76; on the max_gap=30 models -2.0, -1.7, +74.
* ``--lstm-set tracker.matching=deepsort``: -1.4 [-2.3, +0.0], -1.6 [-3.0, -0.0], +109.
* ``--train-set model.delta_norm=box``: -1.1 [-1.8, -0.4], -2.0 [-3.6, -0.4], +99; with the
  velocity fallback (coast_after=1): -0.4 [-1.8, +0.3], -1.0 [-3.4, +0.0], +53 (MOT17 alone:
  +0.1 HOTA, -0.1 IDF1, +2 IDsw); coast_after=3: -0.6, -1.3, +89; coast_after=5: -0.7,
  -1.5, +96.
* ``--train-set model.delta_norm=box --train-set data.jitter_floor=0.05 --train-set
  data.p_clean=0.0``: -1.5 [-2.4, -1.1], -1.8 [-3.0, -0.7], +80 (PETS09-S2L1 -9.2 IDF1 and
  TUD-Campus -5.6 instead of -11.8 / -9.6 without the floor; MOT17 worse).

* the same committed design (box + velocity 1) at ``--steps 1000``: -0.5 [-1.2, +0.3],
  -0.9 [-2.5, +0.5], +95 (2-sigma coverage median 0.815): a longer schedule does not help.

A Kalman filter beside the LSTM (issue 10, this round; box-normalised models):

* ``--lstm-model-set coast_mode=kalman --lstm-model-set coast_after=1`` (coast on the filter
  from the second missed frame; 300-step box models): -0.2 [-1.4, +0.3], -0.4 [-2.1, +0.3],
  +34; PETS09-S2L1 still -10.8 IDF1.
* plus ``--lstm-model-set observe=filtered`` at tracking time only (the LSTM fed the filter's
  posterior; the models trained on raw boxes): -0.5 [-1.3, -0.2], -0.1 [-0.6, +0.4], -3;
  PETS09-S2L1 +0.2 IDF1 (from -10.8), MOT17 -0.7 HOTA.
* trained that way (``--train-set model.observe=filtered``), coast_mode kalman 1: -0.1
  [-0.6, +0.3], -0.1 [-0.7, +0.5], +11; with ``--lstm-set output=posterior``: +0.0
  [-0.3, +0.5], -0.0 [-0.6, +0.5], +20; with ``tracker.matching=deepsort`` as well (the
  committed design): +0.1 [-0.3, +0.6], +0.1 [-0.5, +0.7], +21 (6 / 13 folds better).
* the committed design at ``--steps 1000``: -0.0 [-0.5, +0.4], -0.1 [-0.9, +0.4], +33.

No variant beats Kalman on pooled HOTA and IDF1 beyond the noise: the best ties it.

Training already coasts through gaps as tracking does (``lstm.rollout`` scans the tracker's
``update``: a missed frame feeds the model its own prediction with the missed flag, and the
loss at every step, inside a gap too, is against the true box), so the gaps are not a
train / track mismatch beyond their length (training: uniform 1..8 inside 20-step windows;
detector misses here: 41 % one frame, 19 % longer than 8, 95th percentile 35).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mot_jax import config_utils, errors
from mot_jax.data import kitti, resolve_data_root
from mot_jax.data.motchallenge import write_atomic

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = str(ROOT / "experiments" / "configs" / "lstm_2d.py")
BENCHMARKS = (("MOT17", "mot17"), ("MOT15", "mot15"))  # (folder, DataConfig source name)
METRICS = ("HOTA", "IDF1", "IDsw")
# Training-config keys added after the cache existed: left out of a fold's cache key while they
# hold their default, so models trained before the key existed are reused (their training is
# the same computation).
KEYS_ADDED_LATER = {"model": {"coast_mode": "model", "coast_after": 1, "delta_norm": "image",
                              "observe": "detection"},
                    "data": {"jitter_floor": 0.0}}

log = logging.getLogger("cv_2d")


@dataclasses.dataclass(frozen=True)
class MotSequence:
  """One MOTChallenge training sequence of the data root."""
  benchmark: str  # "MOT17" or "MOT15"
  name: str  # its folder name
  path: Path

  @property
  def kitti_twin(self) -> str | None:
    """The KITTI tracking sequence a MOT15 ``KITTI-NN`` sequence was cut from (``00NN``)."""
    if self.benchmark == "MOT15" and self.name.startswith("KITTI-"):
      return self.name.split("-", 1)[1].zfill(4)
    return None


@dataclasses.dataclass(frozen=True)
class Fold:
  """The sequences one fold holds out (tracked and scored) and the KITTI ones it drops."""
  name: str
  held_out: tuple[MotSequence, ...]
  kitti_excluded: tuple[str, ...]


def discover_sequences(data_root: Path) -> list[MotSequence]:
  """Every ``<MOT17|MOT15>/train/<seq>`` folder with seqinfo.ini, gt and det, sorted."""
  seqs = []
  for bench, _ in BENCHMARKS:
    base = data_root / bench / "train"
    if not base.is_dir():
      continue
    for d in sorted(base.iterdir()):
      if (d / "seqinfo.ini").is_file() and (d / "gt" / "gt.txt").is_file() and \
          (d / "det" / "det.txt").is_file():
        seqs.append(MotSequence(bench, d.name, d))
  return seqs


def make_folds(seqs: Sequence[MotSequence], num_folds: int = 0, seed: int = 0) -> list[Fold]:
  """Leave-one-sequence-out (``num_folds`` 0 or len(seqs)) or K folds by sequence.

  K folds: the sequences in a seeded random order dealt round-robin, so each fold mixes
  benchmarks. A fold also drops the KITTI twins of its MOT15 ``KITTI-NN`` sequences.
  """
  if num_folds < 0 or num_folds == 1 or num_folds > len(seqs):
    raise ValueError(f"--folds must be 0 (leave one sequence out) or 2..{len(seqs)} (the "
                     f"number of sequences), got {num_folds}")
  if num_folds in (0, len(seqs)):
    groups = [[s] for s in seqs]
  else:
    order = np.random.default_rng(seed).permutation(len(seqs))
    groups = [[seqs[i] for i in sorted(order[k::num_folds])] for k in range(num_folds)]
  return [Fold(name="+".join(s.name for s in g), held_out=tuple(g),
               kitti_excluded=tuple(sorted({s.kitti_twin for s in g if s.kitti_twin})))
          for g in groups]


def hash_of(obj) -> str:
  """A short stable hash of a JSON-able object (the cache key)."""
  text = json.dumps(obj, sort_keys=True, default=str)
  return hashlib.sha1(text.encode()).hexdigest()[:12]


def fold_train_config(base, fold: Fold, seqs: Sequence[MotSequence], kitti_train: list[str],
                      workdir: Path):
  """The fold's training config and its cache key.

  Training: every sequence but the fold's; the KITTI train sequences minus the fold's
  twins (a seqmap written under ``workdir/seqmaps`` when any is dropped). Held out (the
  next-frame evaluation in train_and_evaluate): the fold's MOT sequences only.
  """
  held = {s.name for s in fold.held_out}
  lists = {}
  for bench, source in BENCHMARKS:
    lists[f"{source}_train"] = tuple(s.name for s in seqs if s.benchmark == bench and
                                     s.name not in held)
    lists[f"{source}_val"] = tuple(s.name for s in fold.held_out if s.benchmark == bench)
  kitti_seqs = [k for k in kitti_train if k not in fold.kitti_excluded]
  seqmap = base.data.kitti_train_seqmap
  if kitti_seqs != kitti_train:
    path = (workdir / "seqmaps" / f"kitti_train_{hash_of(kitti_seqs)}.seqmap").absolute()
    if not path.is_file():
      write_atomic(path, "".join(f"{k} empty 000000 000000\n" for k in kitti_seqs))
    seqmap = str(path)  # an absolute path: data_root / path is the path itself
  elif not kitti_seqs:
    seqmap = ""
  data = dataclasses.replace(base.data, kitti_train_seqmap=seqmap, kitti_val_seqmap="",
                             **lists)
  config = dataclasses.replace(base, data=data)
  # The key names the KITTI sequences themselves, not the seqmap file's path.
  keyed = config_utils.to_dict(config)
  keyed["data"]["kitti_train_seqmap"] = kitti_seqs
  for group, defaults in KEYS_ADDED_LATER.items():
    for k, v in defaults.items():
      if keyed[group].get(k) == v:
        del keyed[group][k]
  return config, hash_of(keyed)


def model_variant(weights: Path, key: str, overrides: Sequence[str],
                  workdir: Path) -> tuple[Path, str]:
  """A fold model's weights with ``LSTMConfig`` overrides applied (tracking-time keys).

  Returns:
    (weights path without suffix, cache key). No overrides: the weights and key themselves.
    Otherwise a copy under ``workdir/variants/<key>-<hash of the overrides>`` whose JSON holds
    the changed config (the msgpack is the same bytes).
  """
  if not overrides:
    return weights, key
  from mot_jax.motion import lstm
  params, cfg = lstm.load_weights(weights)
  new = config_utils.apply_overrides(cfg, list(overrides))
  vkey = f"{key}-{hash_of(config_utils.to_dict(new))}"
  out = workdir / "variants" / vkey / "lstm_2d"
  if not out.with_suffix(".json").is_file():
    lstm.save_weights(out, params, new)
  return out, vkey


def train_fold(config, key: str, workdir: Path, data_root: Path) -> Path:
  """Trains (or resumes, or reuses) one fold's model; returns its weights path (no suffix)."""
  from mot_jax.training import train_motion
  run_dir = workdir / "train" / key
  done = run_dir / "done.json"
  if done.is_file():
    return run_dir / "lstm_2d"
  t0 = time.perf_counter()
  summary = train_motion.train_and_evaluate(config, run_dir, data_root)
  write_atomic(done, json.dumps({"steps": summary["steps"], "seconds": time.perf_counter() - t0,
                                 "eval": summary.get("eval", {})}, indent=1) + "\n")
  return run_dir / "lstm_2d"


def track_and_score(seq: MotSequence, config_name: str, overrides: Sequence[str], workdir: Path,
                    model_key: str | None) -> dict:
  """Tracks one sequence with a tracker config and scores it; cached by the full config.

  Returns:
    the sequence's metrics (:func:`mot_jax.eval.metrics.evaluate_sequence`), JSON types.
  """
  from mot_jax import runner
  from mot_jax.config import load_config
  from mot_jax.eval import metrics
  cfg = config_utils.to_dict(load_config(config_name, list(overrides)))
  if "lstm" in cfg["parts"]:
    cfg["parts"]["lstm"]["weights"] = model_key  # the model's cache key, not its file's path
  out = workdir / "track" / hash_of({"tracker": cfg, "sequence": str(seq.path.resolve())})
  scored = out / "metrics.json"
  if scored.is_file():
    return json.loads(scored.read_text())
  runner.track_many([seq.path], out, config_name, list(overrides), progress=False, pin=True)
  per_seq, _ = metrics.evaluate_folders([seq.path], out, allow_missing=False)
  result = runner.to_jsonable(next(iter(per_seq.values())))
  write_atomic(out / "config.json", json.dumps(cfg, indent=1, default=str) + "\n")
  write_atomic(scored, json.dumps(result) + "\n")
  return result


def pooled(results: Sequence[dict]) -> dict:
  from mot_jax.eval import metrics
  return metrics.combine(list(results))


def paired_bootstrap(lstm: Sequence[dict], kalman: Sequence[dict], keys=METRICS,
                     num: int = 2000, seed: int = 0) -> dict[str, tuple[float, float, float]]:
  """Pooled difference (LSTM - Kalman) of each metric and its paired bootstrap 95 % interval.

  Args:
    lstm, kalman: per-fold metric dicts (pooled over the fold's sequences), the same folds in
      the same order.
    keys: metrics to report.
    num: bootstrap resamples.
    seed: the resampling seed.

  Returns:
    {metric: (pooled difference, 2.5 percentile, 97.5 percentile)}.
  """
  if len(lstm) != len(kalman) or not lstm:
    raise ValueError("paired_bootstrap needs the same non-empty list of folds for both")
  lp, kp = pooled(lstm), pooled(kalman)
  point = {k: float(lp[k]) - float(kp[k]) for k in keys}
  rng = np.random.default_rng(seed)
  n = len(lstm)
  diffs = {k: np.empty(num) for k in keys}
  for b in range(num):
    idx = rng.integers(0, n, n)
    lb, kb = pooled([lstm[i] for i in idx]), pooled([kalman[i] for i in idx])
    for k in keys:
      diffs[k][b] = float(lb[k]) - float(kb[k])
  return {k: (point[k], float(np.percentile(diffs[k], 2.5)),
              float(np.percentile(diffs[k], 97.5))) for k in keys}


def run_cv(data_root, workdir, *, steps: int, config_spec: str = DEFAULT_CONFIG,
           train_overrides: Sequence[str] = (), lstm_overrides: Sequence[str] = (),
           kalman_overrides: Sequence[str] = (), lstm_model_overrides: Sequence[str] = (),
           num_folds: int = 0, only: Sequence[str] = (), bootstrap: int = 2000,
           seed: int = 0) -> dict:
  """Runs (or resumes) the cross-validation; returns per-fold and pooled results.

  Args:
    data_root: the shared data folder.
    workdir: the cache folder (``train/<key>``, ``track/<key>``, ``seqmaps/``).
    steps: training steps per fold.
    config_spec: the training config (``path.py[:variant]``).
    train_overrides, lstm_overrides, kalman_overrides: ``key=value`` overrides of the training
      config, the ``lstm`` and the ``kalman`` tracker configs.
    lstm_model_overrides: ``key=value`` overrides of each fold model's ``LSTMConfig`` at
      tracking time (see :func:`model_variant`).
    num_folds: 0 = leave one sequence out, else K folds by sequence.
    only: run only the folds holding out these sequences (all when empty).
    bootstrap, seed: resamples and seed of the paired bootstrap.

  Returns:
    {"folds": [{name, sequences, benchmarks, lstm, kalman (pooled over the fold), next_frame,
    train_key}], "pooled": {"all"|"MOT17"|"MOT15": {metric: (diff, lo, hi), "lstm", "kalman",
    "folds"}}, "settings": {...}}.
  """
  from mot_jax.motion import lstm
  if steps < 1:
    raise ValueError(f"--steps must be >= 1, got {steps}")
  root = resolve_data_root(data_root)
  workdir = Path(workdir)
  seqs = discover_sequences(root)
  if not seqs:
    raise ValueError(f"{root}: no MOT17/train or MOT15/train sequences with gt and det")
  folds = make_folds(seqs, num_folds, seed)
  if only:
    unknown = set(only) - {s.name for s in seqs}
    if unknown:
      raise ValueError(f"--only: no sequence {sorted(unknown)[0]!r} (have "
                       f"{', '.join(s.name for s in seqs)})")
    folds = [f for f in folds if any(s.name in only for s in f.held_out)]
  base = config_utils.apply_overrides(config_utils.load_config_file(config_spec),
                                      lstm.with_explicit_anchors(list(train_overrides)) +
                                      [f"num_steps={steps}"])
  seqmap = base.data.kitti_train_seqmap
  kitti_train = kitti.read_seqmap(root / seqmap) if seqmap else []
  rows = []
  for i, fold in enumerate(folds):
    t0 = time.perf_counter()
    config, key = fold_train_config(base, fold, seqs, kitti_train, workdir)
    weights = train_fold(config, key, workdir, root)
    weights, model_key = model_variant(weights, key, lstm_model_overrides, workdir)
    lstm_res, kalman_res = [], []
    for s in fold.held_out:
      lstm_res.append(track_and_score(s, "lstm", [f"lstm.weights={weights}",
                                                  *lstm_overrides], workdir, model_key))
      kalman_res.append(track_and_score(s, "kalman", list(kalman_overrides), workdir, None))
    done = json.loads((workdir / "train" / key / "done.json").read_text())
    # Next-frame avg IoU of both predictors, and the LSTM's calibration: the fraction of its
    # one-step centre errors within 2 predicted sigma (0.95 if calibrated).
    next_frame = {src: {**{p: ev[p]["avg_iou"] for p in ("lstm", "kalman")},
                        "lstm_coverage_2sd": ev["lstm"].get("coverage_2sd")}
                  for src, ev in done.get("eval", {}).items()}
    rows.append({"name": fold.name, "sequences": [s.name for s in fold.held_out],
                 "benchmarks": [s.benchmark for s in fold.held_out], "train_key": key,
                 "per_sequence": {s.name: {"lstm": l, "kalman": k}
                                  for s, l, k in zip(fold.held_out, lstm_res, kalman_res)},
                 "lstm": pooled(lstm_res), "kalman": pooled(kalman_res),
                 "next_frame": next_frame})
    r = rows[-1]
    log.info("fold %d/%d %s: HOTA %.1f vs %.1f, IDF1 %.1f vs %.1f, IDsw %d vs %d (%.0f s)",
             i + 1, len(folds), fold.name, r["lstm"]["HOTA"], r["kalman"]["HOTA"],
             r["lstm"]["IDF1"], r["kalman"]["IDF1"], r["lstm"]["IDsw"], r["kalman"]["IDsw"],
             time.perf_counter() - t0)
  groups = {"all": rows}
  if num_folds == 0:  # one sequence per fold: the benchmarks can be pooled apart
    for bench, _ in BENCHMARKS:
      groups[bench] = [r for r in rows if r["benchmarks"] == [bench]]
  pooled_rows = {}
  for name, group in groups.items():
    if not group:
      continue
    ci = paired_bootstrap([r["lstm"] for r in group], [r["kalman"] for r in group],
                          num=bootstrap, seed=seed)
    pooled_rows[name] = {**ci, "lstm": pooled([r["lstm"] for r in group]),
                         "kalman": pooled([r["kalman"] for r in group]), "folds": len(group),
                         "lstm_better_hota": sum(r["lstm"]["HOTA"] > r["kalman"]["HOTA"]
                                                 for r in group)}
  settings = {"steps": steps, "config": config_spec, "train_overrides": list(train_overrides),
              "lstm_overrides": list(lstm_overrides),
              "kalman_overrides": list(kalman_overrides),
              "lstm_model_overrides": list(lstm_model_overrides), "num_folds": num_folds,
              "bootstrap": bootstrap, "seed": seed, "kitti_train": kitti_train}
  return {"folds": rows, "pooled": pooled_rows, "settings": settings}


def format_report(res: dict) -> str:
  """The markdown tables: per fold, then pooled with the bootstrap intervals."""
  from mot_jax.eval import metrics
  s = res["settings"]
  extra = "".join(f" `{flag} {o}`" for flag, key in (("--train-set", "train_overrides"),
                                                      ("--lstm-set", "lstm_overrides"),
                                                      ("--kalman-set", "kalman_overrides"),
                                                      ("--lstm-model-set",
                                                       "lstm_model_overrides"))
                  for o in s.get(key, ()))
  protocol = (f"{s['num_folds']} folds by sequence" if s["num_folds"]
              else "leave one sequence out")
  lines = [f"Cross-validation ({protocol}), {s['steps']} training steps per fold{extra}. "
           f"Evaluator: "
           f"{metrics.EVALUATOR_NAME}. d = LSTM - Kalman; next-frame = avg IoU (%) of the "
           "LSTM / Kalman predictors on the held-out gt tracklets; 2-sigma coverage = the "
           "fraction of the LSTM's one-step centre errors there within twice its predicted "
           "spread (0.95 if calibrated).", "",
           "| held out | HOTA L | HOTA K | d HOTA | IDF1 L | IDF1 K | d IDF1 | IDsw L | IDsw K | "
           "d IDsw | next-frame L / K | 2-sigma coverage |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
  for r in res["folds"]:
    l, k = r["lstm"], r["kalman"]
    nf = " ; ".join(f"{v['lstm']:.1f} / {v['kalman']:.1f}" for v in r["next_frame"].values())
    cov = " ; ".join(f"{v['lstm_coverage_2sd']:.3f}" for v in r["next_frame"].values()
                     if v.get("lstm_coverage_2sd") is not None)
    lines.append(f"| {r['name']} | {l['HOTA']:.1f} | {k['HOTA']:.1f} | "
                 f"{l['HOTA'] - k['HOTA']:+.1f} | {l['IDF1']:.1f} | {k['IDF1']:.1f} | "
                 f"{l['IDF1'] - k['IDF1']:+.1f} | {int(l['IDsw'])} | {int(k['IDsw'])} | "
                 f"{int(l['IDsw']) - int(k['IDsw']):+d} | {nf or '-'} | {cov or '-'} |")
  covs = [v["lstm_coverage_2sd"] for r in res["folds"] for v in r["next_frame"].values()
          if v.get("lstm_coverage_2sd") is not None]
  if covs:
    lines += ["", f"LSTM 2-sigma coverage over the folds: median {np.median(covs):.3f}, "
              f"range {min(covs):.3f}..{max(covs):.3f} (0.95 if calibrated)."]
  lines += ["", f"Pooled (counts summed over the folds' sequences); d with a paired bootstrap "
            f"95 % interval over folds ({s['bootstrap']} resamples, seed {s['seed']}):", "",
            "| pooled | folds | HOTA L / K | d HOTA [95 %] | IDF1 L / K | d IDF1 [95 %] | "
            "IDsw L / K | d IDsw [95 %] | folds LSTM HOTA better |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
  for name, p in res["pooled"].items():
    l, k = p["lstm"], p["kalman"]
    cell = lambda m, f: f"{p[m][0]:+{f}} [{p[m][1]:+{f}}, {p[m][2]:+{f}}]"
    lines.append(f"| {name} | {p['folds']} | {l['HOTA']:.1f} / {k['HOTA']:.1f} | "
                 f"{cell('HOTA', '.1f')} | {l['IDF1']:.1f} / {k['IDF1']:.1f} | "
                 f"{cell('IDF1', '.1f')} | {int(l['IDsw'])} / {int(k['IDsw'])} | "
                 f"{cell('IDsw', '.0f')} | {p['lstm_better_hota']} / {p['folds']} |")
  return "\n".join(lines) + "\n"


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=300, help="training steps per fold")
  parser.add_argument("--workdir", default="runs/cv_2d", help="cache folder (resumable)")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--out", default="out/cv_2d.md", help="markdown table (and .json beside)")
  parser.add_argument("--config", default=DEFAULT_CONFIG, help="training config.py[:variant]")
  parser.add_argument("--train-set", action="append", default=[], metavar="KEY=VALUE",
                      help="training config override (repeatable)")
  parser.add_argument("--lstm-set", action="append", default=[], metavar="KEY=VALUE",
                      help="LSTM tracker config override, e.g. output=detection")
  parser.add_argument("--kalman-set", action="append", default=[], metavar="KEY=VALUE",
                      help="Kalman tracker config override")
  parser.add_argument("--lstm-model-set", action="append", default=[], metavar="KEY=VALUE",
                      help="fold models' LSTMConfig override at tracking time, e.g. "
                           "coast_mode=velocity")
  parser.add_argument("--folds", type=int, default=0,
                      help="0: leave one sequence out (default); K: K folds by sequence")
  parser.add_argument("--only", default="", help="comma-separated held-out sequences to run")
  parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples")
  parser.add_argument("--seed", type=int, default=0, help="bootstrap / fold-shuffle seed")
  parser.add_argument("--debug", action="store_true", help="print tracebacks on errors")
  args = parser.parse_args(argv)
  logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", force=True)
  for name in ("absl", "mot_jax.training.train_motion"):
    logging.getLogger(name).setLevel(logging.WARNING)

  def go():
    from mot_jax.runner import check_output_file
    out = check_output_file(args.out)
    res = run_cv(args.data_root, args.workdir, steps=args.steps, config_spec=args.config,
                 train_overrides=args.train_set, lstm_overrides=args.lstm_set,
                 kalman_overrides=args.kalman_set,
                 lstm_model_overrides=args.lstm_model_set, num_folds=args.folds,
                 only=[s for s in args.only.split(",") if s], bootstrap=args.bootstrap,
                 seed=args.seed)
    table = format_report(res)
    write_atomic(out, table)
    from mot_jax import runner
    write_atomic(out.with_suffix(".json"), json.dumps(runner.to_jsonable(res), indent=1) + "\n")
    print(table)

  return errors.run_reported(Path(__file__).name, go, debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
