"""Ablations of the 2D LSTM motion model: loss weights, eq. 2's mask, anchors, features.

    python experiments/ablate_2d.py --steps 1000 --out out/ablation_2d.md

Each variant is the default config (experiments/configs/lstm_2d.py) plus a few overrides,
trained for --steps steps in runs/ablate_2d/<index>-<config hash> and evaluated on the held-out
tracklets. A rerun skips finished variants whose full config (--steps included) is unchanged;
any change trains anew in its own folder. Writes one markdown table (and the rows as JSON).
A failure prints one line ``ablate_2d.py: error: ...`` and exits with code 2.
"""

import argparse
import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

from mot_jax import config_utils, errors
from mot_jax.data.motchallenge import write_atomic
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
    ("paper anchors {0,.1,.5,.8}, scale 1, mask pred, argmax (still feeds conf, missed, size; "
     "augmented)", "paper", []),
    ("no size/position inputs", "", ["model.features=['delta','conf','missed']"]),
    ("no augmentation", "", ["data.p_clean=1.0", "data.p_drop=0.0", "data.p_gap=0.0"]),
    ("default, seed=1 (run-to-run noise)", "", ["seed=1"]),
    # The paper exactly (Sec. III-A): normalised deltas as the only input, anchors
    # {0, .1, .5, .8}, target scale 1, argmax decoding, eq. 2's predicted-bin mask, no
    # augmentation (appended last so that the other variants keep their indices).
    ("paper literal (deltas only, anchors {0,.1,.5,.8}, scale 1, argmax, mask pred, no "
     "augmentation)", "paper", ["model.features=['delta']", "data.p_clean=1.0",
                                "data.p_drop=0.0", "data.p_gap=0.0"]),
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


def variant_dir(workdir: str | Path, index: int, config) -> Path:
  """``workdir/<index>-<hash of the whole config>``: results are reused only for the same
  config (a rerun with other --steps or overrides does not pick up old numbers)."""
  text = json.dumps(config_utils.to_dict(config), sort_keys=True, default=str)
  return Path(workdir) / f"{index:02d}-{hashlib.sha1(text.encode()).hexdigest()[:10]}"


def variant_configs(steps: int) -> list:
  """The config of every variant, trained for ``steps`` steps."""
  configs = []
  for _, variant, overrides, *_ in VARIANTS:
    spec = f"{CONFIG}:{variant}" if variant else CONFIG
    configs.append(config_utils.apply_overrides(config_utils.load_config_file(spec),
                                                overrides + [f"num_steps={steps}"]))
  return configs


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=1000)
  parser.add_argument("--workdir", default="runs/ablate_2d")
  parser.add_argument("--data-root", default=None)
  parser.add_argument("--out", default="out/ablation_2d.md")
  parser.add_argument("--only", default=None, help="comma-separated variant indices")
  parser.add_argument("--debug", action="store_true",
                      help="on an error, also print the Python traceback")
  args = parser.parse_args(argv)
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  from mot_jax.runner import check_output_file, check_output_folder
  if args.steps < 1:
    raise ValueError(f"--steps must be >= 1, got {args.steps}")
  only = None
  if args.only is not None:
    try:
      only = {int(i) for i in args.only.split(",")}
    except ValueError:
      raise ValueError(f"--only {args.only!r}: expected comma-separated variant indices "
                       f"0..{len(VARIANTS) - 1}") from None
    bad = sorted(i for i in only if not 0 <= i < len(VARIANTS))
    if bad:
      raise ValueError(f"--only: no variant {bad[0]} (indices 0..{len(VARIANTS) - 1})")
  check_output_folder(args.workdir)
  out = check_output_file(args.out)
  configs = variant_configs(args.steps)
  rows = []
  for i, ((name, variant, overrides, *reuse), config) in enumerate(zip(VARIANTS, configs)):
    if only is not None and i not in only:
      continue
    workdir = variant_dir(args.workdir, i, config)
    t0 = time.perf_counter()
    if (workdir / "eval.json").exists():
      ev = json.loads((workdir / "eval.json").read_text())
    elif reuse:
      trained = variant_dir(args.workdir, reuse[0], configs[reuse[0]])
      if not (trained / "lstm_2d.json").exists():
        ev = train_motion.train_and_evaluate(configs[reuse[0]], trained, args.data_root)["eval"]
      ev = redecode(trained, workdir, config, args.data_root)
    else:
      ev = train_motion.train_and_evaluate(config, workdir, args.data_root)["eval"]
    rows.append({"index": i, "name": name, "overrides": overrides or ([f"config :{variant}"] if variant
                                                          else []),
                 "eval": ev, "seconds": time.perf_counter() - t0})
    print(f"{name}: KITTI IoU {ev['kitti']['lstm']['avg_iou']:.2f}, MOT17 IoU "
          f"{ev['mot17']['lstm']['avg_iou']:.2f} ({rows[-1]['seconds']:.0f} s)", flush=True)
  ref = {s: rows[0]["eval"][s]["kalman"] for s in ("kitti", "mot17")}
  lines = [f"LSTM variants, {args.steps} training steps each; held-out next-frame prediction "
           "(KITTI val.seqmap, MOT17-10/13). Kalman reference: " + "; ".join(
               f"{s.upper()} avg IoU {k['avg_iou']:.2f}, AP {k['ap50']:.3f}, 5-step "
               f"{k['center_err_5']:.1f} px" for s, k in ref.items()) + ".", "",
           "| # | variant | KITTI IoU | KITTI AP@.5 | KITTI 5-step (px) | MOT17 IoU | "
           "MOT17 AP@.5 | MOT17 5-step (px) | KITTI cov. 2sd |",
           "|---|---|---|---|---|---|---|---|---|"]
  for r in rows:
    k, m = r["eval"]["kitti"]["lstm"], r["eval"]["mot17"]["lstm"]
    lines.append(f"| {r['index']} | {r['name']} | {k['avg_iou']:.2f} | {k['ap50']:.3f} | "
                 f"{k['center_err_5']:.1f} | {m['avg_iou']:.2f} | {m['ap50']:.3f} | "
                 f"{m['center_err_5']:.1f} | {k['coverage_2sd']:.2f} |")
  write_atomic(out, "\n".join(lines) + "\n")
  write_atomic(out.with_suffix(".json"), json.dumps(rows, indent=2) + "\n")
  print("\n".join(lines))


if __name__ == "__main__":
  sys.exit(main())
