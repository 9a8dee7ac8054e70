"""The 3D overlap cost terms ``iou3d``, ``bev_iou`` and ``giou3d``: 1 - overlap of the track's
predicted 3D box and the detection, gating ``1 - overlap < NAME.gate``, from the rotated-rectangle
code of :mod:`mot_jax.boxes3d`: the clipped-edge BEV intersection
(:func:`mot_jax.boxes3d.bev_intersection_edges`, the same areas as eq. 9's Sutherland-Hodgman
clipper to float32 rounding, several times faster; the same tracks on every KITTI sequence) and
the convex hull of the 8 corners for GIoU's enclosing area. GIoU (AB3DMOT's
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
MAX_DISTANCE = {}  # name -> the term's largest distance (every 3D overlap term's name)
# The pair functions by BEV intersection: "edges" (association's, boxes3d.FAST) and
# "sutherland_hodgman" (eq. 9's clipper, which the loss and the evaluation use; benchmarks compare).
PAIR = {"edges": boxes3d.FAST,
        "sutherland_hodgman": {"iou3d": boxes3d.iou3d, "bev_iou": boxes3d.bev_iou,
                               "giou3d": boxes3d.giou3d}}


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


def _cost_fn(name: str, s, stages, *, pregate: bool = True, clipper: str = "edges"):
  """Term ``name``'s cost function: pre-gated where that keeps every decision (the module
  docstring), else the full matrix; ``pregate=False`` always the full matrix."""
  pair = PAIR[clipper][name]
  if not pregate or (name == "giou3d" and not gated_wherever_read("giou3d", stages)):
    return _full(pair)
  if name == "giou3d":
    return _pregated(pair, lambda a, b: boxes3d.giou_candidates(a, b, s.gate), -1.0)
  vertical = name == "iou3d"
  return _pregated(pair, lambda a, b: boxes3d.overlap_candidates(a, b, vertical=vertical), 0.0)


def _register(name: str, max_distance: float, default_gate: float, doc: str):
  @dataclasses.dataclass(frozen=True)
  class Settings:
    gate: float = default_gate  # admit a pair iff 1 - overlap < gate

    def __post_init__(self):
      if not 0.0 < self.gate <= max_distance:
        raise ConfigError(f"{name}.gate must be in (0, {max_distance:g}] (the distance 1 - "
                          f"overlap reaches {max_distance:g}), got {self.gate!r}")

  Settings.__name__ = Settings.__qualname__ = f"{name}_settings"
  _SETTINGS[name] = Settings
  MAX_DISTANCE[name] = max_distance

  def build(s, ctx):
    return variant_term(name, s, getattr(ctx, "stages", ()))

  registry.register(registry.PartSpec(kind="cost", name=name, settings=Settings,
                                      geometries=("box3d",), doc=doc, build=build))


def variant_term(name: str, settings, stages=(), *, pregate: bool = True,
                 clipper: str = "edges") -> CostTerm:
  """Term ``name`` as the registry builds it (``pregate=True, clipper="edges"``), or a reference
  that benchmarks and tests measure it against: ``pregate=False`` the polygon code on every
  slot x detection pair, ``clipper="sutherland_hodgman"`` eq. 9's clipper in place of the
  clipped-edge intersection; every variant gives the same decisions."""
  if clipper not in PAIR:
    raise ValueError(f"clipper: expected one of {sorted(PAIR)}, got {clipper!r}")
  fn = _cost_fn(name, settings, stages, pregate=pregate, clipper=clipper)
  return CostTerm(name, None, fn, accept=MAX_DISTANCE[name], gate=settings.gate, strict=True)


# AB3DMOT's KITTI thresholds as defaults: 3D IoU > 0.01, GIoU > -0.2.
_register("iou3d", 1.0, 0.99, "1 - 3D IoU, gate < iou3d.gate")
_register("bev_iou", 1.0, 0.99, "1 - BEV IoU, gate < bev_iou.gate")
_register("giou3d", 2.0, 1.2, "1 - 3D GIoU (AB3DMOT's giou_3d), in [0, 2], gate < giou3d.gate")
