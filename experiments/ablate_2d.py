"""Ablations of the 2D LSTM motion model: loss weights, eq. 2's mask, anchors, features.

    python experiments/ablate_2d.py --steps 1000 --out out/ablation_2d

The grid is the training sweep experiments/sweeps/ablate_2d.py (``make ablate-2d`` runs it
with ``mot-jax sweep``); this script runs it with another step count or a subset of its
entries. Each entry is the default config (experiments/configs/lstm_2d.py) plus a few
overrides, trained for --steps steps in the sweep's cache (``--workdir``, keyed by the whole
training config, so a rerun skips finished entries and any change trains anew) and evaluated
on the held-out tracklets; decoding-only entries reuse a trained entry's weights. Writes
OUT/sweep.md (one table), sweep.json and sweep.png. A failure prints one line
``ablate_2d.py: error: ...`` and exits with code 2.
"""

import argparse
import dataclasses
import sys
from pathlib import Path

from mot_jax import errors
from mot_jax.errors import InputError

DEFINITION = Path(__file__).resolve().parent / "sweeps" / "ablate_2d.py"


def ablation_sweep(steps: int, only=None):
  """The definition at ``steps`` steps, restricted to the entries of indices ``only``."""
  from mot_jax.config_utils import exec_config_module
  if steps < 1:
    raise InputError(f"--steps must be >= 1, got {steps}")
  sweep = exec_config_module(DEFINITION).get_sweep(steps)
  if only is not None:
    n = len(sweep.entries)
    bad = sorted(i for i in only if not 0 <= i < n)
    if bad:
      raise InputError(f"--only: no variant {bad[0]} (indices 0..{n - 1})")
    sweep = dataclasses.replace(sweep, entries=tuple(e for i, e in enumerate(sweep.entries)
                                                     if i in only))
  return sweep


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=1000)
  parser.add_argument("--workdir", default="runs/ablate_2d_sweep")
  parser.add_argument("--data-root", default=None)
  parser.add_argument("--out", default="out/ablation_2d")
  parser.add_argument("--only", default=None, help="comma-separated variant indices")
  parser.add_argument("--workers", type=int, default=1, help="local worker processes")
  parser.add_argument("--debug", action="store_true",
                      help="on an error, also print the Python traceback")
  args = parser.parse_args(argv)
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  from mot_jax.sweep import run as sweep_run
  from mot_jax.sweep import tables
  only = None
  if args.only is not None:
    try:
      only = {int(i) for i in args.only.split(",")}
    except ValueError:
      raise InputError(f"--only {args.only!r}: expected comma-separated variant indices") from None
  summary = sweep_run.run_sweep(ablation_sweep(args.steps, only), args.workdir, args.out,
                                data_root=args.data_root, workers=args.workers)
  print(tables.markdown(summary))


if __name__ == "__main__":
  sys.exit(main())
