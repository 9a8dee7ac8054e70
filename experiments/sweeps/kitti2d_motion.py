"""The corner Kalman filter (``motion=kalman_xyxy``, issue 21) in the KITTI 2D protocol:
``mot-jax sweep experiments/sweeps/kitti2d_motion.py --workdir runs/kitti2d_cv_sweep --out
out/kitti2d_motion --workers 2``.

Protocol as ``kitti2d_cv.py``: the 19 KITTI tracking training sequences (train.seqmap +
val.seqmap) on the RRC detections, Car and Pedestrian (class-aware), mot_jax.eval.kitti
(TrackEval's Kitti2DBox rules); each sequence held out once, the grid's best entry by HOTA
over both classes (ties: IDF1) on the other 18 scored on it; d = row - ``kitti2d`` with a
paired bootstrap 95 % interval over the folds (2,000 resamples, seed 0).

The grid, on the ``kitti2d`` config: the motion model, ``kalman`` (Deep SORT's filter, noise
proportional to the box height) or ``kalman_xyxy`` (the `trackers` package's SORT filter:
corners, noise in pixels, its defaults, not tuned here), crossed with the two lifecycle
settings that interact with how a filter coasts, ``tracker.n_init`` 2 or 3 and
``tracker.max_age`` 30 or 10 (the package's 30 frames at 30 fps are 10 at KITTI's 10 Hz).
Results: docs/results/kitti2d.md, "The corner filter".
"""

from mot_jax.sweep import Entry, Sweep, grid

AXES = {
    "motion": ("kalman", "kalman_xyxy"),
    "tracker.n_init": (2, 3),
    "tracker.max_age": (30, 10),
}


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_motion",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="loso",
      entries=(Entry("kitti2d", config="kitti2d", family="named kitti2d"),
               *grid("kitti2d", AXES, family="grid")),
      reference="kitti2d",
      metric="HOTA",
      tiebreak=("IDF1",),
      report=("HOTA", "car.HOTA", "pedestrian.HOTA", "car.IDF1", "pedestrian.IDF1",
              "car.MOTA", "pedestrian.MOTA", "car.IDsw", "pedestrian.IDsw"),
      bootstrap=2000,
      seed=0,
  )
