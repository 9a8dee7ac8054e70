"""Box conversions and pairwise overlaps, written once for NumPy and JAX (``xp`` argument).

Conventions: ``xywh`` = top-left x, y, width, height (MOTChallenge files); ``cxcywh`` = centre x,
y, width, height (tracker state); ``xyxy`` = corners. Pairwise functions broadcast (T, 1, 4)
against (1, D, 4) (SORT's ``iou_batch``) and return [T, D].
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def xywh_to_cxcywh(b, xp=np):
  return xp.concatenate([b[..., :2] + b[..., 2:] / 2, b[..., 2:]], axis=-1)


def cxcywh_to_xywh(b, xp=np):
  return xp.concatenate([b[..., :2] - b[..., 2:] / 2, b[..., 2:]], axis=-1)


def cxcywh_to_xyxy(b, xp=np):
  return xp.concatenate([b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2], axis=-1)


def xyxy_to_cxcywh(b, xp=np):
  return xp.concatenate([(b[..., :2] + b[..., 2:]) / 2, b[..., 2:] - b[..., :2]], axis=-1)


def _intersection_elementwise(a, b, xp):
  """Intersection areas of cxcywh boxes a [..., 4] and b [..., 4] (broadcast) -> [...]."""
  a, b = cxcywh_to_xyxy(a, xp), cxcywh_to_xyxy(b, xp)
  iw = xp.clip(xp.minimum(a[..., 2], b[..., 2]) - xp.maximum(a[..., 0], b[..., 0]), 0, None)
  ih = xp.clip(xp.minimum(a[..., 3], b[..., 3]) - xp.maximum(a[..., 1], b[..., 1]), 0, None)
  return iw * ih


def _intersection(a, b, xp):
  """Pairwise intersection areas of cxcywh boxes a [T, 4] and b [D, 4] -> [T, D]."""
  return _intersection_elementwise(a[:, None, :], b[None, :, :], xp)


def area(b):
  return b[..., 2] * b[..., 3]


def iou_elementwise(a, b, xp=np):
  """IoU of cxcywh boxes a [..., 4] and b [..., 4], broadcast elementwise -> [...].

  The one IoU of the code base (``iou_matrix`` is its pairwise broadcast); degenerate
  (zero-area) pairs give 0 rather than NaN. The evaluators keep TrackEval's own corner
  arithmetic (``eval/metrics.py``), so that matches at exactly 0.5 fall as TrackEval's do.
  """
  inter = _intersection_elementwise(a, b, xp)
  union = area(a) + area(b) - inter
  return xp.where(union > 0, inter / xp.where(union > 0, union, 1), 0)


def iou_matrix(a, b, xp=jnp):
  """Intersection over union of cxcywh boxes a [T, 4] against b [D, 4] -> [T, D]."""
  return iou_elementwise(a[:, None, :], b[None, :, :], xp)


def iou_within_reach(a, b, reach, xp=jnp):
  """The best IoU of each b_j with a_i moved by at most ``reach`` per axis: [T, D].

  With ``reach`` = k sigma of a prediction's centre this is the IoU over the prediction's
  "possible region of object presence" (the paper, Sec. III-A); reach 0 gives ``iou_matrix``.

  Args:
    a: [T, 4] cxcywh; b: [D, 4] cxcywh; reach: [T, 2] non-negative (x, y) slack.
  """
  offset = b[None, :, :2] - a[:, None, :2]
  shift = xp.clip(offset, -reach[:, None, :], reach[:, None, :])
  centre = a[:, None, :2] + shift
  half_a, half_b = a[:, None, 2:] / 2, b[None, :, 2:] / 2
  lo = xp.maximum(centre - half_a, b[None, :, :2] - half_b)
  hi = xp.minimum(centre + half_a, b[None, :, :2] + half_b)
  wh = xp.clip(hi - lo, 0, None)
  inter = wh[..., 0] * wh[..., 1]
  union = area(a)[:, None] + area(b)[None, :] - inter
  return xp.where(union > 0, inter / xp.where(union > 0, union, 1), 0)


def ioa_matrix(a, b, xp=jnp):
  """Intersection over the area of a: [T, D] with entry (i, j) = |a_i ∩ b_j| / |a_i|."""
  inter = _intersection(a, b, xp)
  ar = area(a)[:, None]
  return xp.where(ar > 0, inter / xp.where(ar > 0, ar, 1), 0)


def occluded_fraction(boxes, valid, xp=jnp):
  """Occluded fraction of each box by the others (eq. 6's gamma): max_j IOA(i, j), j != i.

  Args:
    boxes: [D, 4] cxcywh.
    valid: [D] bool; padded boxes neither occlude nor are reported (0).
  Returns:
    [D] in [0, 1].
  """
  ioa = ioa_matrix(boxes, boxes, xp)
  n = boxes.shape[0]
  keep = valid[:, None] & valid[None, :] & ~xp.eye(n, dtype=bool)
  return xp.max(xp.where(keep, ioa, 0), axis=1, initial=0)


def occluded_fraction_by(boxes, occluders, mask, xp=jnp):
  """Occluded fraction of each box by a set of other boxes: max_j IOA(i, j) over mask[i, j].

  Args:
    boxes: [N, 4] cxcywh.
    occluders: [M, 4] cxcywh.
    mask: [N, M] bool: which occluders count for which box.
  Returns:
    [N] in [0, 1] (0 where no occluder counts).
  """
  return xp.max(xp.where(mask, ioa_matrix(boxes, occluders, xp), 0), axis=1, initial=0)
