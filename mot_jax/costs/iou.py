"""The ``iou`` cost term: eq. 5's d_ij = 1 - IoU of the track's predicted box and the detection,
gating ``d_ij < iou.gate`` (T of eq. 5).

``iou.spread_scale`` k > 0 widens the gate by the prediction's spread ("a possible region of
object presence", Sec. III-A): a pair is admitted when the detection overlaps the prediction
moved by up to k sigma of its centre (:func:`mot_jax.boxes.iou_within_reach`), while the cost
stays the plain IoU distance, accepted up to 1 (any admitted pair).
"""

from __future__ import annotations

import dataclasses

from mot_jax import boxes as bx
from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class IoUSettings:
  gate: float = 0.7  # T of eq. 5: a pair is admissible iff 1 - IoU < gate
  spread_scale: float = 0.0  # k > 0: gate on the IoU with the prediction moved by k sigma

  def __post_init__(self):
    if not 0.0 < self.gate <= 1.0:
      raise ConfigError(f"iou.gate must be in (0, 1] (an IoU distance), got {self.gate!r}")
    if not self.spread_scale >= 0.0:
      raise ConfigError(f"iou.spread_scale must be >= 0, got {self.spread_scale!r}")


def _distance(params, inputs):
  del params
  return 1.0 - bx.iou_matrix(inputs.pred, inputs.dets.boxes)


def build(settings: IoUSettings, ctx: registry.BuildContext) -> CostTerm:
  k = settings.spread_scale
  reach = None
  if k > 0:
    def reach(params, inputs):
      del params
      return 1.0 - bx.iou_within_reach(inputs.pred, inputs.dets.boxes, k * inputs.spread[:, :2])
  return CostTerm("iou", None, _distance, accept=1.0, gate=settings.gate, strict=True,
                  gate_fn=reach)


registry.register(registry.PartSpec(
    kind="cost", name="iou", build=build, settings=IoUSettings, geometries=("box2d",),
    doc="eq. 5's IoU distance 1 - IoU(prediction, detection), gate 1 - IoU < iou.gate"))
