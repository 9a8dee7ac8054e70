"""Camera-motion compensation on the Kalman tracker (issue 21, part 4), estimated from the
detections (``cmc.method=detections``: the sequences here have no frames beyond the first few,
except PETS09-S2L1 and TUD-Campus, whose cameras are fixed), on every MOT training sequence
here (5 MOT17 + 8 MOT15): ``mot-jax sweep experiments/sweeps/cmc_2d.py --out out/cmc_2d``.

Leave one sequence out: in each of the 13 folds the RANSAC tolerance (``cmc.inlier_threshold``,
in median track heights) and whether a fit must line up more tracks than the identity
(``cmc.prefer_identity``) are chosen by HOTA on the 12 other sequences and scored on the
held-out one; the "selected in folds" row pools those held-out scores. Every row gets
d = row - kalman with a paired bootstrap 95 % interval over the sequences (2,000 resamples, seed 0).
Results and run time: docs/results/motchallenge.md, "Camera-motion compensation".
"""

from mot_jax.sweep import Entry, Sweep, grid


def get_sweep() -> Sweep:
  return Sweep(
      name="cmc_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=tuple(grid("kalman", {"cmc.inlier_threshold": (0.025, 0.05, 0.1, 0.15),
                                    "cmc.prefer_identity": (False, True)},
                         fixed=("cmc.method=detections",), family="kalman_cmc",
                         prefix="kalman_cmc"))
      + (Entry("kalman", config="kalman"),),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
