"""``kitti2d`` with ByteTrack's second pass declared but disabled: a third stage that matches the
confirmed tracks the cascade left to the low-score detections (scores in
[tracker.low_score_threshold, tracker.det_score_threshold), which never start tracks) by IoU
(IoU > 0.5, ByteTrack's second threshold). Disabled, it gives ``kitti2d``'s output; a class
switches it on with ``per_class.pedestrian.stages.low.enabled=true``
(``experiments/sweeps/kitti2d_pedestrian.py``).
"""

import dataclasses

from mot_jax.configs import kitti2d
from mot_jax.tracking.stages import Stage

LOW = Stage("low", enabled=False, detections="low", cost="iou", gates=("iou",), max_cost=0.5,
            matcher="hungarian")


def get_config():
  cfg = kitti2d.get_config()
  return dataclasses.replace(cfg, name="kitti2d_low", stages=cfg.stages + (LOW,))
