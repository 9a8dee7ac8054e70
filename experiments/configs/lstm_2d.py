"""Default config of the 2D LSTM anchor motion model (paper Sec. III-A).

Command (from the project root; ``make train-2d ARGS="..."`` forwards here)::

    python experiments/train_2d.py --workdir runs/lstm_2d --export mot_jax/weights/lstm_2d \
        --export-set coast_mode=kalman --export-set coast_after=1

(the ``--export-set`` keys are tracking-time settings written into the exported JSON only).

Variants: ``--config experiments/configs/lstm_2d.py:paper`` is the paper's literal setting
(anchors {0, 0.1, 0.5, 0.8} on deltas normalised by the image size, no target scaling, the
Huber term masked by argmax(C_pred) as in eq. 2). Override any field with
``--set loss.lambda_c=0.5 --set model.anchors=[-0.1,0,0.1]``.

Data: gt tracklets of MOT17-02/04/05, MOT15 ADL-Rundle-6, ETH-Bahnhof, KITTI-17, PETS09-S2L1,
Venice-2 and KITTI tracking train.seqmap; held out (every reported number): MOT17-10/13, MOT15
ETH-Sunnyday, KITTI-13, TUD-Campus and KITTI val.seqmap.

Expected result (held-out next-frame prediction from exact gt boxes, see
``mot_jax/eval/prediction.py``; Kalman = the tracker's Deep SORT constant-velocity filter,
``mot_jax/motion/kalman.py``), for the committed ``mot_jax/weights/lstm_2d``, printed by
``make eval-motion-2d`` (5-step = coasting, which this model does on its Kalman filter, so the
5-step columns equal Kalman's)::

    set           predictor  avg IoU %  AP@0.5  centre err 1-step  5-step (px)
    KITTI val     LSTM         81.42    0.911        5.83            27.76
                  Kalman       76.74    0.828        7.79            27.76
    MOT17-10/13   LSTM         85.69    0.968        3.44            13.23
                  Kalman       83.67    0.973        3.63            13.23
    MOT15 (3)     LSTM         77.89    0.886        6.97            20.48
                  Kalman       76.78    0.827        7.05            20.48

Training ends at loss ~8.39 (the last logged training batch). Reruns of the same command agree
to float rounding, not bit for bit: one rerun's weights differed by up to 0.016, with every
``make baselines`` LSTM row identical.

Expected run time: 300 steps of batch 512 on 2 CPU cores: ~50 s in all (training, data
loading and the held-out evaluation).
"""

from mot_jax.motion.lstm import LossConfig, LSTMConfig
from mot_jax.data.tracklets import DataConfig
from mot_jax.training.train_motion import OptimConfig, TrainConfig


def get_config(variant: str = "default") -> TrainConfig:
  """The default run, or the "paper" variant (the paper's literal anchors and scaling)."""
  if variant not in ("default", "paper"):
    raise ValueError(f"unknown variant {variant!r} (default, paper)")
  model = LSTMConfig(
      hidden_size=64,
      head_hidden=32,
      # Data-driven signed anchors: 7 per-parameter 1-D k-means centres of the training deltas in
      # units of 1 % of the image size (target_scale=100): anchors and Huber delta are O(1).
      anchor_mode="kmeans",
      num_anchors=7,
      target_scale=100.0,
      features=("delta", "conf", "missed", "size", "position"),
      # The predictive mean sum_p softmax(C)_p (a_p + R_p); the paper's argmax decoding is an
      # ablation (it is worse here: 1-2 IoU points on the held-out sets).
      point_estimate="mean",
      # Deltas in units of the box's own size, not the image's: chosen on pooled
      # leave-one-sequence-out CV (docs/results/lstm.md; issue 10).
      delta_norm="box",
      # Feed the LSTM the posterior of a Kalman filter run on the matched boxes, not the raw
      # detection: chosen on the same CV (issue 10; detection jitter, not motion, is what
      # the raw-input LSTM followed off its target).
      observe="filtered",
  )
  loss = LossConfig(lambda_c=1.0, lambda_r=1.0, huber_delta=1.0, reg_mask="true")
  if variant == "paper":
    model = LSTMConfig(hidden_size=64, head_hidden=32, anchors=(0.0, 0.1, 0.5, 0.8),
                       anchor_mode="fixed", target_scale=1.0,
                       features=("delta", "conf", "missed", "size"), point_estimate="argmax")
    loss = LossConfig(lambda_c=1.0, lambda_r=1.0, huber_delta=1.0, reg_mask="pred")
  return TrainConfig(
      model=model,
      loss=loss,
      data=DataConfig(window_len=20, window_stride=5),
      optim=OptimConfig(learning_rate=3e-3, warmup_steps=100, weight_decay=1e-4,
                        grad_clip=1.0),
      seed=0,
      batch_size=512,
      # 300 steps: the schedule the leave-one-sequence-out CV validated (its folds train 300);
      # 1000 steps was no better there, and the 3000-step model of the same design tracked
      # worse on MOT15 (docs/results/lstm.md), though it predicts gt tracklets better.
      num_steps=300,
      log_every=50,
      eval_every=250,
      checkpoint_every=500,
  )
