"""The paper's full 2D tracker: the anchor LSTM motion model (Sec. III-A) with the Siamese
appearance cost (eq. 4), IoU-gated Hungarian association (eq. 5) with Deep SORT's cascade, and
the occlusion-aware template update (eq. 6), with ``kalman_appearance``'s appearance settings
(a gallery of 16 eq. 6 templates per track, coasting tracks' predicted boxes counted as
occluders in eq. 6's gamma, Deep SORT's stage 2; chosen on the selection scenes, see that
config). Default weights committed in mot_jax/weights/ (lstm_2d.*, siamese.*). Needs frames
(img1/ or a video).

Run: ``mot-jax track ../shared/data/MOT15/train/PETS09-S2L1 --out runs/la --config
lstm_appearance``. Results: README.md, "Appearance".
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.configs import kalman_appearance, lstm


def get_config() -> Config:
  return dataclasses.replace(lstm.get_config(), name="lstm_appearance",
                             stages=kalman_appearance.STAGES,
                             parts={"siamese": kalman_appearance.SIAMESE})
