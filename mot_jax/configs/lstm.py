"""The LSTM tracker: the paper's anchor LSTM (Sec. III-A) as the motion model, IoU association.

Uses the default weights committed in ``mot_jax/weights/lstm_2d.{msgpack,json}``; reproduce
them with ``python experiments/train_2d.py --workdir runs/lstm_2d --export
mot_jax/weights/lstm_2d`` (``make train-2d`` trains into runs/lstm_2d but exports only with
``ARGS="--export mot_jax/weights/lstm_2d"``). Run:
``mot-jax track ../shared/data/MOT17/train/MOT17-* --out runs/lstm --config lstm``.
Expected result and run time: README.md, "Tracking results" (the "mot_jax lstm" rows) and
"LSTM motion model". ``mot-jax config show lstm`` lists every key with its value.
"""

import dataclasses

from mot_jax.config import Config
from mot_jax.tracking.tracker import TrackerConfig


def get_config() -> Config:
  # The LSTM has no filter of its own: report the prediction and the detection weighted by the
  # LSTM's spread ("fused"). Chosen over "detection" and det_noise 0.1 on the LSTM's training
  # sequences only (MOT17-02/04/05 and the five MOT15 training sequences).
  # Matching: Deep SORT's rule (the default) and "max_matches" differ by <= 0.4 IDF1 on the
  # README's MOT17 / MOT15 rows; for this tracker max_matches was the better one (README,
  # "Tracking results"), for the Kalman tracker deepsort.
  return Config(name="lstm", motion="lstm",
                tracker=dataclasses.replace(TrackerConfig(), output_box="fused",
                                            matching="max_matches"))
