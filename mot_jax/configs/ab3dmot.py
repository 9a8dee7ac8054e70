"""AB3DMOT's own KITTI settings for PointRCNN detections (its ``model.py::get_param``), on our
3D Kalman filter: the reference row the 3D tracker is compared with.

Per class (AB3DMOT's matcher, metric and threshold, min_hits, max_age):
Car hungarian, GIoU-3D > -0.2, 3, 2; Pedestrian greedy, GIoU-3D > -0.4, 1, 4; Cyclist
hungarian, centre distance < 2 m, 3, 4. AB3DMOT associates every track at once (one stage,
tentative and confirmed together); its max_age A deletes a track at its A-th consecutive miss
and reports it while missed fewer times (our max_age and output_max_misses A - 1); every
detection is used (the 3D evaluation sweeps the scores); in the first min_hits frames of a
sequence every track is reported (tracker.report_tentative_at_start). Not reproduced: its
affinity post-processing, and wherever its filter differs from ours.

Run: ``mot-jax track3d --kitti-root ../shared/data/KITTI --seqs val --out runs/ab3dmot
--config ab3dmot`` then ``mot-jax eval3d ... --results runs/ab3dmot``.
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.configs.kalman3d import AB3DMOT_PEDESTRIAN, TRACKER_3D, lifecycle
from mot_jax.costs.overlaps3d import settings_of
from mot_jax.tracking.stages import Stage

TRACKER = dataclasses.replace(TRACKER_3D, n_init=3, max_age=1, output_max_misses=1,
                              report_tentative_at_start=True)
STAGES = (Stage("main", tracks="all", cost="giou3d", gates=("giou3d",), matcher="hungarian"),)
PER_CLASS = (
    ("pedestrian", AB3DMOT_PEDESTRIAN),
    ("cyclist", ("stages.main.cost=centre3d", "stages.main.gates=centre3d", "centre3d.gate=2.0")
     + lifecycle(3, 3, 3)),
)


def get_config() -> Config:
  return Config(name="ab3dmot", geometry="box3d", motion="kalman3d", output="posterior",
                tracker=TRACKER, stages=STAGES, parts={"giou3d": settings_of("giou3d", gate=1.2)},
                per_class=PER_CLASS)
