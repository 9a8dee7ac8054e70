"""Baseline table: our trackers next to SORT (and other `trackers` packages) on MOT17 + MOT15.

Run: ``make baselines`` (= ``python experiments/baselines.py --data-root ../shared/data
--out runs/baselines``). Every tracker sees the same public detections; SORT and ours drop
detections below score 0.5; all results are scored by `mot-jax eval` (mot_jax.eval.metrics, which
follows TrackEval). Writes OUT/<tracker>/<seq>.txt, OUT/table.md and OUT/baselines.json.
Expected run time: about two minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import external  # noqa: E402  (experiments/external.py)
from mot_jax import errors, runner  # noqa: E402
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
  ap.add_argument("--debug", action="store_true", help="on an error, print the traceback")
  args = ap.parse_args()
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  root = resolve_data_root(args.data_root)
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


def runner_default_rule(name: str) -> str:
  from mot_jax.config import load_config
  return load_config(name).tracker.matching


if __name__ == "__main__":
  sys.exit(main())
