"""3D boxes in KITTI camera coordinates: bird's-eye-view polygons, overlaps and projection.

A 3D box is ``(x, y, z, h, w, l, ry)``: (x, y, z) the centre of the box's BOTTOM face in camera
coordinates (metres; x right, y down, z forward), (h, w, l) its height, width and length, and
``ry`` the rotation about the camera's y axis (radians). The box spans [y - h, y] vertically.
The bird's-eye view (BEV) is the x-z plane.

Corner convention (KITTI's, the one AB3DMOT uses): in the box's own frame the length runs along
x and the width along z, and the rotation is ``R_y(ry) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]``,
so a BEV point (u, v) of the box frame lands at (x + c u + s v, z - s u + c v).
:func:`bev_corners` lists the four BEV corners counter-clockwise in (x, z) axes:
(-l/2, +w/2), (-l/2, -w/2), (+l/2, -w/2), (+l/2, +w/2) of the box frame.

The BEV intersection (:func:`bev_intersection`) is the paper's differentiable overlap of eq. 9
(Sec. III-F) and the one implementation behind BEV IoU and 3D IoU in association and
evaluation: Sutherland-Hodgman clipping of one rectangle by the four edges of the other with a
fixed budget of 8 vertices (a convex n-gon cut by one half-plane has at most n + 1 vertices, so
4 + 4 cuts need at most 8), each stage's candidate points (two per edge) compacted into a
zero-padded prefix with a count, then the shoelace area of that prefix. It is written for ONE
pair; pairs are batched by broadcasting trailing dimensions (see :func:`_intersection` for why
not vmap; vmap works too). Numerics:

* Both polygons are translated so the midpoint of the two centres is the origin: the shoelace
  sum of absolute KITTI coordinates (tens of metres) would lose ~1e-4 relative precision in
  float32.
* Every division has a positive floor and no branch computes a NaN, so values AND gradients are
  finite at degenerate configurations (identical, touching, zero-size boxes), also inside the
  ``jnp.where`` branches that are not selected (``jax.debug_nans`` checks those too).
* Negative sizes count as zero; a box with zero BEV area intersects nothing.

The generalised IoU (:func:`giou3d`, AB3DMOT's ``giou_3d`` gate) adds the enclosing area C:
the convex hull of the 8 BEV corners (:func:`_hull_area`: each corner's hull test and its
successor around an interior point, [8, 8] comparisons, then a shoelace).

Association reads the BEV intersection through :func:`bev_intersection_edges` (Green's theorem
over the edges clipped to the other rectangle; :data:`FAST`): the same areas to float32
rounding, several times faster on XLA:CPU. Eq. 9's loss and the 3D evaluation keep the
Sutherland-Hodgman clipper the design names.

Association reads these overlaps through pre-gated matrices (:func:`pregated_matrix`): a
cheap, conservative per-pair test (:func:`overlap_candidates`, :func:`giou_candidates`) marks
the pairs that can overlap or pass a GIoU gate, and the polygon code runs only on those,
gathered into a fixed budget of pair slots (a few candidates against 256-1024 track x detection
pairs per KITTI frame; the full matrix when more), so shapes never change.

Functions keep the input's floating dtype (float32 by default; float64 under ``jax.enable_x64``
for gradient checks). :func:`bev_iou_matrix_np`, :func:`iou3d_matrix_np` and
:func:`giou3d_matrix_np` are thin NumPy wrappers of the same jitted code for host-side
evaluation.
"""

from __future__ import annotations


import jax
import jax.numpy as jnp
import numpy as np

MAX_VERTICES = 8  # Sutherland-Hodgman budget: 4 + one per clipping edge of the other box
_FLOOR = 1e-12  # floor of |d_s| + |d_e| (length^2 units): far below float32 resolution


def _float(x):
  x = jnp.asarray(x)
  return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.float32)


def bev_corners(box7) -> jax.Array:
  """The four BEV corners of a 3D box, counter-clockwise in (x, z) axes.

  Args:
    box7: [..., 7] (x, y, z, h, w, l, ry).

  Returns:
    [..., 4, 2] corners (x, z) in metres.
  """
  box7 = _float(box7)
  w = jnp.maximum(box7[..., 4], 0.0)
  l = jnp.maximum(box7[..., 5], 0.0)
  c, s = jnp.cos(box7[..., 6]), jnp.sin(box7[..., 6])
  cx, cz = _rect_corners(box7[..., 0], box7[..., 2], w, l, c, s, axis=-1)
  return jnp.stack([cx, cz], axis=-1)


def _rect_corners(x, z, w, l, c, s, axis: int):
  """The corners' (x, z) of :func:`bev_corners` from the centre, the non-negative sizes and
  cos / sin of ry (broadcast against each other), the 4 corners along ``axis``."""
  u = jnp.stack(jnp.broadcast_arrays(-l, -l, l, l), axis=axis) / 2  # box frame, the length
  v = jnp.stack(jnp.broadcast_arrays(w, -w, -w, w), axis=axis) / 2  # box frame, the width
  x, z, c, s = (jnp.expand_dims(t, axis) for t in (x, z, c, s))
  return x + c * u + s * v, z - s * u + c * v


