"""The 3D overlap cost terms ``iou3d``, ``bev_iou`` and ``giou3d``: 1 - overlap of the track's
predicted 3D box and the detection, gating ``1 - overlap < NAME.gate``, all from the one
rotated-rectangle machinery of :mod:`mot_jax.boxes3d` (Sutherland-Hodgman, the paper's eq. 9
overlap; gift wrapping and the same shoelace for GIoU's enclosing hull). GIoU (AB3DMOT's
``giou_3d``) lies in [-1, 1], so its distance reaches 2: a gate above 1 admits disjoint pairs,
which only GIoU can rank.

The terms compute the polygon overlap only for the pairs that can pass (pre-gated,
:func:`mot_jax.boxes3d.pregated_matrix`), not for every slot x detection pair: ``iou3d`` and
``bev_iou`` for the pairs whose boxes can intersect (every other pair's distance is exactly 1,
what the full matrix holds), ``giou3d`` for the pairs that can pass its gate, when every stage
that reads its cost also gates by it (``gated_wherever_read``; other pairs then hold the
distance 2, which the gate rejects as it rejects their full values); a stage that costs by
``giou3d`` without gating by it reads the full matrix. Padding detection rows are never
candidates (the association never reads them).
"""

from __future__ import annotations

import dataclasses

from mot_jax import boxes3d, registry
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError
from mot_jax.tracking.stages import parse_cost


_SETTINGS = {}
FULL = {}  # name -> (pair function, largest distance): the overlap terms, for full_term


def settings_of(name: str, **values):
  """The settings of the 3D overlap term ``name`` with ``values`` (e.g. ``gate=0.99``)."""
  return _SETTINGS[name](**values)


def gated_wherever_read(name: str, stages) -> bool:
  """Whether every stage (of ``stages``, the config's enabled ones) whose cost reads term
  ``name`` also gates by it, so that only the pairs its gate admits can matter; False without
  stages (a term built outside a config)."""
  readers = [s for s in stages if name in dict(parse_cost(s.cost))]
  return bool(stages) and all(name in s.gates for s in readers)


def _full(pair_fn):
  def fn(params, inputs):
    del params
    return 1.0 - pair_fn(inputs.pred[:, None, :], inputs.dets.boxes[None, :, :])
  return fn


def _pregated(pair_fn, candidates, fill: float):
  """The cost 1 - overlap on the pairs ``candidates(pred, det_boxes)`` marks, 1 - fill elsewhere."""
  def fn(params, inputs):
    del params
    a, b = inputs.pred, inputs.dets.boxes
    cand = candidates(a, b) & inputs.dets.valid[None, :]
    return 1.0 - boxes3d.pregated_matrix(pair_fn, a, b, cand, fill)
  return fn


def _register(name: str, pair_fn, build_fn, max_distance: float, default_gate: float,
              doc: str):
  """``pair_fn``: the broadcasting overlap; ``build_fn(settings, stages) -> cost fn``."""
  @dataclasses.dataclass(frozen=True)
  class Settings:
    gate: float = default_gate  # admit a pair iff 1 - overlap < gate

    def __post_init__(self):
      if not 0.0 < self.gate <= max_distance:
        raise ConfigError(f"{name}.gate must be in (0, {max_distance:g}] (the distance 1 - "
                          f"overlap reaches {max_distance:g}), got {self.gate!r}")

  Settings.__name__ = Settings.__qualname__ = f"{name}_settings"
  _SETTINGS[name] = Settings
  FULL[name] = (pair_fn, max_distance)

  def build(s, ctx):
    fn = build_fn(s, getattr(ctx, "stages", ()))
    return CostTerm(name, None, fn, accept=max_distance, gate=s.gate, strict=True)

  registry.register(registry.PartSpec(kind="cost", name=name, settings=Settings,
                                      geometries=("box3d",), doc=doc, build=build))


def _giou3d(s, stages):
  if not gated_wherever_read("giou3d", stages):
    return _full(boxes3d.giou3d)
  return _pregated(boxes3d.giou3d, lambda a, b: boxes3d.giou_candidates(a, b, s.gate), -1.0)


# AB3DMOT's KITTI thresholds as defaults: 3D IoU > 0.01, GIoU > -0.2.
def full_term(name: str, settings) -> CostTerm:
  """Term ``name`` on its full matrix (the polygon code for every slot x detection pair, no
  pre-gate): the reference that the pre-gated terms are measured against (``bench.py``)."""
  pair_fn, max_distance = FULL[name]
  return CostTerm(name, None, _full(pair_fn), accept=max_distance, gate=settings.gate,
                  strict=True)


_register("iou3d", boxes3d.iou3d,
          lambda s, stages: _pregated(boxes3d.iou3d, boxes3d.overlap_candidates, 0.0),
          1.0, 0.99, "1 - 3D IoU, gate < iou3d.gate")
_register("bev_iou", boxes3d.bev_iou,
          lambda s, stages: _pregated(
              boxes3d.bev_iou, lambda a, b: boxes3d.overlap_candidates(a, b, vertical=False), 0.0),
          1.0, 0.99, "1 - BEV IoU, gate < bev_iou.gate")
_register("giou3d", boxes3d.giou3d, _giou3d, 2.0, 1.2,
          "1 - 3D GIoU (AB3DMOT's giou_3d), in [0, 2], gate < giou3d.gate")
