"""The ``ocm`` cost term: OC-SORT's observation-centric momentum (velocity direction
consistency), ``score_j * theta_ij / pi`` in [0, 1].

theta_ij is the angle between track i's direction (from its observation about
``ocm.delta_t`` frames before its last one to its last one, OC-SORT's ``velocity``) and the
direction from its previous observation (OC-SORT's ``k_previous_obs``: the oldest of the last
``delta_t`` frames with one, else the last) to detection j (its ``speed_direction_batch``),
weighted by detection j's score. A track without a direction yet (no match since birth) gives
theta = 90 degrees, as OC-SORT's zero velocity does. Added to the first stage's IoU cost with
OC-SORT's ``vdc_weight``: ``stages.cascade.cost=iou+0.2*ocm``.

OC-SORT maximises IoU + w * score * (pi/2 - theta) / pi; as a cost that is 1 - IoU + w * score *
theta / pi minus w * score / 2 per detection, a constant of the detection that this term drops
(so that it stays a non-negative cost): the same assignment among the detections a stage
matches, and matched pairs are still accepted by the IoU gate alone (the stage's bound is the
IoU gate plus w, above every gated pair's cost).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.costs.observations import direction_extras, previous_centre
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class OCMSettings:
  delta_t: int = 3  # OC-SORT's delta_t: frames back to the observation a direction starts at

  def __post_init__(self):
    if not isinstance(self.delta_t, int) or isinstance(self.delta_t, bool) or self.delta_t < 1:
      raise ConfigError(f"ocm.delta_t must be an int >= 1 (frames), got {self.delta_t!r}")


# Abramowitz & Stegun 4.4.46: arccos(x) = sqrt(1 - x) * sum_k a_k x^k on [0, 1], |error| <=
# 2e-8 rad (below float32's rounding of the angle). XLA's CPU arccos costs several times the
# rest of this term on a [T, D] matrix (measured: 155 of 190 us at T = 128, D = 64).
_ACOS = (1.5707963050, -0.2145988016, 0.0889789874, -0.0501743046, 0.0308918810,
         -0.0170881256, 0.0066700901, -0.0012624911)


def arccos(x):
  """``arccos`` of x in [-1, 1] by :data:`_ACOS` (``pi - arccos(-x)`` below 0)."""
  a = jnp.abs(x)
  poly = _ACOS[-1]
  for c in _ACOS[-2::-1]:
    poly = poly * a + c
  half = jnp.sqrt(1.0 - a) * poly
  return jnp.where(x < 0, jnp.pi - half, half)


def angle_cost(direction, previous, det_centres, det_scores):
  """[T, D]: ``score_j * angle(direction_i, det_j - previous_i) / pi``.

  Args:
    direction: [T, 2] unit vectors (or zeros: no direction, 90 degrees to everything).
    previous: [T, 2] the centres the detections' directions start from.
    det_centres: [D, 2]; det_scores: [D].
  """
  # x and y as separate [T, D] planes: a trailing axis of 2 costs XLA's CPU backend several
  # times more than the arithmetic on it
  dx = det_centres[None, :, 0] - previous[:, None, 0]
  dy = det_centres[None, :, 1] - previous[:, None, 1]
  norm = jnp.sqrt(dx * dx + dy * dy) + 1e-6  # OC-SORT's speed_direction_batch
  cos = jnp.clip((direction[:, 0:1] * dx + direction[:, 1:2] * dy) / norm, -1.0, 1.0)
  return det_scores[None, :] * arccos(cos) / jnp.pi


def _cost(params, inputs):
  del params
  ex = inputs.extras
  return angle_cost(ex["direction"], previous_centre(ex), inputs.dets.boxes[:, :2],
                    inputs.dets.scores)


def build(settings: OCMSettings, ctx: registry.BuildContext) -> CostTerm:
  del ctx
  return CostTerm("ocm", None, _cost, accept=1.0, extras=direction_extras(settings.delta_t))


registry.register(registry.PartSpec(
    kind="cost", name="ocm", build=build, settings=OCMSettings, geometries=("box2d",),
    doc="OC-SORT's OCM: detection score x the angle between a track's observed direction and "
        "the direction to the detection / pi"))
