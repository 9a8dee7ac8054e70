"""The 3D tracker with a constant-velocity 3D Kalman filter (the AB3DMOT-style baseline):
KITTI camera-coordinate boxes, one tracker per class with its own stage metric (3D IoU or GIoU),
Hungarian matching.

Run: ``mot-jax track3d --kitti-root ../shared/data/KITTI --seqs val --out runs/k3d
--config kalman3d`` then ``mot-jax eval3d --kitti-root ../shared/data/KITTI --seqs val
--results runs/k3d``. Results: README.md, "3D tracking on KITTI".
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.costs.overlaps3d import settings_of
from mot_jax.tracking.stages import Stage, iou_stages
from mot_jax.tracking.tracker import TrackerConfig

# The shared settings are the Car tracker's. In AB3DMOT's terms (its model.py, PointRCNN on
# KITTI: Car hungarian, giou_3d > -0.2, min_hits 3, max_age 2): tracks are reported while
# missed for at most 1 frame and deleted at the 2nd consecutive miss (AB3DMOT's max_age 2
# counts the frame of deletion), tentative tracks are not deleted on a miss (SORT's rule, not
# Deep SORT's), no cascade, every detection is used (the evaluation sweeps the scores).
# Chosen on KITTI train.seqmap (never val), kalman3d sAMOTA Car: n_init 1 (AB3DMOT's min_hits
# 3 gives 87.73 here, 2 gives 89.87, 1 gives 90.32); the gate stays 3D IoU > 0.01: AB3DMOT's
# GIoU > -0.2 measured the same (90.31 at n_init 1, 87.69 at 3) and costs more per frame.
# Capacities: a KITTI frame holds up to ~20 detections of a class (PointRCNN Car on val: 5.2 on
# average, 19 at most); both grow by doubling when needed (same results, one more compile). 16
# slots instead of 32 quarters the pairwise 3D IoU work of every frame (`make bench`).
TRACKER_3D = dataclasses.replace(TrackerConfig(), capacity=16, min_det_bucket=16, n_init=1,
                                 max_age=1, output_max_misses=1, delete_tentative_on_miss=False,
                                 det_score_threshold=0.0)
# Chosen by 5-fold cross-validation over the 19 KITTI sequences (experiments/sweeps/
# kitti3d_cv.py, docs/results/kitti3d.md): Car and Cyclist take the second pass for detections
# scoring below 0.5 (chosen in 3 of 5 folds for Car, 4 of 5 for Cyclist).
TRACKER_3D_CV = dataclasses.replace(TRACKER_3D, det_score_threshold=0.5, low_score_threshold=0.0)


# One optimal assignment of the confirmed tracks on the metric behind its gate, then the
# tentative tracks on the same metric (tracking/stages.py, iou_stages), then (CasTrack / PC3T,
# ByteTrack's second pass in 3D) the confirmed tracks left against the detections scoring
# below tracker.det_score_threshold, which start no track.
STAGES = iou_stages("iou3d", matcher="hungarian", names=("main", "tentative")) + (
    Stage("low", detections="low", cost="iou3d", gates=("iou3d",), matcher="hungarian"),)

# Before the cross-validation (experiments/configs/kalman3d_pre_cv.py keeps it): every
# detection high (det_score_threshold 0), no low stage, confirmation by hits only.
PRE_CV_TRACKER = TRACKER_3D
PRE_CV_STAGES = STAGES[:2]


def use_metric(metric: str, gate: float) -> tuple[str, ...]:
  """Overrides that put both stages on ``metric`` with its gate (a ``per_class`` entry)."""
  return (f"stages.main.cost={metric}", f"stages.main.gates={metric}",
          f"stages.tentative.cost={metric}", f"stages.tentative.gates={metric}",
          f"{metric}.gate={gate}")


def lifecycle(n_init: int, max_age: int, output_max_misses: int) -> tuple[str, ...]:
  return (f"tracker.n_init={n_init}", f"tracker.max_age={max_age}",
          f"tracker.output_max_misses={output_max_misses}")


# Per-class differences (``--set per_class.<class>.<key>=...``), chosen on KITTI train.seqmap
# starting from AB3DMOT's PointRCNN settings (Pedestrian greedy, giou_3d > -0.4, min_hits 1,
# max_age 4; Cyclist hungarian, dist_3d < 2 m, min_hits 3, max_age 4; our Hungarian stands in
# for its greedy matching, our GIoU for its centre distance). Train sAMOTA of the chosen
# setting: Pedestrian 65.03 (shared setting 59.24), Cyclist 64.84 (52.39).
PER_CLASS_3D = (
    # AB3DMOT's metric, its gate -0.4 tightened to GIoU > -0.2 and min_hits 1 raised to 2 and
    # max_age 4 (3 here) lowered to 2 on train.
    ("pedestrian", use_metric("giou3d", 1.2) + lifecycle(2, 2, 2)),
    # GIoU > -0.6 in place of AB3DMOT's 2 m centre distance, its min_hits 3, max_age 2 (train).
    ("cyclist", use_metric("giou3d", 1.6) + lifecycle(3, 2, 2)),
)
# The cross-validation's per-class choices on top: Pedestrian takes AB3DMOT's own rules (one
# greedy assignment of every track on GIoU-3D > -0.4, confirmed at birth, deleted at the 4th
# consecutive miss and reported while missed, as config ab3dmot) with the reported score of a
# coasting track decaying by 0.8 per miss (chosen in 4 of 5 folds; the fifth chose the
# pre-CV rules with that decay); Cyclist's second pass on its GIoU.
# (config ab3dmot's Pedestrian entry too; it reads lifecycle from here, so it lives here)
AB3DMOT_PEDESTRIAN = ("stages.main.matcher=greedy", "giou3d.gate=1.4") + lifecycle(1, 3, 3)
PER_CLASS_3D_CV = (
    ("pedestrian", ("stages.main.cost=giou3d", "stages.main.gates=giou3d",
                    "stages.tentative.enabled=false", "stages.low.enabled=false",
                    "tracker.det_score_threshold=0.0") + AB3DMOT_PEDESTRIAN
     + ("tracker.coast_score_decay=0.8",)),
    ("cyclist", PER_CLASS_3D[1][1] + ("stages.low.cost=giou3d", "stages.low.gates=giou3d")),
)


def get_config() -> Config:
  return Config(name="kalman3d", geometry="box3d", motion="kalman3d", output="posterior",
                tracker=TRACKER_3D_CV, stages=STAGES,
                parts={"iou3d": settings_of("iou3d", gate=0.99)}, per_class=PER_CLASS_3D_CV)
