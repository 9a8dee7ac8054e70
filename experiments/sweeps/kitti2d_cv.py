"""KITTI 2D settings of the Kalman tracker by leave-one-sequence-out cross-validation (issue 21):
``mot-jax sweep experiments/sweeps/kitti2d_cv.py --workdir runs/kitti2d_cv_sweep --out
out/kitti2d_cv --workers 2``.

Protocol: the 19 KITTI tracking training sequences (``train.seqmap`` + ``val.seqmap``) on the
RRC detections, Car and Pedestrian (class-aware), scored by mot_jax.eval.kitti (TrackEval's
Kitti2DBox rules). Each sequence is held out once; in its fold the grid's best entry by HOTA
over both classes (the classes' counts summed; ties: IDF1) on the other 18 sequences is scored
on it. The "selected in folds" row pools the 19 held-out scores; every row's d = row - the named
``kalman`` config, with a paired bootstrap 95 % interval over the folds (2,000 resamples,
seed 0).

The grid (2^6 = 64 entries) crosses the settings that the box diagnosis
(``experiments/kitti2d_boxes.py``) and KITTI's 10 Hz frame rate point at:

* ``output``: the Kalman posterior (the named config) or the matched detection (what SORT,
  ByteTrack, OC-SORT and BoT-SORT report);
* ``kalman.std_aspect``: the aspect ratio's process noise, 0.01 (Deep SORT's, steady-state gain
  0.10: the posterior's aspect barely follows a car's) or 0.1 (gain about 0.6);
* ``tracker.n_init`` 3 or 2 (ByteTrack's 2 consecutive frames); ``tracker.max_age`` 30 or 10
  (the `trackers` packages' 30 frames at 30 fps are 10 frames at 10 Hz); ``iou.gate`` 0.7 or
  0.8 (IoU > 0.3 or > 0.2: boxes move further per frame at 10 Hz);
  ``tracker.det_score_threshold`` 0.5 or 0.4.

Expected (docs/results/kitti2d.md): 18 of 19 folds choose output=detection,
kalman.std_aspect=0.1, n_init 2, max_age 30, gate 0.8, score >= 0.4 (fold 0019: max_age 10);
selected in folds, pooled over the 19 held-out sequences: HOTA 73.4 against 68.2, d +5.3
[+3.2, +7.7]; Car HOTA 81.4, d +7.0 [+5.4, +9.1]; Pedestrian HOTA 50.1, d +0.7 [-2.4, +1.4].
The ``kitti2d`` config keeps the part of that choice whose effect is resolved
(``kitti2d_ablate.py``). Run time: 20 min with 2 workers on the shared 2 cores (load 3-9;
1,216 cells, the tables and bootstrap about 4 min of it).
"""

from mot_jax.sweep import Entry, Sweep, grid

AXES = {
    "output": ("posterior", "detection"),
    "kalman.std_aspect": (0.01, 0.1),
    "tracker.n_init": (3, 2),
    "tracker.max_age": (30, 10),
    "iou.gate": (0.7, 0.8),
    "tracker.det_score_threshold": (0.5, 0.4),
}


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_cv",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="loso",
      entries=(Entry("kalman", config="kalman", family="named kalman"),
               *grid("kalman", AXES, family="grid")),
      reference="kalman",
      metric="HOTA",
      tiebreak=("IDF1",),
      report=("HOTA", "car.HOTA", "pedestrian.HOTA", "car.MOTA", "car.MOTP", "car.IDF1",
              "car.IDsw"),
      bootstrap=2000,
      seed=0,
  )
