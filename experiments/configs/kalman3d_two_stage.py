"""``kalman3d`` before the cross-validation (``kalman3d_pre_cv.py``) with a second pass for
low-score detections on every class (CasTrack / PC3T style, ByteTrack's second stage in 3D):
detections scoring below ``tracker.det_score_threshold`` (PointRCNN's logit through a sigmoid)
start no track and take part only in a last stage that matches the confirmed tracks the first
stages left, on the class's own metric. A candidate of ``experiments/sweeps/kitti3d_cv.py``,
which chose it for Car and Cyclist (``kalman3d`` ships it there, not for Pedestrian).
"""

import dataclasses
from pathlib import Path

from mot_jax.config_utils import load_config_file
from mot_jax.configs import kalman3d

# The low stage on each class's metric (kalman3d.PER_CLASS_3D puts the first two on GIoU).
LOW_METRIC = {"pedestrian": "giou3d", "cyclist": "giou3d"}


def get_config():
  cfg = load_config_file(str(Path(__file__).with_name("kalman3d_pre_cv.py")))
  per_class = tuple((c, keys + (f"stages.low.cost={LOW_METRIC[c]}",
                                f"stages.low.gates={LOW_METRIC[c]}"))
                    for c, keys in cfg.per_class)
  return dataclasses.replace(cfg, name="kalman3d_two_stage", stages=kalman3d.STAGES,
                             tracker=kalman3d.TRACKER_3D_CV, per_class=per_class)
