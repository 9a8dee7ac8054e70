"""Pedestrian's own settings in the KITTI 2D protocol (issue 21): ``mot-jax sweep
experiments/sweeps/kitti2d_pedestrian.py --workdir runs/kitti2d_cv_sweep --out
out/kitti2d_pedestrian --workers 2`` (``make kitti2d-pedestrian``).

Protocol as ``kitti2d_motion.py``: the 19 KITTI tracking training sequences (train.seqmap +
val.seqmap) on the RRC detections, mot_jax.eval.kitti (TrackEval's Kitti2DBox rules); each
sequence held out once, the grid's best entry by Pedestrian HOTA (ties: Pedestrian IDF1) on
the other 18 scored on it, with a paired bootstrap 95 % interval over the folds (2,000
resamples, seed 0); d = row - ``kitti2d``.

Every grid entry is ``kitti2d`` with ``per_class.pedestrian.*`` settings, so KITTI tracking runs
one tracker per class (:func:`mot_jax.kitti_runner.build_class_trackers`) and the Car tracker is
``kitti2d``'s whatever the entry (its rows equal the reference's: the car columns' d is 0). The
grid, chosen from in-sample diagnostics over the 19 sequences (docs/results/kitti2d.md,
"Pedestrian's own settings"), all with ``tracker.n_init=3`` (better than kitti2d's 2 for
Pedestrian in each diagnostic), crosses:

* the association: ``kitti2d``'s (Deep SORT's age cascade over the confirmed tracks, then the
  tentative ones) or SORT's, one Hungarian step over every track (``stages.cascade.tracks=all``,
  ``matcher=hungarian``, the tentative stage off);
* ``tracker.det_score_threshold`` 0.4 (``kitti2d``'s) or 0.5 (the peers' floor in
  ``make baselines``);
* ``tracker.max_age`` 10 (the `trackers` package's 30 frames at 30 fps, at KITTI's 10 Hz) or 20;
* ``tracker.output_max_misses`` 0 or 1 (a track missed for one frame reports its predicted box).
"""

import itertools

from mot_jax.sweep import Entry, Sweep

P = "per_class.pedestrian."
ASSOCIATION = {
    "cascade": (),
    "one Hungarian": (f"{P}stages.cascade.tracks=all", f"{P}stages.cascade.matcher=hungarian",
                      f"{P}stages.iou.enabled=false"),
}
AXES = {"tracker.det_score_threshold": (0.4, 0.5), "tracker.max_age": (10, 20),
        "tracker.output_max_misses": (0, 1)}
SHORT = {"tracker.det_score_threshold": "score", "tracker.max_age": "max_age",
         "tracker.output_max_misses": "coast"}


def _grid():
  for (name, assoc), *values in itertools.product(ASSOCIATION.items(), *AXES.values()):
    over = assoc + (f"{P}tracker.n_init=3",) + tuple(
        f"{P}{k}={v}" for k, v in zip(AXES, values))
    label = ", ".join(f"{SHORT[k]} {v}" for k, v in zip(AXES, values))
    yield Entry(f"pedestrian: {name}, n_init 3, {label}", config="kitti2d", overrides=over,
                family="grid")


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_pedestrian",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="loso",
      entries=(Entry("kitti2d", config="kitti2d", family="kitti2d"), *_grid()),
      reference="kitti2d",
      metric="pedestrian.HOTA",
      tiebreak=("pedestrian.IDF1",),
      report=("pedestrian.HOTA", "HOTA", "car.HOTA", "pedestrian.IDF1", "pedestrian.MOTA",
              "pedestrian.IDsw", "car.IDF1", "car.MOTA", "car.IDsw"),
      bootstrap=2000,
      seed=0,
  )
