"""ByteTrack's low-score second pass on the Kalman tracker (issue 21, item 1), on every MOT
training sequence here (5 MOT17 + 8 MOT15): ``mot-jax sweep experiments/sweeps/byte_2d.py
--out out/byte_2d``. A fixed design against its baseline (nothing is chosen, so there are no
folds): d = kalman_byte - kalman per pooled row, with a paired bootstrap 95 % interval over the
sequences (2,000 resamples, seed 0).
"""

from mot_jax.sweep import Entry, Sweep


def get_sweep() -> Sweep:
  return Sweep(
      name="byte_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      entries=(Entry("kalman_byte", config="experiments/configs/kalman_byte.py"),
               Entry("kalman", config="kalman")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
