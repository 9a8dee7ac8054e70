"""The lifecycle's frame counts in time units (``tracker.reference_fps``, issue 21, item 5) on
the Kalman tracker, on every MOT training sequence here (5 MOT17 at 14-30 fps + 8 MOT15 at
7-30 fps): ``mot-jax sweep experiments/sweeps/fps_2d.py --out out/fps_2d``.

With ``tracker.reference_fps=R`` a sequence at f frames/s reads ``tracker.max_age`` (and
``output_max_misses``, ``interpolate_max_gap``, both 0 in ``kalman``) as max(1, round(value *
f / R)): max_age 30 with R 30 keeps a lost track 1 s at every rate (7 frames on PETS09-S2L1,
30 on MOT17-04) instead of 30 frames (4.3 s at 7 fps, 1 s at 30 fps).

Leave one sequence out, as ``motion_2d.py``: in each of the 13 folds the best ``kalman_fps``
entry (R in {14, 20, 30} crossed with max_age {30, 60}) by HOTA on the 12 other sequences is
scored on the held-out one; "selected in folds" pools those held-out scores. ``kalman, max_age
60`` (frames, unscaled) is the control for "a longer max_age" alone. Every row gets d = row -
kalman with a paired bootstrap 95 % interval over the sequences (2,000 resamples, seed 0).
Results: docs/results/motchallenge.md, "Lifecycle settings in time units".
"""

from mot_jax.sweep import Entry, Sweep, grid


def get_sweep() -> Sweep:
  return Sweep(
      name="fps_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=tuple(grid("kalman", {"tracker.reference_fps": (14, 20, 30),
                                    "tracker.max_age": (30, 60)},
                         family="kalman_fps", prefix="kalman_fps"))
      + (Entry("kalman, max_age 60", config="kalman", overrides=("tracker.max_age=60",),
               family="kalman_max_age"),
         Entry("kalman", config="kalman")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
