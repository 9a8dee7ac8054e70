"""The settings of the ``kitti2d`` config one at a time (issue 21): ``mot-jax sweep
experiments/sweeps/kitti2d_ablate.py --workdir runs/kitti2d_cv_sweep --out out/kitti2d_ablate
--workers 2`` (the cross-validation's workdir, so that cells it shares with ``kitti2d_cv.py``
are reused).

On the 19 KITTI training sequences (RRC detections, mot_jax.eval.kitti): ``kitti2d`` with each
of its settings put back to ``kalman``'s; with the gate the cross-validation also chose
(``iou.gate=0.8``, on today's filter); with ``tracker.max_age=10``; and
``kalman`` with and without the detection box. Nothing is chosen here (no folds): d = row - ``kitti2d`` with a paired bootstrap
95 % interval over the sequences (2,000 resamples, seed 0). These differences are in-sample (the
settings were chosen on these sequences); the out-of-sample figure is ``kitti2d_cv.py``'s
"selected in folds" row.
"""

from mot_jax.sweep import Entry, Sweep

# (motion=kalman: Deep SORT's filter with its own noise, i.e. kalman.std_aspect 0.01)
BACK_TO_KALMAN = {"motion": "kalman", "output": "posterior", "tracker.n_init": 3,
                  "tracker.det_score_threshold": 0.5}
CV_EXTRAS = ("iou.gate=0.8",)


def _kitti2d(name, *overrides):
  return Entry(name, config="kitti2d", overrides=overrides)


def get_sweep() -> Sweep:
  flips = [_kitti2d(f"kitti2d, {k}={v}", f"{k}={v}") for k, v in BACK_TO_KALMAN.items()]
  return Sweep(
      name="kitti2d_ablate",
      kind="kitti2d",
      sequences=("train", "val"),
      entries=(_kitti2d("kitti2d"), *flips,
               _kitti2d("kitti2d, " + ", ".join(CV_EXTRAS) + " (the gate kitti2d_cv also chose)",
                        *CV_EXTRAS),
               _kitti2d("kitti2d, tracker.max_age=10", "tracker.max_age=10"),
               _kitti2d("kitti2d, motion=kalman, kalman.std_aspect=0.1 (kitti2d before the "
                        "corner filter)", "motion=kalman", "kalman.std_aspect=0.1"),
               _kitti2d("kitti2d, motion=kalman, output=posterior", "motion=kalman",
                        "output=posterior"),
               Entry("kalman, output=detection", config="kalman", overrides=("output=detection",)),
               Entry("kalman", config="kalman")),
      reference="kitti2d",
      metric="HOTA",
      report=("HOTA", "car.HOTA", "pedestrian.HOTA", "car.MOTA", "car.MOTP", "car.IDsw",
              "pedestrian.IDsw"),
      bootstrap=2000,
      seed=0,
  )