def _clip(px, pz, n, ax, az, bx, bz, out_slots: int):
  """Sutherland-Hodgman: the convex polygons ``(px, pz)[:n]`` cut by the half-planes left of a -> b.

  Layout: vertex slots lead, any batch shape trails (see :func:`_intersection`).

  Args:
    px, pz: [m, ...] vertex coordinates (counter-clockwise), valid in the prefix of length n.
    n: [...] int32 vertex counts (0..m).
    ax, az, bx, bz: [...] the clipping edges (inside on the left; points on it are inside).
    out_slots: the output budget (m + 1 suffices for a convex polygon).

  Returns:
    (px, pz [out_slots, ...] zero-padded, n [...] int32). Candidates beyond the budget (only
    possible through rounding at near-degenerate polygons) are dropped.
  """
  m = px.shape[0]
  bshape = px.shape[1:]
  idx = jnp.arange(m).reshape((m,) + (1,) * len(bshape))
  edge_ok = idx < n
  last = idx == n - 1  # its edge closes the polygon: it ends at vertex 0

  def following(v):  # v[i + 1] on each polygon's cycle
    return jnp.where(last, v[:1], jnp.roll(v, -1, axis=0))

  ex, ez = following(px), following(pz)
  dx, dz = bx - ax, bz - az
  d_s = dx * (pz - az) - dz * (px - ax)  # > 0: left of a -> b (inside)
  d_e = following(d_s)
  s_in, e_in = d_s >= 0, d_e >= 0
  # Where the signs differ t = d_s / (d_s - d_e) = |d_s| / (|d_s| + |d_e|) in [0, 1]; the floor
  # only acts where the signs agree, where t is unused.
  t = jnp.abs(d_s) / jnp.maximum(jnp.abs(d_s) + jnp.abs(d_e), _FLOOR)

  def interleave(u, v):  # [u_0, v_0, u_1, v_1, ...] along the slot axis
    return jnp.stack([u, v], axis=1).reshape((2 * m,) + bshape)

  # Each edge s -> e emits [its crossing point if it crosses, e if e is inside], in this order.
  cand_x = interleave(px + t * (ex - px), ex)
  cand_z = interleave(pz + t * (ez - pz), ez)
  keep = interleave(edge_ok & (s_in != e_in), edge_ok & e_in)
  # Output slot of each kept candidate: an inclusive prefix sum, as a matmul (XLA:CPU runs the
  # reduce-window of jnp.cumsum much slower at these sizes), then a one-hot gather.
  tri = jnp.tril(jnp.ones((2 * m, 2 * m), px.dtype))
  pos = jnp.tensordot(tri, keep.astype(px.dtype), axes=1) - 1
  slots = jnp.arange(out_slots, dtype=px.dtype).reshape((out_slots, 1) + (1,) * len(bshape))
  onehot = (keep[None] & (pos[None] == slots)).astype(px.dtype)  # [out, 2m, ...]
  out_x = jnp.sum(onehot * cand_x[None], axis=1)
  out_z = jnp.sum(onehot * cand_z[None], axis=1)
  return out_x, out_z, jnp.minimum(jnp.sum(keep, axis=0), out_slots).astype(jnp.int32)


def _shoelace(px, pz, n):
  """Signed areas of the polygons ``(px, pz)[:n]`` ([m, ...] -> [...]; > 0 counter-clockwise)."""
  m = px.shape[0]
  idx = jnp.arange(m).reshape((m,) + (1,) * (px.ndim - 1))
  last = idx == n - 1
  nx = jnp.where(last, px[:1], jnp.roll(px, -1, axis=0))
  nz = jnp.where(last, pz[:1], jnp.roll(pz, -1, axis=0))
  return 0.5 * jnp.sum(jnp.where(idx < n, px * nz - pz * nx, 0.0), axis=0)


def bev_area(box7) -> jax.Array:
  """BEV area w * l of [..., 7] boxes -> [...] (negative sizes count as zero)."""
  box7 = _float(box7)
  return jnp.maximum(box7[..., 4], 0.0) * jnp.maximum(box7[..., 5], 0.0)


