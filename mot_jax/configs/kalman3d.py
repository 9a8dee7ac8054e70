"""The 3D tracker with a constant-velocity 3D Kalman filter (the AB3DMOT-style baseline):
KITTI camera-coordinate boxes, 3D IoU gating and Hungarian matching per class.

Run: ``mot-jax track3d --kitti-root ../shared/data/KITTI --seqs val --out runs/k3d
--config kalman3d`` then ``mot-jax eval3d --kitti-root ../shared/data/KITTI --seqs val
--results runs/k3d``. Results: README.md, "3D tracking on KITTI".
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.tracking.tracker import TrackerConfig

# AB3DMOT's Car settings in our terms: a pair is admissible at any 3D IoU above 0.01 (its v1
# gate; v2 gates on GIoU > -0.2, which also admits disjoint boxes), reported from 3 hits on and
# while missed for at most 1 frame, deleted at the 2nd consecutive miss (AB3DMOT's max_age 2
# counts the frame of deletion), tentative tracks not deleted on a miss (SORT's rule, not Deep
# SORT's), no cascade; every detection is used (the evaluation sweeps the scores).
# Capacities: KITTI frames hold a few dozen objects; both grow by doubling when needed.
TRACKER_3D = dataclasses.replace(TrackerConfig(), capacity=32, min_det_bucket=16,
                                 iou_gate=0.99, n_init=3, max_age=1,
                                 output_max_misses=1, delete_tentative_on_miss=False,
                                 det_score_threshold=0.0, class_aware=True, cascade=False)


def get_config() -> Config:
  return Config(name="kalman3d", motion="kalman3d", geometry="box3d", overlap3d="iou3d",
                tracker=TRACKER_3D)
