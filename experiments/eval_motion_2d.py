"""Next-frame prediction on held-out gt tracklets: LSTM vs constant-velocity Kalman.

    python experiments/eval_motion_2d.py --weights mot_jax/weights/lstm_2d \
        --out out/motion_eval_2d.json

The held-out sequences are those of the training config's DataConfig (KITTI val.seqmap,
MOT17-10/13, MOT15 ETH-Sunnyday/KITTI-13/TUD-Campus). Metrics are defined in
mot_jax/motion/predict_eval.py. Prints a markdown table; writes JSON and the table (.md).
"""

import argparse
import json
import time
from pathlib import Path

from mot_jax import config_utils
from mot_jax.data import tracklets
from mot_jax.eval import prediction as predict_eval
from mot_jax.motion import lstm

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--weights", default=str(lstm.DEFAULT_WEIGHTS.with_suffix("")))
  parser.add_argument("--config", default=str(ROOT / "experiments/configs/lstm_2d.py"),
                      help="training config whose data split is evaluated")
  parser.add_argument("--data-root", default=None)
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--out", default="out/motion_eval_2d.json")
  args = parser.parse_args(argv)
  config = config_utils.apply_overrides(config_utils.load_config_file(args.config), args.set)
  params, model_cfg = lstm.load_weights(args.weights)
  held_out = tracklets.load_tracklets(args.data_root, config.data, "val")
  t0 = time.perf_counter()
  results = predict_eval.evaluate(params, model_cfg, held_out)
  results["_meta"] = {"weights": str(args.weights), "seconds": time.perf_counter() - t0,
                      "data": config_utils.to_dict(config.data)}
  table = predict_eval.markdown_table({k: v for k, v in results.items() if k != "_meta"})
  out = Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(results, indent=2) + "\n")
  out.with_suffix(".md").write_text(table + "\n")
  print(table)
  print(f"wrote {out} and {out.with_suffix('.md')} ({results['_meta']['seconds']:.1f} s)")


if __name__ == "__main__":
  main()
