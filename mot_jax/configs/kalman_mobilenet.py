"""The Kalman tracker with MobileNetV2 ImageNet features (Deep SORT's embedder network and
weights, converted by ``data_prep/convert_mobilenetv2.py``): stage 1 of Deep SORT's cascade
matches on ``iou_weight * (1 - IoU) + (1 - iou_weight) * cosine distance`` inside the IoU gate
(eq. 5), pairs farther apart than ``max_cosine_distance`` (to the nearest of the track's last
``gallery_size`` features) rejected. Needs frames (img1/ or a video) and the set-up step's
weights (``python data_prep/convert_mobilenetv2.py``).

Run: ``mot-jax track ../shared/data/MOT15/train/PETS09-S2L1 --out runs/km --config
kalman_mobilenet``.
"""

from mot_jax.config import Config
from mot_jax.costs.mobilenet import MobileNetSettings
from mot_jax.tracking.stages import deepsort_stages

# Chosen on the selection scenes (synthetic seeds 21, 22; `python experiments/
# appearance_table.py --select`: the best IDF1 of its grid there, 65.9 vs the Kalman tracker's
# 62.9), never on PETS09-S2L1 / TUD-Campus or the reported synthetic seeds: the mixed cost with
# lambda 0.5, Deep SORT's veto at cosine distance 0.3, a gallery of the last 8 features.
MOBILENET = MobileNetSettings(iou_weight=0.5, max_cosine_distance=0.3, gallery_size=8,
                              update_mode="replace")
STAGES = deepsort_stages(cost="mobilenet", gates=("iou",))


def get_config() -> Config:
  return Config(name="kalman_mobilenet", motion="kalman", output="posterior", stages=STAGES,
                parts={"mobilenet": MOBILENET})
