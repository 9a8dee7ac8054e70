"""Next-frame prediction on held-out gt tracklets: LSTM vs constant-velocity Kalman.

    python experiments/eval_motion_2d.py --weights mot_jax/weights/lstm_2d \
        --out out/motion_eval_2d.json

The held-out sequences are those of the training config's DataConfig (KITTI val.seqmap,
MOT17-10/13, MOT15 ETH-Sunnyday/KITTI-13/TUD-Campus). Metrics are defined in
mot_jax/eval/prediction.py. Prints a markdown table; writes JSON and the table (.md).
A failure prints one line ``eval_motion_2d.py: error: ...`` and exits with code 2.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from mot_jax import config_utils, errors
from mot_jax.data.motchallenge import write_atomic
from mot_jax.data import tracklets
from mot_jax.eval import prediction as predict_eval
from mot_jax.motion import lstm
from mot_jax.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--weights", default=str(lstm.DEFAULT_WEIGHTS.with_suffix("")))
  parser.add_argument("--config", default=str(ROOT / "experiments/configs/lstm_2d.py"),
                      help="training config whose data split is evaluated")
  parser.add_argument("--data-root", default=None)
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--out", default="out/motion_eval_2d.json")
  parser.add_argument("--debug", action="store_true",
                      help="on an error, also print the Python traceback")
  args = parser.parse_args(argv)
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  from mot_jax.runner import check_output_file
  config = config_utils.apply_overrides(config_utils.load_config_file(args.config), args.set)
  out = check_output_file(args.out)
  weights = Path(args.weights).with_suffix("")
  missing = [str(p) for p in (weights.with_suffix(".msgpack"), weights.with_suffix(".json"))
             if not p.is_file()]
  if missing:
    raise InputError(f"--weights {args.weights}: expected PATH.msgpack and PATH.json, missing "
                     f"{', '.join(missing)}")
  params, model_cfg = lstm.load_weights(weights)
  held_out = tracklets.load_tracklets(args.data_root, config.data, "val")
  t0 = time.perf_counter()
  results = predict_eval.evaluate(params, model_cfg, held_out)
  results["_meta"] = {"weights": str(args.weights), "seconds": time.perf_counter() - t0,
                      "data": config_utils.to_dict(config.data)}
  table = predict_eval.markdown_table({k: v for k, v in results.items() if k != "_meta"})
  write_atomic(out, json.dumps(results, indent=2) + "\n")
  write_atomic(out.with_suffix(".md"), table + "\n")
  print(table)
  print(f"wrote {out} and {out.with_suffix('.md')} ({results['_meta']['seconds']:.1f} s)")


if __name__ == "__main__":
  sys.exit(main())
