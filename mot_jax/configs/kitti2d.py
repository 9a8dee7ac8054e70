"""The Kalman/IoU tracker with KITTI 2D settings chosen by leave-one-sequence-out
cross-validation over the 19 KITTI tracking training sequences on the RRC detections
(``experiments/sweeps/kitti2d_cv.py``, then ``kitti2d_ablate.py``):

* ``output=detection``: a matched track reports its detection, as SORT, ByteTrack, OC-SORT and
  BoT-SORT do. The Kalman posterior's aspect ratio follows a car's with a steady-state gain of
  0.10 under Deep SORT's noise, which costs about 4 of the 5 IoU points the posterior loses
  per car box (``experiments/kitti2d_boxes.py``);
* ``kalman.std_aspect=0.1``: the aspect's process noise (Deep SORT's 0.01 keeps the predicted
  aspect nearly frozen; with 0.1 the gain is about 0.6), for the association's predicted box;
* ``tracker.n_init=2`` (a track is reported from its second frame, as ByteTrack's) and
  ``tracker.det_score_threshold=0.4``.

Otherwise the ``kalman`` config. The cross-validation chose, in 18 of 19 folds, these plus
``iou.gate=0.8``; the gate changes HOTA by +0.2 [-0.3, +1.0] (paired bootstrap over the
sequences), so the simpler ``kalman`` gate 0.7 is kept. Nothing here was chosen on MOT
sequences: there, use ``kalman``.

Run: ``mot-jax track --kitti-root ../shared/data/KITTI --seqs val --out runs/kitti2d --config
kitti2d`` then ``mot-jax eval --kitti-root ../shared/data/KITTI --seqs val --results
runs/kitti2d``. Expected result: docs/results/kitti2d.md (the ``mot_jax kitti2d`` rows; the
val numbers there are in-sample: val is among the 19 sequences the settings were chosen on).
Tracking runs at about 2,000 frames/s on one core.
"""

from mot_jax.config import Config
from mot_jax.motion.kalman import KalmanConfig
from mot_jax.tracking.stages import deepsort_stages
from mot_jax.tracking.tracker import TrackerConfig


def get_config() -> Config:
  return Config(name="kitti2d", motion="kalman", output="detection", stages=deepsort_stages(),
                tracker=TrackerConfig(n_init=2, det_score_threshold=0.4),
                parts={"kalman": KalmanConfig(std_aspect=0.1)})
