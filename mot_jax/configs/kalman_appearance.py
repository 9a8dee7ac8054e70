"""The Kalman tracker with the Siamese appearance cost (eq. 4-6): stage 1 of Deep SORT's cascade
matches on eq. 4's cost where the IoU of the Kalman prediction passes the gate (eq. 5), and
templates follow eq. 6 with the occluded fraction as gamma. Needs frames (img1/ or a video).

Run: ``mot-jax track ../shared/data/MOT15/train/PETS09-S2L1 --out runs/ka --config
kalman_appearance``. Results: README.md, "Appearance".
"""

import dataclasses

from mot_jax.config import AppearanceConfig, Config
from mot_jax.tracking.tracker import TrackerConfig


def get_config() -> Config:
  return Config(name="kalman_appearance", motion="kalman",
                appearance=AppearanceConfig(enabled=True),
                # A lost track keeps its template for max_age frames (re-identification).
                tracker=dataclasses.replace(TrackerConfig(), max_age=30))
