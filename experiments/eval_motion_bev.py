"""BEV LSTM vs AB3DMOT's 3D Kalman on KITTI val tracklets, and the eq. 9 / eq. 11 ablation.

    python experiments/eval_motion_bev.py --root runs/bev_ablation

trains (or resumes, or reuses when finished) one run per variant of experiments/configs/bev.py
in ``ROOT/<variant>`` (the default variant in ``--default-workdir``, runs/bev_lstm, where
``make train-bev`` trains it) and evaluates every variant, the 3D Kalman filter and the no-motion
predictor on the same val.seqmap tracklets (:func:`mot_jax.training.train_bev.evaluate`):
per-parameter next-frame error, BEV centre error, 3D / BEV IoU, and the rate of overlapping
predicted BEV boxes among object pairs whose true boxes are disjoint, with exact ("clean") and
jittered ("noisy") inputs. ``--variants default,no_penalty`` picks variants; ``--weights
NAME=PATH`` adds exported weights (e.g. ``committed=mot_jax/weights/bev_lstm``) without
training. Writes ``ROOT/ablation.md`` and ``ROOT/ablation.json``. Each training run takes ~5
minutes on 2 CPU cores (see experiments/configs/bev.py).
"""

import argparse
import json
import logging
import sys
from pathlib import Path

from mot_jax import config_utils, errors
from mot_jax.motion import bev_lstm
from mot_jax.training import train_bev
from mot_jax.errors import InputError

CONFIG = Path(__file__).parent / "configs" / "bev.py"


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--root", default="runs/bev_ablation", help="one workdir per variant")
  parser.add_argument("--default-workdir", default="runs/bev_lstm",
                      help="workdir of the 'default' variant (the one make train-bev writes)")
  parser.add_argument("--variants",
                      default="default,no_penalty,fixed_xi,minimise_xi,gt_reference,"
                              "strong_penalty",
                      help="comma-separated variants of experiments/configs/bev.py")
  parser.add_argument("--weights", action="append", default=[], metavar="NAME=PATH",
                      help="also evaluate exported weights PATH(.msgpack/.json) as NAME")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override for every variant, e.g. --set num_steps=300")
  parser.add_argument("--debug", action="store_true", help="print the traceback on an error")
  args = parser.parse_args(argv)
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", force=True)
  logging.getLogger("absl").setLevel(logging.WARNING)
  root = Path(args.root)
  variants = [v for v in args.variants.split(",") if v]
  models, extra = {}, {}
  config = None
  for variant in variants:
    config = config_utils.apply_overrides(
        config_utils.load_config_file(f"{CONFIG}:{variant}"), args.set)
    workdir = Path(args.default_workdir) if variant == "default" else root / variant
    summary = train_bev.train_and_evaluate(config, workdir, args.data_root,
                                           evaluate_after=False)
    if summary["steps"] < config.num_steps:
      raise InputError(f"{workdir}: stopped at step {summary['steps']} of {config.num_steps}")
    models[variant] = bev_lstm.load_default(workdir / train_bev.WEIGHTS_NAME)
    weights = json.loads((workdir / "loss_weights.json").read_text())
    extra[variant] = {"xi_car_car": weights["xi_car_car"], "xi_abs_max": weights["xi_abs_max"],
                      "penalty": config.loss.penalty,
                      "reference": config.loss.penalty_reference,
                      "penalty_weight": config.loss.penalty_weight}
  for item in args.weights:
    name, sep, path = item.partition("=")
    if not sep or not name or not path:
      raise InputError(f"--weights {item!r}: expected NAME=PATH")
    models[name] = bev_lstm.load_default(path)
  if not models:
    raise InputError("nothing to evaluate: give --variants and/or --weights")
  if config is None:
    config = config_utils.load_config_file(str(CONFIG))
  _, val_tr, _, _ = train_bev.load_data(config, args.data_root)
  results = train_bev.evaluate(models, val_tr, config.data, seed=config.seed)
  results["variants"] = extra
  root.mkdir(parents=True, exist_ok=True)
  (root / "ablation.json").write_text(json.dumps(results, indent=2) + "\n")
  table = train_bev.markdown_table(results) + "\n\n" + ablation_table(results)
  (root / "ablation.md").write_text(table + "\n")
  print(table)


def ablation_table(results: dict) -> str:
  """Overlap rates and errors per predictor, both input settings side by side."""
  head = ("| predictor | eq. 9 / xi | final abs(xi) car-car | BEV centre err clean (m) | "
          "noisy (m) | 3D IoU clean % | noisy % | overlap rate clean % | noisy % |")
  lines = [head, "|" + "---|" * (head.count("|") - 1)]
  for name, c in results["clean"].items():
    n = results["noisy"][name]
    v = results.get("variants", {}).get(name, {})
    mode = {"dual": "dual ascent", "fixed": "fixed xi = 1", "minimise": "minimised",
            "none": "no penalty"}.get(v.get("penalty"), "-")
    if v.get("reference") == "gt":
      mode += ", excess over gt"
    if v.get("penalty_weight", 1.0) != 1.0:
      mode += f", weight {v['penalty_weight']:g}"
    xi = f"{v['xi_car_car']:.3f}" if "xi_car_car" in v else "-"
    lines.append(f"| {name} | {mode} | {xi} | {c['mae_centre_bev']:.3f} | "
                 f"{n['mae_centre_bev']:.3f} | {c['iou3d']:.2f} | {n['iou3d']:.2f} | "
                 f"{100 * c['overlap_rate']:.3f} | {100 * n['overlap_rate']:.3f} |")
  return "\n".join(lines)


if __name__ == "__main__":
  sys.exit(main())
