"""Box geometry as a swappable tracker part.

A :class:`Geometry` says what a box is (its width B and layout), how the user's boxes map to the
tracker's internal layout and back, the pairwise overlap the association gates on (eq. 5's d_ij
is ``1 - overlap``), the occluded fraction of eq. 6 where the geometry has one, and whether
association is class-aware. The frame loop (:mod:`mot_jax.tracking.tracker`) calls only these
fields; a 3D tracker is the same loop with a 3D geometry.

Writing result files is the data layer's job (``mot_jax.data.motchallenge.write_results``,
KITTI's writer): the tracker hands back :class:`mot_jax.tracking.types.Results` in the
geometry's user layout, which is the layout those writers take.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from mot_jax import boxes as bx


@dataclasses.dataclass(frozen=True)
class Geometry:
  """A box geometry: layout, conversions and overlaps (all pure functions).

  Attributes:
    name: e.g. "box2d".
    box_fields: internal layout, one name per box parameter (B = len(box_fields)).
    user_fields: the layout users pass to ``Tracker.step`` and get back.
    dummy_box: a valid internal box that keeps empty slots finite.
    to_internal: host, NumPy: user boxes [n, B] -> internal [n, B].
    to_user: host, NumPy: internal boxes [n, B] -> user layout [n, B].
    overlap: device, jnp: (a [T, B], b [D, B]) -> [T, D] in [0, 1] (IoU-like; box3d's GIoU
      in [-1, 1]); the gate.
    occlusion: device, jnp: (boxes [D, B], present [D] bool) -> [D] occluded fraction of each box
      by the others (eq. 6's gamma), or None where the geometry has no such notion.
    occlusion_by: device, jnp: (boxes [N, B], occluders [M, B], mask [N, M] bool) -> [N] the
      occluded fraction of each box by the occluders its mask row selects (eq. 6's gamma with
      the coasting tracks' predicted boxes as occluders), or None.
    class_aware: detections match only tracks of their own class (KITTI), or any track (MOT).
  """
  name: str
  box_fields: tuple[str, ...]
  user_fields: tuple[str, ...]
  dummy_box: tuple[float, ...]
  to_internal: Callable
  to_user: Callable
  overlap: Callable
  occlusion: Callable | None = None
  occlusion_by: Callable | None = None
  class_aware: bool = False
  max_distance: float = 1.0  # the largest association distance 1 - overlap (GIoU: 2)

  @property
  def box_dim(self) -> int:
    return len(self.box_fields)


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


def box2d(class_aware: bool = False) -> Geometry:
  """Axis-aligned image boxes: users speak MOTChallenge's (x, y, w, h) top-left, the tracker
  (cx, cy, w, h); IoU gating; IOA occlusion (eq. 6)."""
  return Geometry(name="box2d", box_fields=("cx", "cy", "w", "h"),
                  user_fields=("x", "y", "w", "h"), dummy_box=(16.0, 16.0, 8.0, 16.0),
                  to_internal=_xywh_to_cxcywh_host, to_user=_cxcywh_to_xywh_host,
                  overlap=bx.iou_matrix, occlusion=bx.occluded_fraction,
                  occlusion_by=bx.occluded_fraction_by, class_aware=class_aware)


OVERLAPS_3D = ("iou3d", "bev_iou", "giou3d")
# The largest association distance (1 - overlap) of each 3D overlap: IoU distances lie in
# [0, 1], GIoU distances in [0, 2]. A gate (tracker.iou_gate) above 1 admits disjoint pairs,
# which only GIoU can rank (config.check_config enforces this).
OVERLAP3D_MAX_DISTANCE = {"iou3d": 1.0, "bev_iou": 1.0, "giou3d": 2.0}


def box3d(overlap: str = "iou3d", class_aware: bool = True) -> Geometry:
  """KITTI 3D boxes (x, y, z, h, w, l, ry) in camera coordinates (users and tracker alike);
  gating by 3D IoU, BEV IoU or 3D GIoU (AB3DMOT's ``giou_3d``; overlap in [-1, 1], so the
  distance 1 - GIoU lies in [0, 2]), all from the one rotated-rectangle machinery of
  :mod:`mot_jax.boxes3d` (Sutherland-Hodgman, the paper's eq. 9 overlap; gift wrapping and the
  same shoelace for GIoU's enclosing hull)."""
  from mot_jax import boxes3d
  if overlap not in OVERLAPS_3D:
    raise ValueError(f"overlap3d must be one of {OVERLAPS_3D} for 3D boxes, got {overlap!r}")
  fn = {"iou3d": boxes3d.iou3d_matrix, "bev_iou": boxes3d.bev_iou_matrix,
        "giou3d": boxes3d.giou3d_matrix}[overlap]
  return Geometry(name="box3d", box_fields=("x", "y", "z", "h", "w", "l", "ry"),
                  user_fields=("x", "y", "z", "h", "w", "l", "ry"),
                  # far behind the camera: an empty slot overlaps nothing
                  dummy_box=(0.0, 0.0, -1000.0, 1.5, 1.6, 3.9, 0.0),
                  to_internal=lambda b: np.asarray(b, np.float32),
                  to_user=lambda b: np.asarray(b, np.float64),
                  overlap=fn, occlusion=None, class_aware=class_aware,
                  max_distance=OVERLAP3D_MAX_DISTANCE[overlap])