def _intersection(a, b):
  """BEV intersection areas of boxes a, b [7, ...] (parameter axis first), broadcast -> [...].

  The single-pair algorithm with the pair index as trailing broadcast dimensions. Batching by
  broadcasting instead of ``vmap`` is deliberate: vmap puts the batch axis first, so every
  array is [pairs, slots] with a minor axis of 4-16 slots, which XLA:CPU runs ~3x slower than
  [slots, pairs] (measured 12.0 ms vs 3.4 ms for a 64 x 64 matrix, 0.85 ms vs 0.29 ms for
  16 x 16). ``vmap`` over :func:`bev_intersection` still works and gives the same numbers.
  """
  # Translation-invariant, so the shift carries no gradient (see the module docstring).
  ox = jax.lax.stop_gradient(0.5 * (a[0] + b[0]))
  oz = jax.lax.stop_gradient(0.5 * (a[2] + b[2]))
  ca = bev_corners(jnp.moveaxis(a, 0, -1))  # [..., 4, 2]
  cb = bev_corners(jnp.moveaxis(b, 0, -1))
  shape = jnp.broadcast_shapes(a.shape[1:], b.shape[1:])
  px = jnp.broadcast_to(jnp.moveaxis(ca[..., 0], -1, 0) - ox, (4,) + shape)
  pz = jnp.broadcast_to(jnp.moveaxis(ca[..., 1], -1, 0) - oz, (4,) + shape)
  qx = jnp.moveaxis(cb[..., 0], -1, 0) - ox  # [4, ...] the clipping polygon
  qz = jnp.moveaxis(cb[..., 1], -1, 0) - oz
  n = jnp.full(shape, 4, jnp.int32)
  for k in range(4):  # one cut per edge of b; the budget grows by one per cut (4 + 4 = 8)
    j = (k + 1) % 4
    px, pz, n = _clip(px, pz, n, qx[k], qz[k], qx[j], qz[j], min(5 + k, MAX_VERTICES))
  area = jnp.maximum(_shoelace(px, pz, n), 0.0)
  ok = (bev_area(jnp.moveaxis(a, 0, -1)) > 0) & (bev_area(jnp.moveaxis(b, 0, -1)) > 0)
  return jnp.where(ok, area, 0.0)


def bev_intersection(box_a7, box_b7) -> jax.Array:
  """Area of the intersection of two boxes' BEV rectangles (eq. 9's v_i,BEV ∩ v_j,BEV).

  Differentiable in both boxes. Written for one pair; leading dimensions broadcast (so
  ``bev_intersection(a[:, None], b[None])`` is the pairwise matrix), and it can be vmapped.

  Args:
    box_a7, box_b7: [..., 7] (x, y, z, h, w, l, ry); for one pair [7] each.

  Returns:
    [...] areas in square metres (0 for disjoint or zero-size boxes); [] for one pair.
  """
  a, b = _float(box_a7), _float(box_b7)
  return _intersection(jnp.moveaxis(a, -1, 0), jnp.moveaxis(b, -1, 0))


# ------------------------------------------------------------------ association's intersection
_SHRINK_REL = 1e-5  # tau of _edges_intersection, relative to the pair's longest side


def _edge_pieces(px, pz, cx, cz, c, s, hl, hw):
  """The parts of the closed polygon ``(px, pz)`` [4, ...]'s edges p_k -> p_k+1 inside the
  rectangle |u| <= hl, |v| <= hw of the frame centred at (cx, cz) with heading cos c, sin s
  (Liang-Barsky on each edge). Returns (start x, z, end x, z, length fraction t1 - t0), [4, ...]
  each; an edge with nothing inside has fraction 0 and its start equal to its end."""
  qx, qz = jnp.roll(px, -1, axis=0), jnp.roll(pz, -1, axis=0)

  def local(x, z):  # the inverse of bev_corners' (u, v) -> (c u + s v, -s u + c v)
    dx, dz = x - cx, z - cz
    return c * dx - s * dz, s * dx + c * dz

  u0, v0 = local(px, pz)
  u1, v1 = local(qx, qz)
  t0, t1 = jnp.zeros_like(u0), jnp.ones_like(u0)
  for a0, a1, h in ((u0, u1, hl), (-u0, -u1, hl), (v0, v1, hw), (-v0, -v1, hw)):
    s0, s1 = h - a0, h - a1  # signed distances inside the half-plane a <= h at both ends
    # Where the signs differ s0 - s1 is nonzero and t in [0, 1]; elsewhere t is unused.
    t = s0 / jnp.where(s0 != s1, s0 - s1, 1.0)
    t0 = jnp.where((s0 < 0) & (s1 >= 0), jnp.maximum(t0, t), t0)  # enters here
    t1 = jnp.where((s0 >= 0) & (s1 < 0), jnp.minimum(t1, t), t1)  # leaves here
    t1 = jnp.where((s0 < 0) & (s1 < 0), t0, t1)  # wholly outside
  t1 = jnp.maximum(t1, t0)
  return (px + t0 * (qx - px), pz + t0 * (qz - pz), px + t1 * (qx - px), pz + t1 * (qz - pz),
          t1 - t0)


