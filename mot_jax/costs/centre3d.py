"""The cost term ``centre3d``: the distance in metres between the centres of a track's
predicted 3D box and a detection (AB3DMOT's ``dist_3d``, its Cyclist metric on KITTI: a pair is
admitted when the centres are less than 2 m apart), gating ``distance < centre3d.gate``.
Cheaper than any overlap: no polygon clipping.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from mot_jax import registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError

MAX_DISTANCE = 100.0  # metres: the largest gate (AB3DMOT's affinity floor is -100)


@dataclasses.dataclass(frozen=True)
class Centre3DSettings:
  gate: float = 2.0  # admit a pair iff the centres are closer than this (metres)

  def __post_init__(self):
    if not 0.0 < self.gate <= MAX_DISTANCE:
      raise ConfigError(f"centre3d.gate must be in (0, {MAX_DISTANCE:g}] metres, got "
                        f"{self.gate!r}")


def centre_distance(a, b):
  """[T, 7] x [D, 7] (x, y, z, h, w, l, ry) -> [T, D] Euclidean distance of the centres."""
  d = a[:, None, :3] - b[None, :, :3]
  return jnp.sqrt(jnp.sum(d * d, axis=-1))


def _cost(params, inputs):
  del params
  return centre_distance(inputs.pred, inputs.dets.boxes)


registry.register(registry.PartSpec(
    kind="cost", name="centre3d", settings=Centre3DSettings, geometries=("box3d",),
    doc="distance of the 3D box centres in metres (AB3DMOT's dist_3d), gate < centre3d.gate",
    build=lambda s, ctx: CostTerm("centre3d", None, _cost, accept=MAX_DISTANCE, gate=s.gate,
                                  strict=True)))
