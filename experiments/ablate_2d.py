"""Ablations of the 2D LSTM motion model: loss weights, eq. 2's mask, anchors, features.

    python experiments/ablate_2d.py --steps 1000 --out out/ablation_2d.md

Each variant is the default config (experiments/configs/lstm_2d.py) plus a few overrides,
trained for --steps steps in runs/ablate_2d/<name> (a rerun skips finished variants) and
evaluated on the held-out tracklets. Writes one markdown table (and the rows as JSON).
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

from mot_jax import config_utils
from mot_jax.data import tracklets
from mot_jax.eval import prediction as predict_eval
from mot_jax.motion import lstm
from mot_jax.training import train_motion

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "experiments/configs/lstm_2d.py")

# (name, config variant, overrides[, index of the variant whose weights are re-decoded]):
# decoding-only variants (model.point_estimate) reuse a trained variant's weights.
VARIANTS = [
    ("default", "", []),
    ("argmax decoding (the paper)", "", ["model.point_estimate=argmax"], 0),
    ("reg_mask=pred (eq. 2 as written)", "", ["loss.reg_mask=pred"]),
    ("reg_mask=pred + argmax decoding", "", ["loss.reg_mask=pred",
                                             "model.point_estimate=argmax"], 2),
    ("lambda_c=0.5, lambda_r=2", "", ["loss.lambda_c=0.5", "loss.lambda_r=2.0"]),
    ("lambda_c=2, lambda_r=0.5", "", ["loss.lambda_c=2.0", "loss.lambda_r=0.5"]),
    ("lambda_r=0 (offsets R untrained, still added)", "", ["loss.lambda_r=0.0"]),
    ("quantile anchors", "", ["model.anchor_mode=quantile"]),
    ("signed fixed anchors", "", ["model.anchor_mode=fixed",
                                  "model.anchors=[-3,-1,-0.3,0,0.3,1,3]"]),
    ("paper anchors, scale 100", "", ["model.anchor_mode=fixed",
                                      "model.anchors=[0,0.1,0.5,0.8]"]),
    ("paper (anchors {0,.1,.5,.8}, scale 1, mask pred)", "paper", []),
    ("no size/position inputs", "", ["model.features=['delta','conf','missed']"]),
    ("no augmentation", "", ["data.p_clean=1.0", "data.p_drop=0.0", "data.p_gap=0.0"]),
    ("default, seed=1 (run-to-run noise)", "", ["seed=1"]),
]


def redecode(trained: Path, workdir: Path, config, data_root):
  """Evaluates a trained variant's weights under another decoding (model.point_estimate)."""
  params, model_cfg = lstm.load_weights(trained / "lstm_2d")
  model_cfg = dataclasses.replace(model_cfg, point_estimate=config.model.point_estimate)
  ev = predict_eval.evaluate(params, model_cfg,
                             tracklets.load_tracklets(data_root, config.data, "val"))
  workdir.mkdir(parents=True, exist_ok=True)
  (workdir / "eval.json").write_text(json.dumps(ev, indent=2) + "\n")
  return ev


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=1000)
  parser.add_argument("--workdir", default="runs/ablate_2d")
  parser.add_argument("--data-root", default=None)
  parser.add_argument("--out", default="out/ablation_2d.md")
  parser.add_argument("--only", default=None, help="comma-separated variant indices")
  args = parser.parse_args(argv)
  only = None if args.only is None else {int(i) for i in args.only.split(",")}
  rows = []
  for i, (name, variant, overrides, *reuse) in enumerate(VARIANTS):
    if only is not None and i not in only:
      continue
    spec = f"{CONFIG}:{variant}" if variant else CONFIG
    config = config_utils.apply_overrides(config_utils.load_config_file(spec),
                                          overrides + [f"num_steps={args.steps}"])
    workdir = Path(args.workdir) / f"{i:02d}"
    t0 = time.perf_counter()
    if (workdir / "eval.json").exists():
      ev = json.loads((workdir / "eval.json").read_text())
    elif reuse:
      ev = redecode(Path(args.workdir) / f"{reuse[0]:02d}", workdir, config, args.data_root)
    else:
      ev = train_motion.train_and_evaluate(config, workdir, args.data_root)["eval"]
    rows.append({"name": name, "overrides": overrides or ([f"config :{variant}"] if variant
                                                          else []),
                 "eval": ev, "seconds": time.perf_counter() - t0})
    print(f"{name}: KITTI IoU {ev['kitti']['lstm']['avg_iou']:.2f}, MOT17 IoU "
          f"{ev['mot17']['lstm']['avg_iou']:.2f} ({rows[-1]['seconds']:.0f} s)", flush=True)
  ref = {s: rows[0]["eval"][s]["kalman"] for s in ("kitti", "mot17")}
  lines = [f"LSTM variants, {args.steps} training steps each; held-out next-frame prediction "
           "(KITTI val.seqmap, MOT17-10/13). Kalman reference: " + "; ".join(
               f"{s.upper()} avg IoU {k['avg_iou']:.2f}, AP {k['ap50']:.3f}, 5-step "
               f"{k['center_err_5']:.1f} px" for s, k in ref.items()) + ".", "",
           "| # | variant | KITTI IoU | KITTI AP@.5 | KITTI 5-step (px) | MOT17 IoU | MOT17 AP@.5 | "
           "MOT17 5-step (px) | KITTI cov. 2sd |",
           "|---|---|---|---|---|---|---|---|---|"]
  for i, r in enumerate(rows):
    k, m = r["eval"]["kitti"]["lstm"], r["eval"]["mot17"]["lstm"]
    lines.append(f"| {i} | {r['name']} | {k['avg_iou']:.2f} | {k['ap50']:.3f} | "
                 f"{k['center_err_5']:.1f} | {m['avg_iou']:.2f} | {m['ap50']:.3f} | "
                 f"{m['center_err_5']:.1f} | {k['coverage_2sd']:.2f} |")
  out = Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text("\n".join(lines) + "\n")
  out.with_suffix(".json").write_text(json.dumps(rows, indent=2) + "\n")
  print("\n".join(lines))


if __name__ == "__main__":
  main()
