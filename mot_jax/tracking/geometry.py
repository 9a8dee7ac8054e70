"""The box geometries, registered as the parts ``box2d`` and ``box3d``.

A :class:`~mot_jax.contracts.Geometry` says what a box is (its width B and layout), how the
user's boxes map to the tracker's internal layout and back, and the occluded fraction of eq. 6
where the geometry has one. The overlaps the association gates on are cost terms
(:mod:`mot_jax.costs`: ``iou`` in 2D; ``iou3d``, ``bev_iou``, ``giou3d`` in 3D). The frame loop
(:mod:`mot_jax.tracking.tracker`) calls only these fields; a 3D tracker is the same loop with a
3D geometry.

Writing result files is the data layer's job (``mot_jax.data.motchallenge.write_results``,
KITTI's writer): the tracker hands back :class:`mot_jax.tracking.types.Results` in the
geometry's user layout, which is the layout those writers take.
"""

from __future__ import annotations

import numpy as np

from mot_jax import boxes as bx
from mot_jax import registry
from mot_jax.contracts import Geometry


def _xywh_to_cxcywh_host(b) -> np.ndarray:
  """[n, 4] float32 copy; :func:`mot_jax.boxes.xywh_to_cxcywh` in two in-place NumPy calls
  (the frame loop runs it every frame)."""
  out = np.array(b, np.float32)
  out[:, :2] += out[:, 2:] * 0.5
  return out


def _cxcywh_to_xywh_host(b) -> np.ndarray:
  """[n, 4] float64 copy; :func:`mot_jax.boxes.cxcywh_to_xywh` in place."""
  out = np.array(b, np.float64)
  out[:, :2] -= out[:, 2:] * 0.5
  return out


def box2d() -> Geometry:
  """Axis-aligned image boxes: users speak MOTChallenge's (x, y, w, h) top-left, the tracker
  (cx, cy, w, h); IOA occlusion (eq. 6)."""
  return Geometry(name="box2d", box_fields=("cx", "cy", "w", "h"),
                  user_fields=("x", "y", "w", "h"), dummy_box=(16.0, 16.0, 8.0, 16.0),
                  to_internal=_xywh_to_cxcywh_host, to_user=_cxcywh_to_xywh_host,
                  occlusion=bx.occluded_fraction, occlusion_by=bx.occluded_fraction_by)


def _float32(b) -> np.ndarray:
  return np.asarray(b, np.float32)


def _float64(b) -> np.ndarray:
  return np.asarray(b, np.float64)


def box3d() -> Geometry:
  """KITTI 3D boxes (x, y, z, h, w, l, ry) in camera coordinates (users and tracker alike)."""
  return Geometry(name="box3d", box_fields=("x", "y", "z", "h", "w", "l", "ry"),
                  user_fields=("x", "y", "z", "h", "w", "l", "ry"),
                  # far behind the camera: an empty slot overlaps nothing
                  dummy_box=(0.0, 0.0, -1000.0, 1.5, 1.6, 3.9, 0.0),
                  to_internal=_float32, to_user=_float64)


registry.register(registry.PartSpec(
    kind="geometry", name="box2d", build=lambda settings, ctx: box2d(),
    doc="image boxes: (x, y, w, h) pixels in, (cx, cy, w, h) inside; IOA occlusion (eq. 6)"))
registry.register(registry.PartSpec(
    kind="geometry", name="box3d", build=lambda settings, ctx: box3d(),
    doc="KITTI camera-coordinate 3D boxes (x, y, z, h, w, l, ry)"))
