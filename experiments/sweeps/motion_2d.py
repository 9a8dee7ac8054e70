"""The corner Kalman filter (``motion=kalman_xyxy``, issue 21) on the MOT training sequences
here (5 MOT17 + 8 MOT15): ``mot-jax sweep experiments/sweeps/motion_2d.py --out
out/motion_2d``.

Leave one sequence out, as ``cmc_2d.py``: in each of the 13 folds the grid's best entry by HOTA
on the 12 other sequences is scored on the held-out one; "selected in folds" pools those
held-out scores; d = row - ``kalman`` with a paired bootstrap 95 % interval over the sequences
(2,000 resamples, seed 0). The grid: ``kalman`` with its motion model ``kalman`` (Deep SORT's
filter) or ``kalman_xyxy`` (the `trackers` package's SORT filter, its defaults), crossed with
``kalman_xyxy.std_measurement`` 0.316 (the package's) or 3.16 px (MOT's boxes are 3-10 times
KITTI pedestrians' size; the filter's noise is in pixels). Results:
docs/results/motchallenge.md, "The corner filter".
"""

from mot_jax.sweep import Entry, Sweep

XYXY = "motion=kalman_xyxy"


def get_sweep() -> Sweep:
  return Sweep(
      name="motion_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=(Entry("kalman", config="kalman", family="motion"),
               Entry("kalman_xyxy", config="kalman", overrides=(XYXY,), family="motion"),
               Entry("kalman_xyxy, std_measurement 3.16", config="kalman",
                     overrides=(XYXY, "kalman_xyxy.std_measurement=3.16"), family="motion")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
