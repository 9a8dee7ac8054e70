"""The ``hmiou`` cost term: Hybrid-SORT's height-modulated IoU as a distance,
``1 - HIoU * IoU`` of the track's predicted box and the detection, gating ``< hmiou.gate``.

HIoU is the overlap of the two boxes' vertical extents over the extent they span together
(their IoU along y alone): for pedestrians seen from a camera above the ground, boxes of people
at different depths overlap in x more often than in height, so down-weighting a pair whose
heights and feet disagree separates them where the plain IoU does not (Hybrid-SORT, AAAI 2024,
"height modulated IoU"). Use it in place of eq. 5's IoU distance:
``stages.cascade.cost=hmiou stages.cascade.gates=hmiou`` (and the same for ``stages.iou``).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from mot_jax import boxes as bx
from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class HMIoUSettings:
  gate: float = 0.7  # a pair is admissible iff 1 - HIoU * IoU < gate (as iou.gate)

  def __post_init__(self):
    if not 0.0 < self.gate <= 1.0:
      raise ConfigError(f"hmiou.gate must be in (0, 1] (a distance), got {self.gate!r}")


def height_iou(a, b, xp=jnp):
  """[T, D]: the IoU of the vertical extents of cxcywh boxes a [T, 4] and b [D, 4]."""
  top_a, bottom_a = a[:, None, 1] - a[:, None, 3] / 2, a[:, None, 1] + a[:, None, 3] / 2
  top_b, bottom_b = b[None, :, 1] - b[None, :, 3] / 2, b[None, :, 1] + b[None, :, 3] / 2
  inter = xp.clip(xp.minimum(bottom_a, bottom_b) - xp.maximum(top_a, top_b), 0, None)
  span = xp.maximum(bottom_a, bottom_b) - xp.minimum(top_a, top_b)
  return xp.where(span > 0, inter / xp.where(span > 0, span, 1), 0)


def hmiou_matrix(a, b, xp=jnp):
  """[T, D]: Hybrid-SORT's height-modulated IoU, HIoU * IoU (cxcywh boxes)."""
  return height_iou(a, b, xp) * bx.iou_matrix(a, b, xp)


def _distance(params, inputs):
  del params
  return 1.0 - hmiou_matrix(inputs.pred, inputs.dets.boxes)


def build(settings: HMIoUSettings, ctx: registry.BuildContext) -> CostTerm:
  del ctx
  return CostTerm("hmiou", None, _distance, accept=1.0, gate=settings.gate, strict=True)


registry.register(registry.PartSpec(
    kind="cost", name="hmiou", build=build, settings=HMIoUSettings, geometries=("box2d",),
    doc="Hybrid-SORT's height-modulated IoU distance 1 - HIoU * IoU, gate < hmiou.gate"))
