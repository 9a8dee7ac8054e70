"""``kitti2d`` plus OC-SORT's observation-centric recovery (OCR, issue 21 item 2) as a third
stage (:func:`mot_jax.tracking.stages.ocr_stage`), as ``kalman_ocr.py`` adds it to ``kalman``:
``mot-jax sweep experiments/sweeps/kitti2d_ocsort.py``.
"""

import dataclasses

from mot_jax.configs import kitti2d
from mot_jax.tracking.stages import ocr_stage


def get_config():
  cfg = kitti2d.get_config()
  return dataclasses.replace(cfg, name="kitti2d_ocr", stages=cfg.stages + (ocr_stage(),))