def _edges_intersection(a, b):
  """BEV intersection areas of boxes a, b [7, ...] (parameter axis first) by Green's theorem.

  The boundary of A n B is the part of A's edges inside B and the part of B's edges inside A,
  so its area is half the sum of cross(start, end) over those pieces: each edge clipped to the
  other rectangle in that rectangle's own frame (an axis-aligned box there), no vertex list, no
  compaction, about a seventh of the Sutherland-Hodgman clipper's time on XLA:CPU (``make
  bench``). Edges lying on each other (identical boxes, shared sides) would be counted twice or
  not at all, so B is shrunk by tau (1e-5 of the longest side): A n B_tau has no coincident
  edges, and the first-order term tau x (length of B_tau's edges inside A) gives A n B back up
  to 4 tau^2 (the shrunk corners). Agrees with :func:`_intersection` to float32 rounding
  (tests/test_boxes3d.py, also on identical, touching and half-overlapping boxes)."""
  ox = jax.lax.stop_gradient(0.5 * (a[0] + b[0]))  # as in _intersection: float32 precision
  oz = jax.lax.stop_gradient(0.5 * (a[2] + b[2]))
  wa, la = jnp.maximum(a[4], 0.0), jnp.maximum(a[5], 0.0)
  wb, lb = jnp.maximum(b[4], 0.0), jnp.maximum(b[5], 0.0)
  ca, sa, cb, sb = jnp.cos(a[6]), jnp.sin(a[6]), jnp.cos(b[6]), jnp.sin(b[6])
  xa, za, xb, zb = a[0] - ox, a[2] - oz, b[0] - ox, b[2] - oz
  tau = jax.lax.stop_gradient(_SHRINK_REL * jnp.maximum(jnp.maximum(wa, la), jnp.maximum(wb, lb)))
  wt, lt = jnp.maximum(wb - 2 * tau, 0.0), jnp.maximum(lb - 2 * tau, 0.0)  # B_tau

  pax, paz = _rect_corners(xa, za, wa, la, ca, sa, axis=0)
  pbx, pbz = _rect_corners(xb, zb, wt, lt, cb, sb, axis=0)
  ex0, ez0, ex1, ez1, _ = _edge_pieces(pax, paz, xb, zb, cb, sb, lt / 2, wt / 2)
  fx0, fz0, fx1, fz1, frac = _edge_pieces(pbx, pbz, xa, za, ca, sa, la / 2, wa / 2)
  side = jnp.stack(jnp.broadcast_arrays(wt, lt, wt, lt))  # edge k of bev_corners' order
  area = 0.5 * (jnp.sum(ex0 * ez1 - ez0 * ex1, axis=0) + jnp.sum(fx0 * fz1 - fz0 * fx1, axis=0))
  area = area + tau * jnp.sum(frac * side, axis=0)
  ok = (wa * la > 0) & (wb * lb > 0)
  return jnp.where(ok, jnp.clip(area, 0.0, jnp.minimum(wa * la, wb * lb)), 0.0)


def bev_intersection_edges(box_a7, box_b7) -> jax.Array:
  """:func:`bev_intersection` by clipped edges (:func:`_edges_intersection`): the same areas to
  float32 rounding, much faster; association's overlaps (:data:`FAST`). Eq. 9's loss and the
  evaluation keep the Sutherland-Hodgman clipper."""
  a, b = _float(box_a7), _float(box_b7)
  return _edges_intersection(jnp.moveaxis(a, -1, 0), jnp.moveaxis(b, -1, 0))


def vertical_overlap(box_a7, box_b7) -> jax.Array:
  """Overlap of the vertical extents [y - h, y] of two boxes (metres, >= 0); broadcasts."""
  box_a7, box_b7 = _float(box_a7), _float(box_b7)
  top = jnp.maximum(box_a7[..., 1] - jnp.maximum(box_a7[..., 3], 0.0),
                    box_b7[..., 1] - jnp.maximum(box_b7[..., 3], 0.0))
  bottom = jnp.minimum(box_a7[..., 1], box_b7[..., 1])
  return jnp.maximum(bottom - top, 0.0)


def _safe_ratio(num, den):
  ok = den > 0
  return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def bev_iou(box_a7, box_b7, intersection=None) -> jax.Array:
  """BEV IoU of two boxes (broadcasting like :func:`bev_intersection`) in [0, 1].

  ``intersection``: the BEV intersection function (default :func:`bev_intersection`; the
  association terms pass :func:`bev_intersection_edges`); so for :func:`iou3d`, :func:`giou3d`.
  """
  a, b = _float(box_a7), _float(box_b7)
  inter = (intersection or bev_intersection)(a, b)
  return jnp.minimum(_safe_ratio(inter, bev_area(a) + bev_area(b) - inter), 1.0)


