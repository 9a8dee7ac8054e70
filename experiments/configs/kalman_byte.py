"""``kalman`` plus ByteTrack's second pass as a third stage (issue 21, item 1): the confirmed
tracks that the cascade left are matched by IoU (IoU > 0.5, ByteTrack's second threshold) to
the low-score detections, scores in [tracker.low_score_threshold, tracker.det_score_threshold);
those never start tracks. A config file, not a named config, until cross-validation shows it
wins: ``mot-jax sweep experiments/sweeps/byte_2d.py``.
"""

import dataclasses

from mot_jax.configs import kalman
from mot_jax.tracking.stages import Stage

LOW = Stage("low", detections="low", cost="iou", gates=("iou",), max_cost=0.5,
            matcher="hungarian")


def get_config():
  cfg = kalman.get_config()
  return dataclasses.replace(cfg, name="kalman_byte", stages=cfg.stages + (LOW,))
