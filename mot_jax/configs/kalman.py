"""The Kalman/IoU tracker: the paper's "Kalman Filter (Ours)" baseline (Table I), with Deep
SORT's lifecycle and two stages: its matching cascade of confirmed tracks on the IoU distance
behind eq. 5's gate, then IoU matching of tentative tracks and tracks missed once.

Run: ``mot-jax track ../shared/data/MOT17/train/MOT17-* --out runs/kalman --config kalman``
then ``mot-jax eval --gt ../shared/data/MOT17/train/MOT17-* --results runs/kalman``.
Expected result and run time: README.md, "Tracking results" (the "mot_jax kalman" rows, made
by ``make baselines``, which tracks MOT17 + MOT15 with every tracker).
``mot-jax config show kalman`` lists every key with its value.
"""

from mot_jax.config import Config
from mot_jax.tracking.stages import deepsort_stages


def get_config() -> Config:
  return Config(name="kalman", motion="kalman", output="posterior", stages=deepsort_stages())
