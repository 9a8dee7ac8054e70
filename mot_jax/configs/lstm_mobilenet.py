"""The anchor LSTM (Sec. III-A) with MobileNetV2 ImageNet features in place of the Siamese
embedding: the appearance settings of ``kalman_mobilenet``, the motion and association of
``lstm``. Needs frames and the set-up step's weights (``data_prep/convert_mobilenetv2.py``).
"""

import dataclasses

from mot_jax.configs import kalman_mobilenet, lstm


def get_config():
  return dataclasses.replace(lstm.get_config(), name="lstm_mobilenet",
                             stages=kalman_mobilenet.STAGES,
                             parts={"mobilenet": kalman_mobilenet.MOBILENET})
