"""``kalman`` plus OC-SORT's observation-centric recovery (OCR, issue 21 item 2) as a third
stage: the tracks that the cascade and the tentative stage left are matched to the high-score
detections left by the IoU of their last observed box (``iou_last``, IoU > 0.3,
:func:`mot_jax.tracking.stages.ocr_stage`). A config file, not a named config, until
cross-validation shows it wins: ``mot-jax sweep experiments/sweeps/ocsort_2d.py``.
The other two OC-SORT parts are overrides of any config: ``stages.cascade.cost=iou+0.2*ocm``
(OCM) and ``motion=oru`` (ORU around ``oru.base``, Deep SORT's filter by default).
"""

import dataclasses

from mot_jax.configs import kalman
from mot_jax.tracking.stages import ocr_stage


def get_config():
  cfg = kalman.get_config()
  return dataclasses.replace(cfg, name="kalman_ocr", stages=cfg.stages + (ocr_stage(),))