def iou3d(box_a7, box_b7, intersection=None) -> jax.Array:
  """3D IoU of two boxes: BEV intersection x vertical overlap over the union volume."""
  a, b = _float(box_a7), _float(box_b7)
  inter = (intersection or bev_intersection)(a, b) * vertical_overlap(a, b)
  vol_a = bev_area(a) * jnp.maximum(a[..., 3], 0.0)
  vol_b = bev_area(b) * jnp.maximum(b[..., 3], 0.0)
  return jnp.minimum(_safe_ratio(inter, vol_a + vol_b - inter), 1.0)


def _pseudo_angle(dx, dz):
  """A monotone stand-in for atan2(dz, dx) in (-2, 2] (the "diamond angle": 2 is 180 degrees,
  and the opposite direction lies exactly 2 away), without a transcendental."""
  r = dz / jnp.maximum(jnp.abs(dx) + jnp.abs(dz), jnp.finfo(dx.dtype).tiny)
  return jnp.where(dx >= 0, r, jnp.where(dz >= 0, 2.0 - r, -2.0 - r))


def _hull_area(a, b):
  """BEV area of the convex hull of the 8 corners of boxes a, b [7, ...] -> [...].

  No walk: with c the corners' mean (inside the hull), corner i is a hull vertex iff the
  directions from it to every other corner span at most 180 degrees, measured from i -> c
  (then the cut at c -> i lies in the gap), and the hull's boundary joins each vertex to the
  next vertex counter-clockwise around c; the shoelace over those pairs is the area. Every
  step is an [8, 8] comparison, about half the time of gift wrapping on XLA:CPU, and no
  vertex order can go wrong: near-duplicate corners (a box and its copy turned by 180 degrees,
  whose corners agree only to rounding) or near-collinear ones change the area by their
  distance from the hull's edge at most. Corners within ``eps`` (1e-6 of the points' extent) of
  an earlier corner count once.
  """
  ox = jax.lax.stop_gradient(0.5 * (a[0] + b[0]))  # as in _intersection: float32 precision
  oz = jax.lax.stop_gradient(0.5 * (a[2] + b[2]))
  ca = bev_corners(jnp.moveaxis(a, 0, -1))  # [..., 4, 2]
  cb = bev_corners(jnp.moveaxis(b, 0, -1))
  shape = jnp.broadcast_shapes(a.shape[1:], b.shape[1:])
  px = jnp.concatenate([jnp.broadcast_to(jnp.moveaxis(c[..., 0], -1, 0), (4,) + shape)
                        for c in (ca, cb)]) - ox
  pz = jnp.concatenate([jnp.broadcast_to(jnp.moveaxis(c[..., 1], -1, 0), (4,) + shape)
                        for c in (ca, cb)]) - oz
  m = px.shape[0]
  extent = jnp.maximum(jnp.max(jnp.abs(px), axis=0), jnp.max(jnp.abs(pz), axis=0))
  eps = 1e-6 * extent + jnp.finfo(px.dtype).tiny
  vx, vz = jnp.mean(px, axis=0) - px, jnp.mean(pz, axis=0) - pz  # [i]: from i to c
  ux, uz = px[None] - px[:, None], pz[None] - pz[:, None]  # [i, k]: from i to k
  far = jnp.abs(ux) + jnp.abs(uz) > eps
  rel = _pseudo_angle(vx[:, None] * ux + vz[:, None] * uz, vx[:, None] * uz - vz[:, None] * ux)
  span = jnp.max(jnp.where(far, rel, -2.0), axis=1) - jnp.min(jnp.where(far, rel, 2.0), axis=1)
  earlier = (jnp.arange(m)[:, None] > jnp.arange(m)[None, :]).reshape((m, m) + (1,) * len(shape))
  first = ~jnp.any(earlier & ~far, axis=1)
  vertex = first & (span <= 2.0 + 1e-6) & (jnp.abs(vx) + jnp.abs(vz) > eps)
  ang = _pseudo_angle(-vx, -vz)  # [i]: around c
  turn = jnp.mod(ang[None] - ang[:, None], 4.0)  # [i, j]: counter-clockwise from i to j
  succ = jnp.argmin(jnp.where(vertex[None] & (turn > 0), turn, 5.0), axis=1)
  sx, sz = jnp.take_along_axis(px, succ, axis=0), jnp.take_along_axis(pz, succ, axis=0)
  return jnp.maximum(0.5 * jnp.sum(jnp.where(vertex, px * sz - pz * sx, 0.0), axis=0), 0.0)


def bev_hull_area(box_a7, box_b7) -> jax.Array:
  """Area of the convex hull of two boxes' BEV rectangles (GIoU's enclosing area C).

  The hull of the 8 corners (:func:`_hull_area`) and its shoelace area; broadcasts like
  :func:`bev_intersection`.

  Args:
    box_a7, box_b7: [..., 7] (x, y, z, h, w, l, ry).

  Returns:
    [...] areas in square metres (>= the union of the two rectangles).
  """
  a, b = _float(box_a7), _float(box_b7)
  return _hull_area(jnp.moveaxis(a, -1, 0), jnp.moveaxis(b, -1, 0))


