"""Default config of the BEV LSTM (paper Sec. III-E/F, eq. 7-11).

Command (from the project root; ``make train-bev ARGS="..."`` forwards here)::

    python experiments/train_bev.py --workdir runs/bev_lstm --export mot_jax/weights/bev_lstm

Rerunning the same command resumes from the last checkpoint. Variants (the ablation of
``experiments/eval_motion_bev.py``): ``--config experiments/configs/bev.py:VARIANT`` with
VARIANT one of

* ``default``: eq. 10 with the eq. 9 penalty, xi by dual ascent (eq. 11 as a min-max),
  alpha / beta / delta learnt by maximum likelihood (see mot_jax/losses/bev.py);
* ``no_penalty``: eq. 7 alone (the penalty is measured, not trained on);
* ``fixed_xi``: the penalty with xi frozen at its initial value 1 (multiplier 2);
* ``minimise_xi``: eq. 10 minimised over xi too (the literal reading; xi -> 0);
* ``gt_reference``: dual ascent, charging only predicted overlap beyond the true boxes' own
  (some KITTI gt boxes overlap: 1.5 % of the same-frame pairs of val.seqmap);
* ``strong_penalty``: the default with eq. 9 weighted 100 in eq. 10;
* ``fixed_weights``: alpha = beta = 1, delta = 1 (eq. 7 without learnt weights).

Override any field with ``--set loss.xi_lr=0.1 --set num_steps=500``.

Data: KITTI tracking gt 3D boxes (every class) of AB3DMOT's train.seqmap, as scene windows of
11 frames (every object of each frame, eq. 9 needs them together); held out: val.seqmap.

Expected result (held-out val.seqmap gt tracklets, one-step prediction from exact boxes, see
``mot_jax/training/train_bev.py::evaluate``; measured for the committed
``mot_jax/weights/bev_lstm``)::

    predictor   BEV centre err (m)  err x / z (m)  3D IoU %  BEV IoU %
    BEV LSTM         0.097          0.039 / 0.077    85.97     88.29
    3D Kalman        0.135          0.067 / 0.097    81.84     84.29
    last box         0.588          0.098 / 0.543    56.25     57.40

With jittered inputs the LSTM and the Kalman filter tie (0.255 vs 0.236 m, 3D IoU 63.17 vs
63.22). The eq. 9 variants change these numbers by <= 0.06 IoU points and the overlap rate by
<= 0.002 percentage points, except ``strong_penalty`` (overlaps with jittered inputs 0.445 % ->
0.159 % of pairs, at 3D IoU 85.97 -> 73.13 %); see experiments/eval_motion_bev.py.

Measured run time (2 shared CPU cores, ``time``): 273 s wall in all: data ~15 s, scales and
anchors ~10 s, compilation ~40 s, 1500 steps of 32 windows at ~7.4 steps/s, held-out
evaluation ~25 s. A run is a deterministic function of the config on one machine (two runs of
this config gave the same loss at every logged step and the same table).
"""

import dataclasses

from mot_jax.data.tracklets3d import CLASSES, Data3DConfig
from mot_jax.losses.bev import BEVLossConfig
from mot_jax.motion.bev_lstm import BEVLSTMConfig
from mot_jax.training.train_bev import BEVTrainConfig
from mot_jax.training.train_motion import OptimConfig

VARIANTS = ("default", "no_penalty", "fixed_xi", "minimise_xi", "gt_reference",
            "strong_penalty", "fixed_weights")


def get_config(variant: str = "default") -> BEVTrainConfig:
  """The default run or one of the ablation variants (see the module docstring)."""
  if variant not in VARIANTS:
    raise ValueError(f"unknown variant {variant!r} ({', '.join(VARIANTS)})")
  loss = BEVLossConfig(num_classes=len(CLASSES), learn_weights=True, penalty="dual",
                       penalty_weight=1.0, xi_init=1.0, xi_max=10.0, xi_lr=1.0,
                       pair_budget=32)
  if variant == "no_penalty":
    loss = dataclasses.replace(loss, penalty="none")
  elif variant == "fixed_xi":
    loss = dataclasses.replace(loss, penalty="fixed")
  elif variant == "minimise_xi":
    loss = dataclasses.replace(loss, penalty="minimise")
  elif variant == "gt_reference":
    loss = dataclasses.replace(loss, penalty_reference="gt")
  elif variant == "strong_penalty":
    loss = dataclasses.replace(loss, penalty_weight=100.0)
  elif variant == "fixed_weights":
    loss = dataclasses.replace(loss, learn_weights=False)
  return BEVTrainConfig(
      # hidden 32 / heads 16: ~11k parameters (a ~45 KB weights file).
      model=BEVLSTMConfig(hidden_size=32, head_hidden=16, anchor_mode="kmeans", num_anchors=7,
                          features=("delta", "missed", "size", "position"),
                          point_estimate="mean"),
      loss=loss,
      data=Data3DConfig(window_len=10, window_stride=5),
      optim=OptimConfig(learning_rate=3e-3, warmup_steps=100, weight_decay=1e-4,
                        grad_clip=1.0),
      lambda_c=1.0,
      reg_mask="true",
      weights_lr=1e-2,
      seed=0,
      batch_size=32,
      num_steps=1500,
      log_every=50,
      eval_every=250,
      checkpoint_every=500,
  )
