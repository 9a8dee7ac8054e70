"""The LSTM tracker: the paper's anchor LSTM (Sec. III-A) as the motion model, IoU association
with Deep SORT's two stages (as ``kalman``).

Uses the default weights committed in ``mot_jax/weights/lstm_2d.{msgpack,json}``; reproduce
them with ``python experiments/train_2d.py --workdir runs/lstm_2d --export
mot_jax/weights/lstm_2d --export-set coast_mode=kalman --export-set coast_after=1`` (``make
train-2d`` trains into runs/lstm_2d but exports only with ``ARGS="--export ..."``; the
``--export-set`` keys are tracking-time settings written into the exported JSON). Run:
``mot-jax track ../shared/data/MOT17/train/MOT17-* --out runs/lstm --config lstm``.
Expected result and run time: README.md, "Tracking results" (the "mot_jax lstm" rows) and
"LSTM motion model". ``mot-jax config show lstm`` lists every key with its value.
"""

from mot_jax.config import Config
from mot_jax.tracking.stages import deepsort_stages


def get_config() -> Config:
  # The committed weights carry a Kalman filter beside the LSTM (observe "filtered", coast_mode
  # "kalman" in lstm_2d.json), which reads kalman.*: report its posterior (as the kalman
  # tracker does) and match with Deep SORT's rule. Both chosen on pooled leave-one-sequence-out
  # CV (experiments/cv_2d.py; docs/results/lstm.md), over "fused" / "detection"
  # output and "max_matches".
  return Config(name="lstm", motion="lstm", output="posterior", stages=deepsort_stages())