def vertical_span(box_a7, box_b7) -> jax.Array:
  """Height of the smallest vertical extent holding both boxes' [y - h, y] (metres); broadcasts."""
  box_a7, box_b7 = _float(box_a7), _float(box_b7)
  top = jnp.minimum(box_a7[..., 1] - jnp.maximum(box_a7[..., 3], 0.0),
                    box_b7[..., 1] - jnp.maximum(box_b7[..., 3], 0.0))
  bottom = jnp.maximum(box_a7[..., 1], box_b7[..., 1])
  return jnp.maximum(bottom - top, 0.0)


def giou3d(box_a7, box_b7, intersection=None) -> jax.Array:
  """3D generalised IoU as AB3DMOT's ``dist_metrics.iou(..., 'giou_3d')``, in [-1, 1].

  GIoU = I / U - (C - U) / C with I = BEV intersection x vertical overlap, U the union volume,
  and C the enclosing volume: the convex hull of the two BEV rectangles times the vertical span
  of both boxes (:func:`bev_hull_area`, :func:`vertical_span`). Disjoint boxes score below 0,
  the more so the farther apart, so a GIoU gate admits near misses that IoU cannot tell apart.
  C = 0 (both boxes degenerate) gives I / U = 0 and no penalty, so 0.
  """
  a, b = _float(box_a7), _float(box_b7)
  inter = (intersection or bev_intersection)(a, b) * vertical_overlap(a, b)
  vol_a = bev_area(a) * jnp.maximum(a[..., 3], 0.0)
  vol_b = bev_area(b) * jnp.maximum(b[..., 3], 0.0)
  union = vol_a + vol_b - inter
  hull = bev_hull_area(a, b) * vertical_span(a, b)
  iou = jnp.minimum(_safe_ratio(inter, union), 1.0)
  return jnp.clip(iou - _safe_ratio(jnp.maximum(hull - union, 0.0), hull), -1.0, 1.0)


def _pairs(a, b):
  a, b = _float(a), _float(b)
  return a[:, None, :], b[None, :, :]


def bev_intersection_matrix(a, b) -> jax.Array:
  """BEV intersection areas of all pairs: a [N, 7], b [M, 7] -> [N, M]."""
  return bev_intersection(*_pairs(a, b))


def bev_iou_matrix(a, b) -> jax.Array:
  """BEV IoU of all pairs: a [N, 7], b [M, 7] -> [N, M] in [0, 1]."""
  return bev_iou(*_pairs(a, b))


def iou3d_matrix(a, b) -> jax.Array:
  """3D IoU of all pairs (BEV intersection x vertical overlap): a [N, 7], b [M, 7] -> [N, M]."""
  return iou3d(*_pairs(a, b))


def giou3d_matrix(a, b) -> jax.Array:
  """3D GIoU of all pairs (:func:`giou3d`): a [N, 7], b [M, 7] -> [N, M] in [-1, 1]."""
  return giou3d(*_pairs(a, b))


#: Association's overlaps: IoU and BEV IoU on :func:`bev_intersection_edges` (same values to
#: float32 rounding as the functions of the same name, about 3x faster pre-gated); GIoU keeps
#: the Sutherland-Hodgman clipper, which XLA:CPU runs faster beside the hull inside a pre-gate's
#: gather (measured per frame on KITTI val Pedestrian, ``experiments/bench.py``).
FAST = {"iou3d": lambda a, b: iou3d(a, b, intersection=bev_intersection_edges),
        "bev_iou": lambda a, b: bev_iou(a, b, intersection=bev_intersection_edges),
        "giou3d": giou3d}


# ------------------------------------------------------------------ pre-gated matrices
# Association needs an overlap only where it can pass a gate, and on KITTI a frame has a few
# such track x detection pairs among hundreds. The tests below are conservative bounds: a pair
# they reject is one whose full value the gate rejects too (and, for the overlaps, whose value
# IS the fill: 3D IoU 0). Their margins (1 cm and 1e-4 relative in distance, 1e-3 relative in
# area) are far above float32 rounding at KITTI scales and far below what moves a decision.
PREGATE_BUDGET = 32  # pair slots of the sparse branch (KITTI train: 6 candidates per Car
# frame at the median, 23 at the 99th percentile, 29 at most; Pedestrian / Cyclist: none in
# most frames)
_GAP = 1e-2  # metres: circumscribed circles this far apart hold disjoint rectangles
_DIST_REL = 1e-4
_AREA_REL = 1e-3


def _half(v):
  return 0.5 * jnp.maximum(v, 0.0)


