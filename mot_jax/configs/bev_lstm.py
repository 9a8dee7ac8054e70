"""The 3D tracker with the paper's BEV LSTM motion model (Sec. III-E/F, eq. 7-11), trained on
KITTI train.seqmap (weights committed in mot_jax/weights/bev_lstm.*; ``make train-bev``), with
the per-class tracker settings of the kalman3d config (chosen there, on train.seqmap).

Run: ``mot-jax track3d --kitti-root ../shared/data/KITTI --seqs val --out runs/bev
--config bev_lstm``. Results: README.md, "3D tracking on KITTI".
"""

from mot_jax.config import Config
from mot_jax.configs.kalman3d import PER_CLASS_3D, TRACKER_3D


def get_config() -> Config:
  return Config(name="bev_lstm", motion="bev_lstm", geometry="box3d", overlap3d="iou3d",
                tracker=TRACKER_3D, per_class=PER_CLASS_3D)
