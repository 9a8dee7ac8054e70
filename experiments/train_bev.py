"""Trains the BEV LSTM (eq. 7-11); rerunning the same command resumes.

    python experiments/train_bev.py --workdir runs/bev_lstm --export mot_jax/weights/bev_lstm

A short run (a smoke test): ``--workdir runs/bev_short --set num_steps=20``; ``--stop-after N``
stops after N steps as an interruption would, and rerunning the same command resumes. The run
recipe, variants, expected result and run time are in experiments/configs/bev.py. A failure
prints one line ``train_bev.py: error: ...`` and exits with code 2 (``--debug``: traceback).
"""

import argparse
import json
import logging
import shutil
import sys
from pathlib import Path

from mot_jax import config_utils, errors
from mot_jax.runner import check_output_file, check_output_folder
from mot_jax.training import train_bev
from mot_jax.errors import InputError

DEFAULT_CONFIG = str(Path(__file__).parent / "configs" / "bev.py")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--config", default=DEFAULT_CONFIG, help="config.py[:variant]")
  parser.add_argument("--workdir", default=None,
                      help="default: runs/bev_lstm, plus the --set overrides in its name")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="config override, e.g. --set loss.xi_lr=0.1 (repeatable)")
  parser.add_argument("--export", default=None,
                      help="also write the weights to EXPORT.msgpack + EXPORT.json")
  parser.add_argument("--stop-after", type=int, default=None,
                      help="stop after this many steps (an interruption; rerun to resume)")
  parser.add_argument("--debug", action="store_true",
                      help="on an error, also print the Python traceback")
  args = parser.parse_args(argv)
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", force=True)
  logging.getLogger("absl").setLevel(logging.WARNING)
  config = config_utils.apply_overrides(config_utils.load_config_file(args.config), args.set)
  config_utils.check_num_steps(config)
  args.workdir = args.workdir or config_utils.workdir_for("runs/bev_lstm", args.set)
  if args.stop_after is not None and args.stop_after < 1:
    raise InputError(f"--stop-after must be >= 1, got {args.stop_after}")
  check_output_folder(args.workdir)
  export = Path(args.export).with_suffix("") if args.export else None
  if export is not None:
    check_output_file(export.with_suffix(".msgpack"))
  summary = train_bev.train_and_evaluate(config, args.workdir, args.data_root,
                                         stop_after=args.stop_after)
  name = train_bev.WEIGHTS_NAME
  if export is not None and "eval" in summary:
    export.parent.mkdir(parents=True, exist_ok=True)
    for ext in (".msgpack", ".json"):
      shutil.copyfile(Path(args.workdir) / f"{name}{ext}", export.with_suffix(ext))
    print(f"exported weights to {export}.msgpack / .json")
  elif export is not None:
    errors.warn(f"not exported to {export}: the run stopped at step {summary['steps']} of "
                f"{config.num_steps} (rerun without --stop-after to finish and export)")
  if "eval" in summary:
    print((Path(args.workdir) / "eval.md").read_text())
  print(json.dumps({k: v for k, v in summary.items() if k != "eval"}, indent=2))


if __name__ == "__main__":
  sys.exit(main())
