"""The ``mahalanobis`` cost term: Deep SORT's gating distance, the squared Mahalanobis distance
of the detection to the track's predicted observation under the motion model's innovation
covariance, gating ``<= mahalanobis.gate`` (the chi-square 0.95 quantile with 4 degrees of
freedom by default, Deep SORT's ``chi2inv95[4]``). As a cost it ranks pairs by that distance.
"""

from __future__ import annotations

import dataclasses

import jax

from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError

CHI2INV95_4 = 9.4877  # Deep SORT's kalman_filter.chi2inv95[4]


@dataclasses.dataclass(frozen=True)
class MahalanobisSettings:
  gate: float = CHI2INV95_4  # admit a pair iff its squared distance is at most this

  def __post_init__(self):
    if not self.gate > 0:
      raise ConfigError(f"mahalanobis.gate must be > 0, got {self.gate!r}")


def build(settings: MahalanobisSettings, ctx: registry.BuildContext) -> CostTerm:
  model = ctx.motion
  if model.mahalanobis is None:
    raise ConfigError(f"the mahalanobis cost term needs a motion model with a Mahalanobis "
                      f"distance (kalman and an LSTM with its Kalman filter have one; this "
                      f"{model.name} model does not)")

  def fn(params, inputs):
    del params
    return jax.vmap(model.mahalanobis, in_axes=(None, 0, None, None))(
        inputs.motion_params, inputs.motion, inputs.dets.boxes, inputs.ctx)

  return CostTerm("mahalanobis", None, fn, accept=settings.gate, gate=settings.gate)


registry.register(registry.PartSpec(
    kind="cost", name="mahalanobis", build=build, settings=MahalanobisSettings,
    doc="Deep SORT's squared Mahalanobis distance to the prediction, gate <= mahalanobis.gate"))
