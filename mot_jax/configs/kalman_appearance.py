"""The Kalman tracker with the Siamese appearance cost (eq. 4-6): stage 1 of Deep SORT's cascade
matches on eq. 4's cost where the IoU of the Kalman prediction passes the gate (eq. 5); each
track keeps a gallery of its last 16 matched frames' templates, each written by eq. 6 from the
one before, with gamma = the detection's occluded fraction by the frame's other detections and
by the predicted boxes of live tracks that took no detection (``siamese.occluders``), and the
most similar entry counts; stage 2 matches what stage 1 left on IoU for tentative tracks and
tracks missed once (Deep SORT's). Needs frames (img1/ or a video).

The gallery size, the IoU-gated stage 1, stage 2's age and eq. 6's occluders were chosen on the
selection scenes (synthetic seeds 21, 22; ``python experiments/appearance_table.py --data-root
../shared/data --out runs/appearance_r6 --select --workers 2``: the best IDF1 of the Siamese
grid there, 69.0, against 67.7 for the same settings with the detections alone as occluders
and stage 2 up to age 30), never on PETS09-S2L1, TUD-Campus or the reported synthetic seeds.

Run: ``mot-jax track ../shared/data/MOT15/train/PETS09-S2L1 --out runs/ka --config
kalman_appearance``. Results: README.md, "Appearance".
"""

from mot_jax.config import Config
from mot_jax.costs.siamese import SiameseSettings
from mot_jax.tracking.stages import deepsort_stages

SIAMESE = SiameseSettings(gallery_size=16, occluders="detections+coasting")
# Stage 1 on eq. 4's cost behind eq. 5's IoU gate; stage 2 (IoU) takes confirmed tracks missed
# once (Deep SORT's); a lost track keeps its gallery for tracker.max_age frames.
STAGES = deepsort_stages(cost="siamese", gates=("iou",), recent=1)


def get_config() -> Config:
  return Config(name="kalman_appearance", motion="kalman", output="posterior", stages=STAGES,
                parts={"siamese": SIAMESE})
