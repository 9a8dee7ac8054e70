"""A training loss-weight ablation of the 2D LSTM (eq. 1-2's lambda_C x lambda_R) as a sweep:
``mot-jax sweep experiments/sweeps/loss_weights_2d.py --workdir runs/loss_weights_2d --out
out/loss_weights_2d --workers 2``. Each entry is a training job
(experiments/configs/lstm_2d.py, :data:`STEPS` steps, the grid's overrides) followed by its
held-out next-frame evaluation (KITTI val.seqmap, MOT17-10/13); the plot shows KITTI avg IoU
against each weight. Measured times: docs/sweeps.md.
"""

from mot_jax.sweep import Sweep, Train, grid

STEPS = 20  # an example of the mechanics; real ablations train 300-1000 steps


def get_sweep() -> Sweep:
  train = Train(trainer="motion2d", config="experiments/configs/lstm_2d.py",
                overrides=(f"num_steps={STEPS}",))
  return Sweep(
      name="loss_weights_2d",
      kind="train",
      entries=tuple(grid("lstm", {"loss.lambda_c": [0.5, 1.0], "loss.lambda_r": [0.5, 2.0]},
                         train=train, on="train")),
      metric="kitti.lstm.avg_iou",
      report=("kitti.lstm.avg_iou", "kitti.lstm.ap50", "mot17.lstm.avg_iou",
              "mot17.lstm.ap50"),
      bootstrap=0,
  )
