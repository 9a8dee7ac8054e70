"""The Kalman/IoU tracker: the paper's "Kalman Filter (Ours)" baseline (Table I).

Run: ``mot-jax track ../shared/data/MOT17/train/MOT17-* --out runs/kalman --config kalman``
then ``mot-jax eval --gt ../shared/data/MOT17/train/MOT17-* --results runs/kalman``.
Expected result and run time: README.md, "Tracking results" (the "mot_jax kalman" rows, made
by ``make baselines``, which tracks MOT17 + MOT15 with every tracker).
``mot-jax config show kalman`` lists every key with its value.
"""

from mot_jax.config import Config


def get_config() -> Config:
  return Config(name="kalman", motion="kalman")