def bev_apart(a, b) -> jax.Array:
  """[..., 7] x [..., 7] -> [...] bool (broadcasting): the BEV circumscribed circles are apart
  by more than a margin, so the rectangles are disjoint.

  Then no point of one rectangle lies within rounding of the other, so the clipper of
  :func:`bev_intersection` keeps no vertex and returns exactly 0, not a rounding sliver.
  """
  a, b = _float(a), _float(b)
  d = jnp.hypot(a[..., 0] - b[..., 0], a[..., 2] - b[..., 2])
  reach = (jnp.hypot(_half(a[..., 4]), _half(a[..., 5]))
           + jnp.hypot(_half(b[..., 4]), _half(b[..., 5])))
  return d * (1.0 - _DIST_REL) >= reach + _GAP


def overlap_candidates(a, b, vertical: bool = True) -> jax.Array:
  """Pairs whose BEV (and, ``vertical``, 3D) intersection can be non-zero: a [T, 7], b [D, 7]
  -> [T, D] bool. Every other pair has intersection exactly 0, so BEV / 3D IoU exactly 0."""
  a, b = _pairs(a, b)
  near = ~bev_apart(a, b)
  return near & (vertical_overlap(a, b) > 0) if vertical else near


def _half_chord(box7, nx, nz):
  """Half-length of the chord of a box's BEV rectangle through its centre along unit (nx, nz)."""
  c, s = jnp.cos(box7[..., 6]), jnp.sin(box7[..., 6])
  hl, hw = _half(box7[..., 5]), _half(box7[..., 4])
  along_l = jnp.abs(nx * c - nz * s)  # |n . length axis (c, -s)|
  along_w = jnp.abs(nx * s + nz * c)  # |n . width axis (s, c)|
  return hl * hw / jnp.maximum(jnp.maximum(hw * along_l, hl * along_w), _FLOOR)


def hull_area_lower_bound(a, b, apart=None) -> jax.Array:
  """A lower bound of :func:`bev_hull_area` (broadcasting), cheap: no hull.

  With u the direction from a's centre to b's (distance d) and n normal to it, the hull holds
  the trapezoid between the chords of a and b along n through their centres (area d (k_a +
  k_b), k the half-chords) and, beyond them, the far half of each rectangle (a chord through
  the centre halves a rectangle): d (k_a + k_b) + (A_a + A_b) / 2. Where ``apart``
  (:func:`bev_apart`) it also holds both disjoint rectangles, A_a + A_b.
  """
  a, b = _float(a), _float(b)
  dx, dz = b[..., 0] - a[..., 0], b[..., 2] - a[..., 2]
  d = jnp.hypot(dx, dz)
  inv = 1.0 / jnp.maximum(d, _FLOOR)
  nx, nz = -dz * inv, dx * inv  # at d = 0 any n serves, and d * (...) = 0
  areas = bev_area(a) + bev_area(b)
  trapezoid = d * (_half_chord(a, nx, nz) + _half_chord(b, nx, nz)) + 0.5 * areas
  return trapezoid if apart is None else jnp.where(apart, jnp.maximum(trapezoid, areas),
                                                   trapezoid)


def giou_candidates(a, b, gate: float) -> jax.Array:
  """Pairs whose GIoU distance 1 - GIoU can be below ``gate``: a [T, 7], b [D, 7] -> [T, D].

  A pair with zero intersection (:func:`bev_apart`, or no vertical overlap) has 1 - GIoU = 2 -
  U / C with U = V_a + V_b; C >= :func:`hull_area_lower_bound` x the vertical span, so it
  passes the gate only if U > (2 - gate) C_lower. The rest are candidates.
  """
  a, b = _pairs(a, b)
  apart = bev_apart(a, b)
  touching = ~apart & (vertical_overlap(a, b) > 0)
  union = (bev_area(a) * jnp.maximum(a[..., 3], 0.0) + bev_area(b) * jnp.maximum(b[..., 3], 0.0))
  enclosing = hull_area_lower_bound(a, b, apart) * vertical_span(a, b)
  return touching | (union > (2.0 - gate) * enclosing * (1.0 - _AREA_REL))


