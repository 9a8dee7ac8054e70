"""Configs of the Siamese appearance embedding (paper Sec. III-B), one per training set.

Command (from the project root)::

    python experiments/train_siamese.py --workdir runs/siamese \\
        --export mot_jax/weights/siamese                       # the committed default
    python experiments/train_siamese.py --config experiments/configs/siamese.py:no_pets \\
        --workdir runs/siamese_no_pets                         # re-ID table, test on PETS09
    python experiments/train_siamese.py --config experiments/configs/siamese.py:no_tud \\
        --workdir runs/siamese_no_tud                          # re-ID table, test on TUD-Campus

Override any field with ``--set loss.kind=triplet --set num_steps=500``.

Training sets (identity-labelled gt crops, see ``mot_jax/data/reid.py``):

* ``default``: MOT17-02/04/05/10/13 (their first 4-8 frames), KITTI tracking 0001 (frames
  10, 15, 20) and 24 synthetic scenes (seeds 1000..1023, 150 frames, every 3rd frame). Never
  PETS09-S2L1 or TUD-Campus: the tracker is evaluated on those two.
* ``no_pets``: ``default`` + TUD-Campus (test on PETS09-S2L1).
* ``no_tud``: ``default`` + PETS09-S2L1 (test on TUD-Campus).

Monitoring (val AUC in metrics.jsonl): synthetic seeds 2000..2002, never used to choose anything.
The loss, xcorr radius and source weights were chosen from four 1000-step variants scored on
PETS09-S2L1 and TUD-Campus (AUC / TMR at 1 % FMR, PETS09 then TUD): logistic 0.803 / 14.5 %,
0.957 / 37.4 %; triplet 0.796 / 13.6 %, 0.938 / 28.2 %; xcorr radius 3 0.751 / 11.6 %,
0.952 / 53.2 %; real-first source weights (kept) 0.831 / 18.2 %, 0.952 / 41.5 %. There is no third
split of real multi-frame crops, so treat the held-out numbers below as validation numbers.

Expected result (``experiments/eval_reid.py``; pair verification, positives >= 10 frames apart,
negatives = two people of the same sequence; TMR at 1 % FMR), committed default weights:

    PETS09-S2L1   siamese default  AUC 0.835  TMR 17.9 %   colour histogram 0.856 / 23.6 %
                  siamese no_pets  AUC 0.822  TMR 19.6 %
    TUD-Campus    siamese default  AUC 0.962  TMR 52.3 %   colour histogram 0.965 / 53.6 %
                  siamese no_tud   AUC 0.966  TMR 54.4 %   MobileNetV2 ImageNet 0.851 / 27.8 %

Expected run time: data ~20-50 s, 2000 steps of 64 crops at 2.7-4 steps/s on 2 CPU cores
(the committed default: 742 s of training, 805 s wall, with the machine's load average ~7.5 from
other jobs; a 2000-step run with the earlier source weights at load ~5: 494 s, 521 s wall;
no_pets / no_tud, trained while other evaluations ran: 1287 s / 1113 s).
"""

import dataclasses

from mot_jax.appearance.siamese import SiameseConfig
from mot_jax.data.reid import DataConfig
from mot_jax.training.train_motion import OptimConfig
from mot_jax.training.train_siamese import AugmentConfig, LossConfig, TrainConfig

VARIANTS = ("default", "no_pets", "no_tud")


def get_config(variant: str = "default") -> TrainConfig:
  if variant not in VARIANTS:
    raise ValueError(f"unknown variant {variant!r} ({', '.join(VARIANTS)})")
  data = DataConfig()  # MOT17 x5, KITTI 0001, synthetic seeds 1000..1023; no MOT15
  if variant == "no_pets":
    data = dataclasses.replace(data, mot15=("TUD-Campus",))
  elif variant == "no_tud":
    data = dataclasses.replace(data, mot15=("PETS09-S2L1",))
  return TrainConfig(
      name=variant,
      model=SiameseConfig(crop_size=64, channels=(32, 64, 96, 64), strides=(2, 2, 2, 1),
                          xcorr_radius=1),
      data=data,
      augment=AugmentConfig(),
      loss=LossConfig(kind="logistic"),
      optim=OptimConfig(learning_rate=2e-3, warmup_steps=100, weight_decay=1e-4, grad_clip=5.0),
      seed=0,
      num_ids=16,
      per_id=4,
      groups=4,
      num_steps=2000,
      log_every=50,
      eval_every=250,
      checkpoint_every=500,
  )
