"""The ``iou_last`` cost term: 1 - IoU of a track's LAST OBSERVED box (not its prediction) and
the detection, gating ``1 - IoU < iou_last.gate``.

OC-SORT's observation-centric recovery (OCR): after the association on predictions, the tracks
left unmatched are matched to the high-score detections left over by the IoU of their last
observation, which recovers a track whose prediction drifted off its object while it coasted
(e.g. a pedestrian that stopped behind an occluder). The stage is a config's last one
(:func:`mot_jax.tracking.stages.ocr_stage`, ``experiments/configs/kalman_ocr.py``); the memory
is the term's per-slot extras (:func:`mot_jax.costs.observations.last_box_extras`).
"""

from __future__ import annotations

import dataclasses

from mot_jax import boxes as bx
from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.costs.observations import last_box_extras
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class IoULastSettings:
  gate: float = 0.7  # a pair is admissible iff 1 - IoU(last observation, det) < gate (OC-SORT:
  # IoU > its iou_threshold 0.3)

  def __post_init__(self):
    if not 0.0 < self.gate <= 1.0:
      raise ConfigError(f"iou_last.gate must be in (0, 1] (an IoU distance), got {self.gate!r}")


def _distance(params, inputs):
  del params
  return 1.0 - bx.iou_matrix(inputs.extras["box"], inputs.dets.boxes)


def build(settings: IoULastSettings, ctx: registry.BuildContext) -> CostTerm:
  return CostTerm("iou_last", None, _distance, accept=1.0, gate=settings.gate, strict=True,
                  extras=last_box_extras(ctx.geometry.box_dim))


registry.register(registry.PartSpec(
    kind="cost", name="iou_last", build=build, settings=IoULastSettings, geometries=("box2d",),
    doc="OC-SORT's OCR: 1 - IoU(last observed box, detection), gate 1 - IoU < iou_last.gate"))
