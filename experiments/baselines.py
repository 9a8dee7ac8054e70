"""Baseline tables: our trackers next to SORT, ByteTrack and OC-SORT (the `trackers` package) on
MOT17 + MOT15, and those and BoT-SORT on KITTI 2D.

Run: ``make baselines`` (= ``python experiments/baselines.py --data-root ../shared/data
--out runs/baselines``); ``--benchmarks mot`` or ``--benchmarks kitti2d`` runs one part.

* ``mot``: every tracker sees the same public detections; SORT and ours drop detections below
  score 0.5; scored by `mot-jax eval` (mot_jax.eval.metrics, which follows TrackEval). Writes
  OUT/<tracker>/<seq>.txt, OUT/table.md and OUT/baselines.json. About two minutes on 2 cores.
* ``kitti2d``: the 19 KITTI tracking training sequences (train.seqmap + val.seqmap) on the RRC
  detections, Car and Pedestrian, class by class (our tracker class-aware, each peer one
  tracker per class), every tracker fed the same detections: score >= ``--kitti-score-floor``
  (ours through ``tracker.det_score_threshold``), frame rate 10. Our configs run with each
  output box its ``--kitti-configs`` entry names (``kalman:detection``; the config's own
  otherwise: ``posterior`` is the Kalman posterior, ``detection`` the matched detection, which
  is what every peer reports). Scored by `mot-jax eval --kitti-root`
  (mot_jax.eval.kitti, TrackEval's Kitti2DBox rules) over ``val`` and over all 19. Writes
  OUT/kitti2d/<tracker>/NNNN.txt, OUT/kitti2d/table.md and OUT/kitti2d/baselines.json. About
  three minutes on the shared 2 cores (175 s at floor 0.5; tables: docs/results/kitti2d.md).
* offline rows (``--offline-gap``, 20 by default, 0 for none), in both parts: the default
  config (``kalman``; KITTI: ``kitti2d``) and every peer again, each track's gaps of at most
  that many frames filled by linear interpolation after the whole sequence
  (``tracker.interpolate_max_gap``; the peers' outputs through the same function), labelled
  "offline". Most published leaderboard scores include such a step; the online rows do not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import external  # noqa: E402  (experiments/external.py)
from mot_jax import errors, kitti_runner, runner  # noqa: E402
from mot_jax.config import load_config  # noqa: E402
from mot_jax.data import kitti as kitti_data  # noqa: E402
from mot_jax.eval import kitti as kitti_eval  # noqa: E402
from mot_jax.eval import metrics  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.data.motchallenge import write_atomic  # noqa: E402
from mot_jax.data.tracklets import DataConfig  # noqa: E402


def main():
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--data-root", default=None)
  ap.add_argument("--out", default="runs/baselines")
  # NAME or NAME:RULE (tracker.matching): both matching rules of both trackers by default.
  ap.add_argument("--configs", nargs="+", default=["kalman", "kalman:max_matches", "lstm",
                                                    "lstm:max_matches"])
  ap.add_argument("--external", nargs="*", default=["sort", "sort_default", "bytetrack", "ocsort"])
  ap.add_argument("--set", action="append", default=[], help="override for our configs")
  ap.add_argument("--workers", type=int, default=2)
  ap.add_argument("--benchmarks", nargs="+", choices=BENCHMARKS, default=list(BENCHMARKS),
                  help="which tables to make (default: all)")
  ap.add_argument("--kitti-configs", nargs="+", default=list(KITTI_CONFIGS),
                  help="our 2D configs on KITTI: NAME or NAME:OUTPUT (output=OUTPUT, e.g. "
                       "kalman:detection)")
  ap.add_argument("--kitti-external", nargs="*", default=list(KITTI_EXTERNAL))
  ap.add_argument("--kitti-score-floor", type=float, default=0.5,
                  help="every tracker's KITTI detections: score >= this, ours included (it "
                       "replaces their tracker.det_score_threshold: kalman's 0.5, kitti2d's 0.4)")
  ap.add_argument("--offline-gap", type=int, default=20,
                  help="offline rows: the default config (kalman; KITTI: kitti2d) and every peer "
                       "with their tracks' gaps of at most this many frames interpolated "
                       "(tracker.interpolate_max_gap; ByteTrack's 20); 0: no offline rows")
  ap.add_argument("--debug", action="store_true", help="on an error, print the traceback")
  args = ap.parse_args()
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


BENCHMARKS = ("mot", "kitti2d")
KITTI_CONFIGS = ("kalman", "kalman:detection", "lstm", "lstm:detection", "kitti2d")
KITTI_EXTERNAL = ("sort", "sort_default", "bytetrack", "ocsort", "botsort")
KITTI_KEYS = ("HOTA", "DetA", "AssA", "MOTA", "MOTP", "IDF1", "IDsw", "FP", "FN")


def run(args) -> None:
  root = resolve_data_root(args.data_root)
  if "mot" in args.benchmarks:
    run_mot(args, root)
  if "kitti2d" in args.benchmarks:
    run_kitti2d(args, root)


def run_mot(args, root) -> None:
  benchmarks = {"MOT17": sorted((root / "MOT17" / "train").glob("MOT17-*")),
                "MOT15": sorted(p for p in (root / "MOT15" / "train").iterdir() if p.is_dir())}
  all_seqs = [s for seqs in benchmarks.values() for s in seqs]
  # The sequences the LSTM did not train on (DataConfig's validation split): the only rows
  # where the LSTM tracker's numbers are fair.
  held = DataConfig()
  benchmarks["MOT17 held-out"] = [root / "MOT17" / "train" / n for n in held.mot17_val]
  benchmarks["MOT15 held-out"] = [root / "MOT15" / "train" / n for n in held.mot15_val]
  out = Path(args.out)
  results = {}
  for spec in args.configs:
    name, _, rule = spec.partition(":")
    rule_set = [f"tracker.matching={rule}"] if rule else []
    folder = out / spec.replace(":", "_")
    runner.track_many(all_seqs, folder, name, args.set + rule_set, args.workers,
                      progress=False)
    rule = rule or runner_default_rule(name)
    results[f"mot_jax {name} ({rule})"] = folder
  for name in args.external:
    for s in all_seqs:
      external.track_sequence_external(name, s, out / name)
    results[f"trackers {name}"] = out / name
  if args.offline_gap:
    gap, tag = args.offline_gap, offline_tag(args.offline_gap)
    folder = out / f"kalman_offline{gap}"
    runner.track_many(all_seqs, folder, "kalman",
                      args.set + [f"tracker.interpolate_max_gap={gap}"], args.workers,
                      progress=False)
    results[f"mot_jax kalman ({runner_default_rule('kalman')}){tag}"] = folder
    for name in args.external:
      for s in all_seqs:
        external.track_sequence_external(name, s, out / f"{name}_offline{gap}",
                                         interpolate_max_gap=gap)
      results[f"trackers {name}{tag}"] = out / f"{name}_offline{gap}"

  keys = ["MOTA", "IDF1", "HOTA", "MOTP", "MT", "ML", "IDsw", "FP", "FN", "Frag"]
  lines = [f"Evaluator: {metrics.EVALUATOR_NAME}", "",
           "| benchmark | tracker | " + " | ".join(keys) + " |",
           "|---|---|" + "---:|" * len(keys)]
  summary = {}
  for bench, seqs in benchmarks.items():
    for label, res_dir in results.items():
      _, comb = metrics.evaluate_folders(seqs, res_dir, allow_missing=False)
      summary[f"{bench}/{label}"] = {k: comb[k] for k in keys}
      vals = [f"{comb[k]:.1f}" if isinstance(comb[k], float) else str(comb[k]) for k in keys]
      lines.append(f"| {bench} ({len(seqs)} seqs) | {label} | " + " | ".join(vals) + " |")
  table = "\n".join(lines)
  print(table)
  write_atomic(out / "table.md", table + "\n")
  write_atomic(out / "baselines.json", json.dumps(runner.to_jsonable(summary), indent=1))


def run_kitti2d(args, root) -> None:
  """The KITTI 2D table: ours and the peers on the same RRC detections (module docstring)."""
  kroot = kitti_runner.check_root(root / "KITTI")
  splits = kroot / "tracking" / "splits"
  val = kitti_data.read_seqmap(splits / "val.seqmap")
  every = sorted(kitti_data.read_seqmap(splits / "train.seqmap") + val)
  sets = {f"val ({len(val)} seqs)": val, f"train+val ({len(every)} seqs)": every}
  kitti_runner.check_inputs(kroot, every, three_d=False)
  out = Path(args.out) / "kitti2d"
  floor = f"tracker.det_score_threshold={args.kitti_score_floor}"
  results = {}
  for spec in args.kitti_configs:
    name, _, box = spec.partition(":")
    folder = out / spec.replace(":", "_")
    kitti_runner.track_command(kroot, every, folder, name,
                               [floor] + ([f"output={box}"] if box else []) + args.set,
                               three_d=False)
    box = box or load_config(name).output
    results[f"mot_jax {name}, output={box}"] = folder
  for name in args.kitti_external:
    for s in every:
      external.track_kitti_sequence_external(name, kroot, s, out / name,
                                             args.kitti_score_floor)
    results[f"trackers {name}"] = out / name
  if args.offline_gap:
    gap, tag = args.offline_gap, offline_tag(args.offline_gap)
    folder = out / f"kitti2d_offline{gap}"
    kitti_runner.track_command(kroot, every, folder, "kitti2d",
                               [floor, f"tracker.interpolate_max_gap={gap}"] + args.set,
                               three_d=False)
    results[f"mot_jax kitti2d, output={load_config('kitti2d').output}{tag}"] = folder
    for name in args.kitti_external:
      for s in every:
        external.track_kitti_sequence_external(name, kroot, s, out / f"{name}_offline{gap}",
                                               args.kitti_score_floor, interpolate_max_gap=gap)
      results[f"trackers {name}{tag}"] = out / f"{name}_offline{gap}"

  lines = [f"Evaluator: {kitti_eval.EVALUATOR_NAME}; RRC detections with score >= "
           f"{args.kitti_score_floor}, frame rate {external.KITTI_FRAME_RATE:g}. The lstm's "
           f"weights trained on train.seqmap: its train+val rows include its training "
           f"sequences.", "",
           "| sequences | class | tracker | " + " | ".join(KITTI_KEYS) + " |",
           "|---|---|---|" + "---:|" * len(KITTI_KEYS)]
  summary = {}
  for set_name, seqs in sets.items():
    scored = {label: kitti_eval.evaluate_kitti_2d(kroot, seqs, folder)[1]
              for label, folder in results.items()}
    for cls in ("car", "pedestrian"):
      for label, comb in scored.items():
        row = {k: comb[cls][k] for k in KITTI_KEYS}
        summary[f"{set_name}/{cls}/{label}"] = row
        vals = [str(int(v)) if k in ("IDsw", "FP", "FN") else f"{v:.1f}" for k, v in row.items()]
        lines.append(f"| {set_name} | {cls} | {label} | " + " | ".join(vals) + " |")
  table = "\n".join(lines)
  print(table)
  write_atomic(out / "table.md", table + "\n")
  write_atomic(out / "baselines.json", json.dumps(runner.to_jsonable(summary), indent=1))


def offline_tag(gap: int) -> str:
  """The label suffix of an offline row (its gaps interpolated after the whole sequence)."""
  return f", offline: gaps <= {gap} frames interpolated"


def runner_default_rule(name: str) -> str:
  return load_config(name).tracker.matching


if __name__ == "__main__":
  sys.exit(main())
