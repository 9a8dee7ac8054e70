"""The corner Kalman filter (``motion=kalman_xyxy``, issue 21) in the KITTI 2D protocol:
``mot-jax sweep experiments/sweeps/kitti2d_motion.py --workdir runs/kitti2d_cv_sweep --out
out/kitti2d_motion --workers 2``.

Protocol as ``kitti2d_cv.py``: the 19 KITTI tracking training sequences (train.seqmap +
val.seqmap) on the RRC detections, Car and Pedestrian (class-aware), mot_jax.eval.kitti
(TrackEval's Kitti2DBox rules); each sequence held out once, the grid's best entry by HOTA
over both classes (ties: IDF1) on the other 18 scored on it, with a
paired bootstrap 95 % interval over the folds (2,000 resamples, seed 0); d = row - ``kitti2d``
before (Deep SORT's filter).

The grid, on the ``kitti2d`` config: the motion model, ``kalman`` with ``kalman.std_aspect=0.1``
(Deep SORT's filter, noise proportional to the box height: ``kitti2d`` before this sweep, the
reference row) or ``kalman_xyxy`` (the `trackers` package's SORT filter:
corners, noise in pixels, its defaults, not tuned here), crossed with the two lifecycle
settings that interact with how a filter coasts, ``tracker.n_init`` 2 or 3 and
``tracker.max_age`` 30 or 10 (the package's 30 frames at 30 fps are 10 at KITTI's 10 Hz).
Results: docs/results/kitti2d.md, "The corner filter".
"""

import itertools

from mot_jax.sweep import Entry, Sweep

# The config before this sweep: kitti2d with Deep SORT's filter and its aspect noise 0.1.
BEFORE = ("motion=kalman", "kalman.std_aspect=0.1")
MOTIONS = {"kalman (kitti2d before)": BEFORE, "kalman_xyxy": ("motion=kalman_xyxy",)}
LIFECYCLE = {"tracker.n_init": (2, 3), "tracker.max_age": (30, 10)}


def _grid():
  for (name, motion), n_init, max_age in itertools.product(MOTIONS.items(), *LIFECYCLE.values()):
    yield Entry(f"{name}, n_init {n_init}, max_age {max_age}", config="kitti2d",
                overrides=motion + (f"tracker.n_init={n_init}", f"tracker.max_age={max_age}"),
                family="grid")


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_motion",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="loso",
      entries=(Entry("kitti2d before", config="kitti2d", overrides=BEFORE,
                     family="kitti2d before"), *_grid()),
      reference="kitti2d before",
      metric="HOTA",
      tiebreak=("IDF1",),
      report=("HOTA", "car.HOTA", "pedestrian.HOTA", "car.IDF1", "pedestrian.IDF1",
              "car.MOTA", "pedestrian.MOTA", "car.IDsw", "pedestrian.IDsw"),
      bootstrap=2000,
      seed=0,
  )
