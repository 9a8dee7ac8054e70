"""The 3D overlap cost terms ``iou3d``, ``bev_iou`` and ``giou3d``: 1 - overlap of the track's
predicted 3D box and the detection, gating ``1 - overlap < NAME.gate``, all from the one
rotated-rectangle machinery of :mod:`mot_jax.boxes3d` (Sutherland-Hodgman, the paper's eq. 9
overlap; gift wrapping and the same shoelace for GIoU's enclosing hull). GIoU (AB3DMOT's
``giou_3d``) lies in [-1, 1], so its distance reaches 2: a gate above 1 admits disjoint pairs,
which only GIoU can rank.
"""

from __future__ import annotations

import dataclasses

from mot_jax import boxes3d, registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError


_SETTINGS = {}


def settings_of(name: str, **values):
  """The settings of the 3D overlap term ``name`` with ``values`` (e.g. ``gate=0.99``)."""
  return _SETTINGS[name](**values)


def _register(name: str, overlap, max_distance: float, default_gate: float, doc: str):
  @dataclasses.dataclass(frozen=True)
  class Settings:
    gate: float = default_gate  # admit a pair iff 1 - overlap < gate

    def __post_init__(self):
      if not 0.0 < self.gate <= max_distance:
        raise ConfigError(f"{name}.gate must be in (0, {max_distance:g}] (the distance 1 - "
                          f"overlap reaches {max_distance:g}), got {self.gate!r}")

  Settings.__name__ = Settings.__qualname__ = f"{name}_settings"
  _SETTINGS[name] = Settings

  def fn(params, inputs):
    del params
    return 1.0 - overlap(inputs.pred, inputs.dets.boxes)

  registry.register(registry.PartSpec(
      kind="cost", name=name, settings=Settings, geometries=("box3d",), doc=doc,
      build=lambda s, ctx: CostTerm(name, None, fn, accept=max_distance, gate=s.gate,
                                    strict=True)))


# AB3DMOT's KITTI thresholds as defaults: 3D IoU > 0.01, GIoU > -0.2.
_register("iou3d", boxes3d.iou3d_matrix, 1.0, 0.99, "1 - 3D IoU, gate < iou3d.gate")
_register("bev_iou", boxes3d.bev_iou_matrix, 1.0, 0.99, "1 - BEV IoU, gate < bev_iou.gate")
_register("giou3d", boxes3d.giou3d_matrix, 2.0, 1.2,
          "1 - 3D GIoU (AB3DMOT's giou_3d), in [0, 2], gate < giou3d.gate")
