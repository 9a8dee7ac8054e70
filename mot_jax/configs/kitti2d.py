"""The Kalman/IoU tracker with the KITTI 2D settings chosen by leave-one-sequence-out
cross-validation over the 19 KITTI tracking training sequences on the RRC detections
(``experiments/sweeps/kitti2d_cv.py``; 18 of 19 folds chose exactly these settings):

* ``output=detection``: a matched track reports its detection, as SORT, ByteTrack, OC-SORT and
  BoT-SORT do. The Kalman posterior's aspect ratio follows a car's with a steady-state gain of
  0.10 under Deep SORT's noise (``experiments/kitti2d_boxes.py``), and costs about 5 IoU points
  per car box;
* ``kalman.std_aspect=0.1`` (Deep SORT's 0.01 keeps the predicted aspect nearly frozen);
* ``tracker.n_init=2``, ``iou.gate=0.8`` (IoU > 0.2: boxes move further per frame at 10 Hz),
  ``tracker.det_score_threshold=0.4``; ``tracker.max_age`` stays 30.

Otherwise the ``kalman`` config. On MOT sequences nothing here was chosen: use ``kalman``.

Run: ``mot-jax track --kitti-root ../shared/data/KITTI --seqs val --out runs/kitti2d --config
kitti2d`` then ``mot-jax eval --kitti-root ../shared/data/KITTI --seqs val --results
runs/kitti2d``. Expected result and run time: docs/results/kitti2d.md (the cross-validation,
and the ``mot_jax kitti2d`` rows of the peer table; tracking runs at about 2,000 frames/s).
"""

from mot_jax.config import Config
from mot_jax.costs.iou import IoUSettings
from mot_jax.motion.kalman import KalmanConfig
from mot_jax.tracking.stages import deepsort_stages
from mot_jax.tracking.tracker import TrackerConfig


def get_config() -> Config:
  return Config(name="kitti2d", motion="kalman", output="detection", stages=deepsort_stages(),
                tracker=TrackerConfig(n_init=2, det_score_threshold=0.4),
                parts={"kalman": KalmanConfig(std_aspect=0.1), "iou": IoUSettings(gate=0.8)})
