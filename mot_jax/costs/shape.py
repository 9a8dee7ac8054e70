"""The ``shape`` cost term: BoostTrack's shape similarity as a distance, ``1 - exp(-(|w_t -
w_d| / max(w_t, w_d) + |h_t - h_d| / max(h_t, h_d)))`` of the track's predicted box and the
detection, in [0, 1): 0 for the same width and height, wherever the boxes are.

BoostTrack adds ``lambda_shape * conf * S_shape`` to the IoU similarity it matches on (its
corrected form, each side normalised by its own larger value; ``lambda_shape`` 0.25, ``conf``
the product of the detection's and the track's confidence). Here it is a term to add to a
stage's IoU cost without the confidence factor: ``stages.cascade.cost=iou+0.25*shape`` (the
IoU gate still decides which pairs are admissible; it cannot gate on its own).
"""

from __future__ import annotations

import jax.numpy as jnp

from mot_jax import registry
from mot_jax.contracts import CostTerm


def shape_distance(a, b, xp=jnp):
  """[T, D]: ``1 - S_shape`` of cxcywh boxes a [T, 4] against b [D, 4]."""
  wa, ha = a[:, None, 2], a[:, None, 3]
  wb, hb = b[None, :, 2], b[None, :, 3]
  s = (xp.abs(wa - wb) / xp.maximum(xp.maximum(wa, wb), 1e-9)
       + xp.abs(ha - hb) / xp.maximum(xp.maximum(ha, hb), 1e-9))
  return 1.0 - xp.exp(-s)


def _distance(params, inputs):
  del params
  return shape_distance(inputs.pred, inputs.dets.boxes)


def build(settings, ctx: registry.BuildContext) -> CostTerm:
  del settings, ctx
  return CostTerm("shape", None, _distance, accept=1.0)


registry.register(registry.PartSpec(
    kind="cost", name="shape", build=build, settings=None, geometries=("box2d",),
    doc="BoostTrack's shape similarity as a distance 1 - S_shape (no gate: add it to iou)"))
