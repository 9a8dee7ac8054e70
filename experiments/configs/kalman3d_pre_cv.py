"""``kalman3d`` as it was before the per-class cross-validation (chosen on KITTI train.seqmap
only): every detection high, no second pass, confirmation by hits only. The base of
``experiments/sweeps/kitti3d_cv.py``'s entries, so that the sweep reruns the comparison it
reports whatever ``kalman3d`` has become.
"""

import dataclasses

from mot_jax.configs import kalman3d


def get_config():
  return dataclasses.replace(kalman3d.get_config(), name="kalman3d_pre_cv",
                             tracker=kalman3d.PRE_CV_TRACKER, stages=kalman3d.PRE_CV_STAGES,
                             per_class=kalman3d.PER_CLASS_3D)
