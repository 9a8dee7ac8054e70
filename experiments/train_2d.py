"""Trains the 2D LSTM motion model; rerunning the same command resumes.

    python experiments/train_2d.py --workdir runs/lstm_2d --export mot_jax/weights/lstm_2d

The run recipe, expected result and run time are in experiments/configs/lstm_2d.py.
"""

import argparse
import json
import logging
import shutil
from pathlib import Path

from mot_jax import config_utils
from mot_jax.motion import lstm
from mot_jax.training import train_motion

DEFAULT_CONFIG = str(Path(__file__).parent / "configs" / "lstm_2d.py")


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--config", default=DEFAULT_CONFIG, help="config.py[:variant]")
  parser.add_argument("--workdir", default="runs/lstm_2d")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="config override, e.g. --set loss.lambda_c=0.5 (repeatable)")
  parser.add_argument("--export", default=None,
                      help="also write the weights to EXPORT.msgpack + EXPORT.json")
  parser.add_argument("--stop-after", type=int, default=None,
                      help="stop after this many steps (an interruption; rerun to resume)")
  args = parser.parse_args(argv)
  logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", force=True)
  logging.getLogger("absl").setLevel(logging.WARNING)
  config = config_utils.apply_overrides(config_utils.load_config_file(args.config),
                                        lstm.with_explicit_anchors(args.set))
  summary = train_motion.train_and_evaluate(config, args.workdir, args.data_root,
                                            stop_after=args.stop_after)
  if args.export and "eval" in summary:
    export = Path(args.export).with_suffix("")
    export.parent.mkdir(parents=True, exist_ok=True)
    for ext in (".msgpack", ".json"):
      shutil.copyfile(Path(args.workdir) / f"lstm_2d{ext}", export.with_suffix(ext))
    print(f"exported weights to {export}.msgpack / .json")
  if "eval" in summary:
    print((Path(args.workdir) / "eval.md").read_text())
  print(json.dumps({k: v for k, v in summary.items() if k != "eval"}, indent=2))


if __name__ == "__main__":
  main()
