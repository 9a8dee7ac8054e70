"""The Kalman tracker with MobileNetV2 ImageNet features (Deep SORT's embedder network and
weights, converted by ``data_prep/convert_mobilenetv2.py``): stage 1 of Deep SORT's cascade
matches on ``iou_weight * (1 - IoU) + (1 - iou_weight) * cosine distance`` inside the IoU gate
(eq. 5), pairs farther apart than ``max_cosine_distance`` rejected; one eq. 6 template per
track. Needs frames (img1/ or a video) and the set-up step's weights.

Run: ``mot-jax track ../shared/data/MOT15/train/PETS09-S2L1 --out runs/km --config
kalman_mobilenet``.
"""

import dataclasses

from mot_jax.config import AppearanceConfig, Config
from mot_jax.tracking.tracker import TrackerConfig

# Chosen on the synthetic scenes (experiments/appearance_table.py --select), never on
# PETS09-S2L1 / TUD-Campus.
MOBILENET = AppearanceConfig(enabled=True, model="mobilenet")


def get_config() -> Config:
  return Config(name="kalman_mobilenet", motion="kalman", appearance=MOBILENET,
                tracker=dataclasses.replace(TrackerConfig(), max_age=30))
