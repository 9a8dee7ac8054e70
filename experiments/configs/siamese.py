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

Expected run time and result: see ``experiments/eval_reid.py`` and README "Siamese appearance";
the default trains in a few minutes on 2 CPU cores.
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
