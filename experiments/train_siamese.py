"""Trains the Siamese appearance embedding; rerunning the same command resumes.

    python experiments/train_siamese.py                     # writes runs/siamese only
    python experiments/train_siamese.py --workdir runs/siamese --export mot_jax/weights/siamese
                                       # also replaces the committed weights (make export-siamese)

Errors in the input (config, data root, --set keys) print one line and exit 2 (--debug: the
traceback too).

The run recipes, training sets and run time are in experiments/configs/siamese.py.
"""

import argparse
import json
import logging
import shutil
from pathlib import Path

from mot_jax import config_utils, errors
from mot_jax.training import train_siamese

DEFAULT_CONFIG = str(Path(__file__).parent / "configs" / "siamese.py")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--config", default=DEFAULT_CONFIG, help="config.py[:variant]")
  parser.add_argument("--workdir", default=None,
                      help="default: runs/siamese, plus the --set overrides in its name")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="config override, e.g. --set loss.kind=triplet (repeatable)")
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
  args.workdir = args.workdir or config_utils.workdir_for("runs/siamese", args.set)
  summary = train_siamese.train_and_export(config, args.workdir, args.data_root,
                                           stop_after=args.stop_after)
  if args.export and summary["steps"] >= config.num_steps:
    export = Path(args.export).with_suffix("")
    export.parent.mkdir(parents=True, exist_ok=True)
    for ext in (".msgpack", ".json"):
      shutil.copyfile(Path(args.workdir) / f"siamese{ext}", export.with_suffix(ext))
    print(f"exported weights to {export}.msgpack / .json")
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  raise SystemExit(main())
