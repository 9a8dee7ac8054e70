"""``tracker.max_age`` per benchmark (issue 21, item 5: settings per benchmark) on the Kalman
tracker, MOT17's 5 training sequences: ``mot-jax sweep experiments/sweeps/max_age_2d.py --out
out/max_age_2d`` (``make max-age-2d``).

Leave one sequence out within the benchmark: in each fold the best of max_age {30, 45, 60, 90}
frames by HOTA on MOT17's other 4 sequences is scored on the held-out one; "selected in folds"
pools those held-out scores. d = row - ``kalman`` (max_age 30) with a paired bootstrap 95 %
interval over the sequences (2,000 resamples, seed 0). MOT15's 8 sequences, the same grid from
the command line: ``mot-jax sweep ../shared/data/MOT15/train/* --configs kalman --grid
tracker.max_age=30,45,60,90 --folds loso --reference "kalman, tracker.max_age=30" --out
out/max_age_mot15``. Results: docs/results/motchallenge.md, "A longer max_age on MOT17".
"""

from mot_jax.sweep import Entry, Sweep, grid


def get_sweep() -> Sweep:
  return Sweep(
      name="max_age_2d",
      kind="mot",
      sequences=("MOT17/train/*",),
      folds="loso",
      entries=tuple(grid("kalman", {"tracker.max_age": (45, 60, 90)}, family="kalman",
                         prefix="kalman"))
      + (Entry("kalman", config="kalman", family="kalman"),),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