def pregated_matrix(pair_fn, a, b, candidates, fill: float, budget: int = PREGATE_BUDGET):
  """``pair_fn`` of the candidate pairs, ``fill`` elsewhere: a [T, 7], b [D, 7] -> [T, D].

  ``pair_fn(x [..., 7], y [..., 7]) -> [...]`` is a broadcasting pair function (:func:`iou3d`,
  :func:`giou3d`, ...). One branch of a ``lax.switch`` runs, chosen by the number of
  candidates: none (every cell ``fill``), at most ``budget`` (those pairs gathered into
  ``budget`` slots, computed as a flat batch and scattered back), or more (the full matrix,
  masked). Shapes are fixed per (T, D), so nothing recompiles. One sparse budget, not several:
  XLA:CPU charges every polygon-code instance in the program on each call, run or not (~15 us
  for the 3D IoU, ~45 us for GIoU, measured), and a ``lax.while_loop`` over chunks measured
  slower still. On the candidates the values are those of the full matrix up to float32
  rounding (XLA's vectorised loops round by lane position: the full matrix itself moves by an
  ulp between capacities).
  """
  a, b = _float(a), _float(b)
  t, d = candidates.shape
  n = t * d
  flat = candidates.reshape(-1)
  count = jnp.sum(flat, dtype=jnp.int32)

  def none(_):
    return jnp.full((t, d), fill, a.dtype)

  def sparse(_):
    idx = jnp.nonzero(flat, size=budget, fill_value=n)[0]  # n marks an empty slot
    ti, di = jnp.minimum(idx // d, t - 1), idx % d
    vals = pair_fn(a[ti], b[di]).astype(a.dtype)
    return jnp.full((n,), fill, a.dtype).at[idx].set(vals, mode="drop").reshape(t, d)

  def full(_):
    return jnp.where(candidates, pair_fn(a[:, None, :], b[None, :, :]).astype(a.dtype), fill)

  if budget >= n:  # the full matrix is no larger than the sparse batch
    return jax.lax.cond(count > 0, full, none, None)
  which = (count > 0).astype(jnp.int32) + (count > budget).astype(jnp.int32)
  return jax.lax.switch(which, [none, sparse, full], None)


_bev_iou_jit = jax.jit(bev_iou_matrix)
_iou3d_jit = jax.jit(iou3d_matrix)
_giou3d_jit = jax.jit(giou3d_matrix)


def _np_wrapper(fn, a, b) -> np.ndarray:
  a = np.asarray(a, np.float32).reshape(-1, 7)
  b = np.asarray(b, np.float32).reshape(-1, 7)
  if len(a) == 0 or len(b) == 0:
    return np.zeros((len(a), len(b)), np.float64)
  return np.asarray(jax.device_get(fn(a, b)), np.float64)


def bev_iou_matrix_np(a, b) -> np.ndarray:
  """:func:`bev_iou_matrix` for host-side NumPy callers: a [N, 7], b [M, 7] -> [N, M] float64.

  Computed in float32 by the same jitted code (values accurate to ~1e-6); empty inputs give an
  empty matrix.
  """
  return _np_wrapper(_bev_iou_jit, a, b)


def iou3d_matrix_np(a, b) -> np.ndarray:
  """:func:`iou3d_matrix` for host-side NumPy callers: a [N, 7], b [M, 7] -> [N, M] float64."""
  return _np_wrapper(_iou3d_jit, a, b)


def giou3d_matrix_np(a, b) -> np.ndarray:
  """:func:`giou3d_matrix` for host-side NumPy callers: a [N, 7], b [M, 7] -> [N, M] float64."""
  return _np_wrapper(_giou3d_jit, a, b)


def corners_3d(box7, xp=np):
  """The eight corners of 3D boxes in camera coordinates (AB3DMOT's ``box2corners3d_camcoord``).

  Args:
    box7: [N, 7] (x, y, z, h, w, l, ry).
    xp: ``numpy`` or ``jax.numpy``.

  Returns:
    [N, 8, 3] corners (x, y, z): 0-3 the bottom face (at y), 4-7 the top face (at y - h).
  """
  box7 = xp.asarray(box7)
  x, y, z, h, w, l, ry = (box7[..., i, None] for i in range(7))
  zeros = xp.zeros_like(l)
  u = xp.concatenate([l, l, -l, -l, l, l, -l, -l], axis=-1) / 2
  up = xp.concatenate([zeros] * 4 + [-h] * 4, axis=-1)
  v = xp.concatenate([w, -w, -w, w, w, -w, -w, w], axis=-1) / 2
  c, s = xp.cos(ry), xp.sin(ry)
  return xp.stack([x + c * u + s * v, y + up, z - s * u + c * v], axis=-1)


def project_to_image(box7, P2, xp=np, min_depth: float = 1e-3):
  """2D boxes of 3D boxes: the bounding rectangle of their 8 projected corners.

  Args:
    box7: [N, 7] (x, y, z, h, w, l, ry) in camera coordinates.
    P2: [3, 4] camera projection matrix (KITTI calib ``P2``).
    xp: ``numpy`` (the default, host-side result writing) or ``jax.numpy``.
    min_depth: corners closer than this in depth are projected as if at this depth, so a box
      reaching behind the camera gives a large but finite rectangle.

  Returns:
    [N, 4] (x1, y1, x2, y2) pixels, NOT clipped to the image (the caller clips).
  """
  corners = corners_3d(box7, xp)  # [N, 8, 3]
  P2 = xp.asarray(P2)
  hom = xp.concatenate([corners, xp.ones_like(corners[..., :1])], axis=-1)
  uvw = hom @ P2.T  # [N, 8, 3]
  depth = xp.maximum(uvw[..., 2], min_depth)
  u, v = uvw[..., 0] / depth, uvw[..., 1] / depth
  return xp.stack([u.min(-1), v.min(-1), u.max(-1), v.max(-1)], axis=-1)
