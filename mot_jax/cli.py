"""`mot-jax`: track MOTChallenge sequences, evaluate results, run the synthetic demo.

  mot-jax track SEQ_DIR [SEQ_DIR ...] --out OUT_DIR [--config NAME_OR_FILE] [--set k=v ...]
                [--workers N]
  mot-jax eval --gt SEQ_DIR [SEQ_DIR ...] --results OUT_DIR [--json FILE]
  mot-jax demo [--out DIR] [--seed N]

The entry points stay thin: they parse arguments and call `mot_jax.runner`.
"""

from __future__ import annotations

import argparse
import sys

from mot_jax.errors import DataFormatError


def _parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="mot-jax", description=__doc__.split("\n\n")[0])
  sub = p.add_subparsers(dest="command", required=True)

  t = sub.add_parser("track", help="track MOTChallenge sequence folders")
  t.add_argument("seqs", nargs="+", metavar="SEQ_DIR")
  t.add_argument("--out", required=True, metavar="OUT_DIR")
  t.add_argument("--config", default="kalman", metavar="NAME_OR_FILE",
                 help="kalman (default), lstm, lstm_appearance, or a .py/.json file")
  t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="override a config field, e.g. --set tracker.max_age=50")
  t.add_argument("--workers", type=int, default=1, help="parallel worker processes")
  t.add_argument("--no-pin", action="store_true",
                 help="do not pin each tracking process to one CPU core (see README, Speed)")

  e = sub.add_parser("eval", help="score result files against ground truth")
  e.add_argument("--gt", nargs="+", required=True, metavar="SEQ_DIR")
  e.add_argument("--results", required=True, metavar="OUT_DIR")
  e.add_argument("--json", metavar="FILE", help="also write all metrics as JSON")

  d = sub.add_parser("demo", help="generate a synthetic scene, track, evaluate, render")
  d.add_argument("--out", default="runs/demo", metavar="DIR")
  d.add_argument("--seed", type=int, default=0)
  d.add_argument("--config", default="kalman", metavar="NAME_OR_FILE")
  d.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  return p


def main(argv: list[str] | None = None) -> int:
  args = _parser().parse_args(argv)
  from mot_jax import runner
  try:
    if args.command == "track":
      runner.track_command(args.seqs, args.out, args.config, args.set, args.workers,
                           pin=not args.no_pin)
    elif args.command == "eval":
      runner.eval_command(args.gt, args.results, args.json)
    else:
      runner.demo_command(args.out, args.seed, args.config, args.set)
  except (DataFormatError, ValueError, FileNotFoundError) as e:
    print(f"mot-jax {args.command}: error: {e}", file=sys.stderr)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())
