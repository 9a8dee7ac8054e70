"""The 3D tracker with the paper's BEV LSTM motion model (Sec. III-E/F, eq. 7-11), trained on
KITTI train.seqmap (weights committed in mot_jax/weights/bev_lstm.*; ``make train-bev``), with
the per-class tracker settings of the kalman3d config (chosen there, on train.seqmap). The BEV
LSTM has no filter, so a matched track reports its detection.

Run: ``mot-jax track3d --kitti-root ../shared/data/KITTI --seqs val --out runs/bev
--config bev_lstm``. Results: README.md, "3D tracking on KITTI".
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.configs import kalman3d


def get_config() -> Config:
  return dataclasses.replace(kalman3d.get_config(), name="bev_lstm", motion="bev_lstm",
                             output="detection")
