"""The Kalman/IoU tracker with KITTI 2D settings chosen by leave-one-sequence-out
cross-validation over the 19 KITTI tracking training sequences on the RRC detections
(``experiments/sweeps/kitti2d_cv.py``, ``kitti2d_ablate.py``, then ``kitti2d_motion.py``):

* ``motion=kalman_xyxy``: the corner Kalman filter with noise in pixels (the `trackers`
  package's SORT filter, :mod:`mot_jax.motion.kalman_xyxy`, its defaults) in place of Deep
  SORT's. Chosen in 19 of 19 folds of ``kitti2d_motion.py`` (against Deep SORT's filter, each
  with ``n_init`` 2 / 3 and ``max_age`` 30 / 10); held out: HOTA +0.7 [+0.1, +1.6], Pedestrian
  HOTA +1.9 [+1.2, +4.1] and IDF1 +3.0, Car HOTA +0.4 [-0.3, +1.3] over the previous
  ``kitti2d`` (Deep SORT's filter with ``kalman.std_aspect=0.1``);
* ``output=detection``: a matched track reports its detection, as SORT, ByteTrack, OC-SORT and
  BoT-SORT do. Deep SORT's posterior aspect ratio follows a car's with a steady-state gain of
  0.10, which cost about 4 of the 5 IoU points the posterior lost per car box
  (``experiments/kitti2d_boxes.py``);
* ``tracker.n_init=2`` (a track is reported from its second frame, as ByteTrack's) and
  ``tracker.det_score_threshold=0.4``.

Otherwise the ``kalman`` config. ``kitti2d_cv.py`` chose, in 18 of 19 folds, ``iou.gate=0.8``
too; on today's ``kitti2d`` it changes HOTA by -0.0 [-0.5, +0.5] (``make kitti2d-ablate``,
paired bootstrap over the sequences), so the simpler ``kalman`` gate 0.7 is kept. Nothing here was chosen on MOT sequences: there, use
``kalman``.

Run: ``mot-jax track --kitti-root ../shared/data/KITTI --seqs val --out runs/kitti2d --config
kitti2d`` then ``mot-jax eval --kitti-root ../shared/data/KITTI --seqs val --results
runs/kitti2d``. Expected result: docs/results/kitti2d.md (the ``mot_jax kitti2d`` rows; the
val numbers there are in-sample: val is among the 19 sequences the settings were chosen on).
"""

from mot_jax.config import Config
from mot_jax.tracking.stages import deepsort_stages
from mot_jax.tracking.tracker import TrackerConfig


def get_config() -> Config:
  return Config(name="kitti2d", motion="kalman_xyxy", output="detection",
                stages=deepsort_stages(), tracker=TrackerConfig(n_init=2, det_score_threshold=0.4))
