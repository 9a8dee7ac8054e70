"""Ablations of the 2D LSTM motion model (loss weights, eq. 2's mask, anchors, features) as a
training sweep: ``make ablate-2d`` = ``mot-jax sweep experiments/sweeps/ablate_2d.py --workdir
runs/ablate_2d_sweep --out out/ablation_2d``.

Each entry trains the default config (experiments/configs/lstm_2d.py, or its ``paper``
variant) with a few overrides for :data:`STEPS` steps and is scored on the held-out tracklets
(KITTI val.seqmap, MOT17-10/13; mot_jax/eval/prediction.py). Decoding-only entries
(``model.point_estimate``) reuse a trained entry's weights (the same training job, its key is
the training config) with the model key changed after training. Expected run time: about 1.5
min per trained entry at 1000 steps on 2 cores.
"""

from mot_jax.sweep import Entry, Sweep, Train

STEPS = 1000
CONFIG = "experiments/configs/lstm_2d.py"

# (name, config variant, training overrides, tracking/evaluation-time model overrides)
VARIANTS = [
    ("default", "", [], []),
    ("argmax decoding (the paper)", "", [], ["point_estimate=argmax"]),
    ("reg_mask=pred (eq. 2 as written)", "", ["loss.reg_mask=pred"], []),
    ("reg_mask=pred + argmax decoding", "", ["loss.reg_mask=pred"], ["point_estimate=argmax"]),
    ("lambda_c=0.5, lambda_r=2", "", ["loss.lambda_c=0.5", "loss.lambda_r=2.0"], []),
    ("lambda_c=2, lambda_r=0.5", "", ["loss.lambda_c=2.0", "loss.lambda_r=0.5"], []),
    ("lambda_r=0 (offsets R untrained, still added)", "", ["loss.lambda_r=0.0"], []),
    ("quantile anchors", "", ["model.anchor_mode=quantile"], []),
    ("signed fixed anchors", "", ["model.anchor_mode=fixed",
                                  "model.anchors=[-3,-1,-0.3,0,0.3,1,3]"], []),
    ("paper anchors, scale 100", "", ["model.anchor_mode=fixed",
                                      "model.anchors=[0,0.1,0.5,0.8]"], []),
    ("paper anchors {0,.1,.5,.8}, scale 1, mask pred, argmax (still feeds conf, missed, size; "
     "augmented)", "paper", [], []),
    ("no size/position inputs", "", ["model.features=['delta','conf','missed']"], []),
    ("no augmentation", "", ["data.p_clean=1.0", "data.p_drop=0.0", "data.p_gap=0.0"], []),
    ("default, seed=1 (run-to-run noise)", "", ["seed=1"], []),
    ("paper literal (deltas only, anchors {0,.1,.5,.8}, scale 1, argmax, mask pred, no "
     "augmentation)", "paper", ["model.features=['delta']", "data.p_clean=1.0",
                                "data.p_drop=0.0", "data.p_gap=0.0"], []),
]


def get_sweep(steps: int = STEPS) -> Sweep:
  entries = []
  for i, (name, variant, overrides, model) in enumerate(VARIANTS):
    train = Train(trainer="motion2d", config=f"{CONFIG}:{variant}" if variant else CONFIG,
                  overrides=tuple(overrides) + (f"num_steps={steps}",),
                  model_overrides=tuple(model))
    entries.append(Entry(name=f"{i}: {name}", config="lstm", train=train))
  return Sweep(
      name="ablate_2d",
      kind="train",
      entries=tuple(entries),
      metric="kitti.lstm.avg_iou",
      report=("kitti.lstm.avg_iou", "kitti.lstm.ap50", "kitti.lstm.center_err_5",
              "mot17.lstm.avg_iou", "mot17.lstm.ap50", "mot17.lstm.center_err_5",
              "kitti.lstm.coverage_2sd"),
      bootstrap=0,
  )
