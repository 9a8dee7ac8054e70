"""BEV polygon overlap, BEV / 3D IoU and projection (mot_jax.boxes3d) against exact oracles.

The oracle is shapely (test-only) on corners built here independently from KITTI's convention
(AB3DMOT's ``roty`` and corner lists), in float64 from the float32-rounded boxes: the comparison
measures our float32 arithmetic, at atol 1e-4 x the larger BEV area.
"""

from __future__ import annotations

import numpy as np
import pytest

import jax
import jax.numpy as jnp
from jax.test_util import check_grads

from mot_jax import boxes3d

shapely = pytest.importorskip("shapely")
from shapely.geometry import MultiPoint, Polygon  # noqa: E402

REL_TOL = 1e-4


def _box(x, z, w, l, ry, y=1.6, h=1.5):
  return np.array([x, y, z, h, w, l, ry], np.float64)


def _oracle_corners(box):
  """BEV corners in (x, z): R_y(ry) applied to the box frame's (l along x, w along z)."""
  x, _, z, _, w, l, ry = box
  c, s = np.cos(ry), np.sin(ry)
  rot = np.array([[c, s], [-s, c]])  # R_y restricted to (x, z)
  local = np.array([[l, l, -l, -l], [w, -w, -w, w]]) / 2
  return (rot @ local).T + np.array([x, z])


def _oracle_inter(a, b):
  return Polygon(_oracle_corners(a)).intersection(Polygon(_oracle_corners(b))).area


def _f32(x):
  return np.asarray(x, np.float32).astype(np.float64)


def _random_boxes(rng, n, spread=2.0, far=False):
  b = np.stack([rng.uniform(-spread, spread, n), rng.uniform(1.0, 2.0, n),
                rng.uniform(-spread, spread, n), rng.uniform(0.5, 2.5, n),
                rng.uniform(0.2, 4.0, n), rng.uniform(0.2, 6.0, n),
                rng.uniform(-np.pi, np.pi, n)], axis=1)
  if far:  # KITTI-scale positions: tens of metres from the camera
    b[:, 0] += rng.uniform(-30, 30, n)
    b[:, 2] += rng.uniform(0, 70, n)
  return b


_pair_inter = jax.jit(jax.vmap(boxes3d.bev_intersection))
# Eq. 9's Sutherland-Hodgman clipper (the loss, the evaluation) and association's clipped-edge
# formula: every oracle test below runs on both.
INTERSECTIONS = {"sutherland_hodgman": boxes3d.bev_intersection,
                 "edges": boxes3d.bev_intersection_edges}
PAIR_INTER = {k: jax.jit(jax.vmap(fn)) for k, fn in INTERSECTIONS.items()}
both = pytest.mark.parametrize("method", list(INTERSECTIONS))


def _check_against_oracle(a, b, method="sutherland_hodgman"):
  a, b = _f32(a), _f32(b)
  ours = np.asarray(PAIR_INTER[method](a.astype(np.float32), b.astype(np.float32)), np.float64)
  ref = np.array([_oracle_inter(x, y) for x, y in zip(a, b)])
  scale = np.maximum(a[:, 4] * a[:, 5], b[:, 4] * b[:, 5])
  err = np.abs(ours - ref)
  bad = err > REL_TOL * scale
  assert not bad.any(), (f"{bad.sum()} pairs off, worst {err.max()} at "
                         f"{a[np.argmax(err)]}, {b[np.argmax(err)]}: {ours[np.argmax(err)]} vs "
                         f"{ref[np.argmax(err)]}")
  return ref


def test_corner_convention():
  # ry = 0: length along x, width along z.
  c = np.asarray(boxes3d.bev_corners(_box(1.0, 2.0, 2.0, 4.0, 0.0)))
  np.testing.assert_allclose(c, [[-1, 3], [-1, 1], [3, 1], [3, 3]], atol=1e-6)
  # ry = pi/2: R_y maps the box's +x (length) onto camera -z.
  c = np.asarray(boxes3d.bev_corners(_box(1.0, 2.0, 2.0, 4.0, np.pi / 2)))
  np.testing.assert_allclose(np.sort(c[:, 0]), [0, 0, 2, 2], atol=1e-6)
  np.testing.assert_allclose(np.sort(c[:, 1]), [0, 0, 4, 4], atol=1e-6)
  np.testing.assert_allclose(c[2], [0.0, 0.0], atol=1e-6)  # (+l/2, -w/2) of the box frame
  rng = np.random.default_rng(0)
  boxes = _random_boxes(rng, 50, far=True)
  ours = np.asarray(boxes3d.bev_corners(boxes.astype(np.float32)))
  # Counter-clockwise (positive shoelace area w * l) and equal to the oracle's corners.
  for box, c in zip(boxes, ours):
    assert Polygon(c).exterior.is_ccw
    np.testing.assert_allclose(Polygon(c).area, box[4] * box[5], rtol=1e-4)
    np.testing.assert_allclose(c, _oracle_corners(box)[::-1], atol=1e-4)  # AB3DMOT 3, 2, 1, 0
  # Same as the bottom face of the 3D corners, in AB3DMOT's bottom order [3, 2, 1, 0].
  c3 = boxes3d.corners_3d(boxes)
  np.testing.assert_allclose(c3[:, [3, 2, 1, 0]][..., [0, 2]], ours, atol=1e-4)
  np.testing.assert_allclose(c3[:, :4, 1], boxes[:, 1:2].repeat(4, 1))
  np.testing.assert_allclose(c3[:, 4:, 1], (boxes[:, 1] - boxes[:, 3])[:, None].repeat(4, 1))


@pytest.mark.slow
@both
def test_random_pairs_match_shapely(method):
  rng = np.random.default_rng(1)
  near_a, near_b = _random_boxes(rng, 2000), _random_boxes(rng, 2000)
  far_a = _random_boxes(rng, 2000, far=True)
  far_b = far_a + np.concatenate([_random_boxes(rng, 2000)[:, :1] * 0.5, np.zeros((2000, 1)),
                                  _random_boxes(rng, 2000)[:, :1] * 0.5, np.zeros((2000, 4))],
                                 axis=1)
  far_b[:, 3:] = _random_boxes(rng, 2000)[:, 3:]
  ref = _check_against_oracle(np.concatenate([near_a, far_a]), np.concatenate([near_b, far_b]),
                              method)
  # The sample exercises every regime: disjoint, partial and contained pairs.
  assert 0.2 < np.mean(ref > 0) < 0.9
  areas = np.minimum(near_a[:, 4] * near_a[:, 5], near_b[:, 4] * near_b[:, 5])
  assert np.any(np.abs(ref[:2000] - areas) < 1e-9)  # some containment


def _degenerate_pairs():
  s2 = np.sqrt(2.0)
  a = _box(0.0, 0.0, 2.0, 4.0, 0.0)
  rot = 0.7
  heading = np.array([np.cos(rot), -np.sin(rot)])  # the box's length axis in (x, z)
  side = np.array([np.sin(rot), np.cos(rot)])  # its width axis
  ar = _box(1.0, 2.0, 2.0, 4.0, rot)

  def shifted(box, d):
    out = box.copy()
    out[0] += d[0]
    out[2] += d[1]
    return out

  cases = {
      "disjoint far": (a, _box(10.0, 10.0, 2.0, 4.0, 0.3)),
      "disjoint near": (a, _box(4.001, 0.0, 2.0, 4.0, 0.0)),
      "identical axis-aligned": (a, a.copy()),
      "identical rotated": (ar, ar.copy()),
      "identical, ry + pi": (ar, _box(1.0, 2.0, 2.0, 4.0, rot + np.pi)),
      "identical, ry = pi vs -pi": (_box(0, 0, 2, 4, np.pi), _box(0, 0, 2, 4, -np.pi)),
      "identical, 90 deg square": (_box(0, 0, 2, 2, 0.0), _box(0, 0, 2, 2, np.pi / 2)),
      "inside": (_box(0.0, 0.0, 4.0, 6.0, 0.2), _box(0.3, -0.2, 1.0, 1.5, 1.1)),
      "contains": (_box(0.3, -0.2, 1.0, 1.5, 1.1), _box(0.0, 0.0, 4.0, 6.0, 0.2)),
      "inside touching an edge": (a, _box(1.5, 0.0, 1.0, 1.0, 0.0)),
      "touching edge (length)": (a, _box(4.0, 0.0, 2.0, 4.0, 0.0)),
      "touching edge (width)": (a, _box(0.0, 2.0, 2.0, 4.0, 0.0)),
      "touching edge rotated": (ar, shifted(ar, 4.0 * heading)),
      "touching edge, half offset": (a, _box(4.0, 1.0, 2.0, 4.0, 0.0)),
      "touching corners": (_box(0, 0, 2, 2, 0.0), _box(2.0, 2.0, 2.0, 2.0, 0.0)),
      "touching corners rotated": (ar, shifted(ar, 4.0 * heading + 2.0 * side)),
      "corner on edge midpoint": (_box(0, 0, 2, 2, 0.0), _box(2.0, 0.0, s2, s2, np.pi / 4)),
      "parallel, half overlap": (ar, shifted(ar, 1.0 * side)),
      "parallel, collinear edges": (ar, shifted(ar, 1.0 * heading)),
      "parallel, axis-aligned offset": (a, _box(1.0, 0.5, 2.0, 4.0, 0.0)),
      "cross": (_box(0, 0, 1.0, 6.0, 0.0), _box(0, 0, 1.0, 6.0, np.pi / 2)),
      "octagon": (_box(0, 0, 2.0, 2.0, 0.0), _box(0, 0, 2.0, 2.0, np.pi / 4)),
      "octagon far": (_box(20, 50, 2.0, 2.0, 0.3), _box(20, 50, 2.0, 2.0, 0.3 + np.pi / 4)),
      "tiny rotation": (a, _box(0.0, 0.0, 2.0, 4.0, 1e-7)),
      "tiny shift": (a, _box(1e-7, 0.0, 2.0, 4.0, 0.0)),
      "zero width": (a, _box(0.0, 0.0, 0.0, 4.0, 0.3)),
      "zero length": (a, _box(0.5, 0.0, 2.0, 0.0, 0.3)),
      "zero size point inside": (a, _box(0.5, 0.2, 0.0, 0.0, 0.0)),
      "zero size on a corner": (a, _box(2.0, 1.0, 0.0, 0.0, 0.0)),
      "both zero size, same point": (_box(1, 1, 0, 0, 0), _box(1, 1, 0, 0, 0)),
      "zero size, identical segment": (_box(1, 1, 0, 3, 0.4), _box(1, 1, 0, 3, 0.4)),
  }
  return cases


DEGENERATE = _degenerate_pairs()


@pytest.mark.slow
@both
def test_degenerate_cases_match_shapely(method):
  names = list(DEGENERATE)
  a = np.stack([DEGENERATE[n][0] for n in names])
  b = np.stack([DEGENERATE[n][1] for n in names])
  ref = _check_against_oracle(a, b, method)
  ours = np.asarray(PAIR_INTER[method](a.astype(np.float32), b.astype(np.float32)))
  got = dict(zip(names, ours))
  # Spot values that the oracle comparison alone would not pin down.
  assert got["disjoint far"] == 0.0
  assert abs(got["identical rotated"] - 8.0) < 8e-4
  assert abs(got["cross"] - 1.0) < 1e-4
  assert abs(got["octagon"] - 8 * (np.sqrt(2) - 1)) < 4e-4  # regular octagon, inradius 1
  assert abs(got["octagon far"] - 8 * (np.sqrt(2) - 1)) < 4e-4
  for n in ("zero width", "zero length", "zero size point inside", "both zero size, same point",
            "zero size, identical segment"):
    assert got[n] == 0.0, n
  assert np.all(np.isfinite(ref))


def _vertical_overlap_oracle(a, b):
  return max(0.0, min(a[1], b[1]) - max(a[1] - a[3], b[1] - b[3]))


@pytest.mark.slow
def test_iou_matrices_match_shapely():
  rng = np.random.default_rng(2)
  a = _f32(_random_boxes(rng, 17, spread=3.0))
  b = _f32(_random_boxes(rng, 23, spread=3.0))
  b[:5] = a[:5]  # identical pairs: IoU 1
  inter = np.array([[_oracle_inter(x, y) for y in b] for x in a])
  area_a, area_b = a[:, 4] * a[:, 5], b[:, 4] * b[:, 5]
  bev_ref = inter / (area_a[:, None] + area_b[None, :] - inter)
  vo = np.array([[_vertical_overlap_oracle(x, y) for y in b] for x in a])
  vol_a, vol_b = area_a * a[:, 3], area_b * b[:, 3]
  i3 = inter * vo
  iou3_ref = i3 / (vol_a[:, None] + vol_b[None, :] - i3)
  bev = jax.jit(boxes3d.bev_iou_matrix)(a.astype(np.float32), b.astype(np.float32))
  iou3 = jax.jit(boxes3d.iou3d_matrix)(a.astype(np.float32), b.astype(np.float32))
  assert bev.shape == (17, 23) and bev.dtype == jnp.float32 and iou3.dtype == jnp.float32
  np.testing.assert_allclose(np.asarray(bev), bev_ref, atol=1e-4)
  np.testing.assert_allclose(np.asarray(iou3), iou3_ref, atol=1e-4)
  np.testing.assert_allclose(np.diag(np.asarray(iou3))[:5], 1.0, atol=1e-5)
  assert np.sum(iou3_ref > 0) > 10 and np.sum(vo == 0) > 0  # some vertically disjoint pairs
  # The NumPy wrappers are the same computation.
  np.testing.assert_allclose(boxes3d.bev_iou_matrix_np(a, b), np.asarray(bev), atol=1e-7)
  np.testing.assert_allclose(boxes3d.iou3d_matrix_np(a, b), np.asarray(iou3), atol=1e-7)
  assert boxes3d.iou3d_matrix_np(a, b).dtype == np.float64
  assert boxes3d.iou3d_matrix_np(a[:0], b).shape == (0, 23)
  assert boxes3d.bev_iou_matrix_np(a, np.zeros((0, 7))).shape == (17, 0)


@pytest.mark.slow
def test_iou3d_vertical_extent_is_above_the_bottom():
  # y is the bottom of the box (y down): a box at y = 1 with h = 1 spans [0, 1].
  a = _box(0, 0, 2, 2, 0.0, y=1.0, h=1.0)
  above = _box(0, 0, 2, 2, 0.0, y=0.0, h=1.0)  # spans [-1, 0]: touches, no overlap
  half = _box(0, 0, 2, 2, 0.0, y=0.5, h=1.0)  # spans [-0.5, 0.5]
  m = np.asarray(boxes3d.iou3d_matrix_np(a[None], np.stack([above, half])))
  np.testing.assert_allclose(m[0], [0.0, 0.5 / 1.5], atol=1e-6)


GENERIC = [
    (_box(0.0, 0.0, 2.0, 4.0, 0.3), _box(1.1, 0.6, 1.8, 3.5, -0.4)),
    (_box(0.0, 0.0, 2.0, 4.0, 0.3), _box(0.2, -0.1, 1.0, 1.5, 1.2)),  # b inside a
    (_box(5.0, 30.0, 1.7, 4.2, 1.4), _box(6.2, 31.0, 1.6, 3.9, 2.9)),
    (_box(0.0, 0.0, 2.0, 2.0, 0.1), _box(0.05, -0.03, 2.1, 1.9, 0.9)),  # many vertices
]


def _generic64():
  a = jnp.asarray(np.stack([p[0] for p in GENERIC]), jnp.float64)
  b = jnp.asarray(np.stack([p[1] for p in GENERIC]), jnp.float64)
  return a, b


@pytest.mark.slow
def test_check_grads_generic_all_modes():
  with jax.enable_x64(True):
    a, b = _generic64()
    assert np.all(jax.jit(jax.vmap(boxes3d.bev_intersection))(a, b) > 0)
    # 3D IoU and BEV IoU are ratios of these intersections (nothing trains on their gradients;
    # their gradients' finiteness at degenerate cases is checked below), so the finite-
    # difference check covers the two intersections themselves.
    for fn in (boxes3d.bev_intersection, boxes3d.bev_intersection_edges):
      check_grads(jax.jit(jax.vmap(fn)), (a, b), order=1, modes=("fwd", "rev"), eps=1e-6,
                  atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_check_grads_generic_second_order():
  with jax.enable_x64(True):
    a, b = _generic64()
    # reverse over reverse (the first-order test covers forward mode)
    check_grads(jax.jit(jax.vmap(boxes3d.bev_intersection)), (a, b), order=2,
                modes=("rev",), eps=1e-6, atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_gradient_direction():
  # Moving b towards a's centre increases the overlap; growing a partly-overlapping box too.
  a, b = _box(0.0, 0.0, 2.0, 4.0, 0.0), _box(3.0, 0.0, 2.0, 4.0, 0.2)
  ga, gb = jax.jit(jax.grad(boxes3d.bev_intersection, argnums=(0, 1)))(a.astype(np.float32),
                                                              b.astype(np.float32))
  assert gb[0] < 0 and ga[0] > 0
  assert gb[5] > 0  # longer b reaches further into a
  assert ga[1] == 0 and ga[3] == 0  # the BEV overlap ignores y and h


def _degenerate_batch():
  names = list(DEGENERATE)
  a = jnp.asarray(np.stack([DEGENERATE[n][0] for n in names]), jnp.float32)
  b = jnp.asarray(np.stack([DEGENERATE[n][1] for n in names]), jnp.float32)
  return names, a, b


def _check_finite(names, run, a, b):
  val, (ga, gb) = run(a, b)
  bad = ~(np.isfinite(val) & np.isfinite(ga).all(1) & np.isfinite(gb).all(1))
  assert not bad.any(), [n for n, x in zip(names, bad) if x]
  return np.asarray(val)


@pytest.mark.slow
@both
def test_finite_values_and_gradients_at_degenerate_cases(method):
  """Jitted, as the tracker and the loss call it: values and gradients finite."""
  names, a, b = _degenerate_batch()
  inter_fn = INTERSECTIONS[method]
  with jax.debug_nans(True):
    inter = _check_finite(names, jax.jit(jax.vmap(jax.value_and_grad(
        inter_fn, argnums=(0, 1)))), a, b)
    iou = _check_finite(names, jax.jit(jax.vmap(jax.value_and_grad(
        lambda x, y: boxes3d.iou3d(x, y, intersection=inter_fn), argnums=(0, 1)))), a, b)
    assert inter.min() >= 0 and iou.min() >= 0 and iou.max() <= 1
    # BEV IoU of all pairs (the degenerate cases on the diagonal), values and gradients.
    val, grads = jax.jit(jax.value_and_grad(
        lambda x, y: jnp.sum(boxes3d.bev_iou_matrix(x, y)), argnums=(0, 1)))(a, b)
    assert np.isfinite(val) and all(np.isfinite(g).all() for g in grads)


@pytest.mark.slow
@both
def test_no_nan_in_any_primitive_at_degenerate_cases(method):
  """Eager under debug_nans: every primitive's output is checked, so a NaN even in a
  jnp.where branch that is not selected fails (it would poison gradients elsewhere)."""
  names, a, b = _degenerate_batch()
  fn = lambda x, y: boxes3d.iou3d(x, y, intersection=INTERSECTIONS[method])  # noqa: E731
  with jax.debug_nans(True):
    _check_finite(names, jax.vmap(jax.value_and_grad(fn, argnums=(0, 1))), a, b)


@pytest.mark.slow
def test_broadcasting_matches_vmap():
  rng = np.random.default_rng(3)
  a = _random_boxes(rng, 5).astype(np.float32)
  b = _random_boxes(rng, 3).astype(np.float32)
  mat = np.asarray(jax.jit(boxes3d.bev_intersection_matrix)(a, b))
  vm = jax.jit(jax.vmap(jax.vmap(boxes3d.bev_intersection, (None, 0)), (0, None)))(a, b)
  assert mat.shape == (5, 3) and mat.dtype == np.float32
  np.testing.assert_allclose(mat, vm, atol=1e-5)
  assert np.sum(mat > 0) >= 3
  assert boxes3d.bev_corners(np.stack([a, a])).shape == (2, 5, 4, 2)
  assert jax.jit(boxes3d.bev_intersection)(a[0], b[0]).shape == ()


def test_project_to_image_pinhole():
  f, cx, cy = 700.0, 600.0, 180.0
  P2 = np.array([[f, 0, cx, 0], [0, f, cy, 0], [0, 0, 1, 0]])
  box = _box(1.0, 10.0, 2.0, 4.0, 0.0, y=1.5, h=1.5)  # x in [-1, 3], z in [9, 11], y in [0, 1.5]
  got = boxes3d.project_to_image(box[None], P2)[0]
  want = [cx + f * -1 / 9, cy + f * 0 / 9, cx + f * 3 / 9, cy + f * 1.5 / 9]
  np.testing.assert_allclose(got, want, rtol=1e-9)
  np.testing.assert_allclose(boxes3d.project_to_image(box[None], P2, xp=jnp)[0], want,
                             rtol=1e-5)
  # A box reaching behind the camera stays finite.
  assert np.all(np.isfinite(boxes3d.project_to_image(_box(0, 0.5, 2, 4, 0.0)[None], P2)))


def test_project_to_image_matches_kitti_labels(data):
  """Projected gt 3D boxes agree with the annotated 2D boxes of untruncated objects."""
  from mot_jax.data import kitti
  root = data / "KITTI" / "tracking" / "training"
  labels = kitti.read_labels(root / "label_02" / "0001.txt")
  calib = kitti.read_calib(root / "calib" / "0001.txt")
  keep = (labels.type == "Car") & (labels.truncated == 0) & (labels.occluded == 0)
  boxes = np.concatenate([labels.loc, labels.dims, labels.rot_y[:, None]], axis=1)[keep]
  proj = boxes3d.project_to_image(boxes, calib.P[2])
  gt = labels.box2d[keep]
  lo, hi = np.maximum(proj[:, :2], gt[:, :2]), np.minimum(proj[:, 2:], gt[:, 2:])
  inter = np.prod(np.clip(hi - lo, 0, None), axis=1)
  union = np.prod(proj[:, 2:] - proj[:, :2], 1) + np.prod(gt[:, 2:] - gt[:, :2], 1) - inter
  iou = inter / union
  assert len(iou) > 50
  assert np.median(iou) > 0.8, np.median(iou)


# ------------------------------------------------------------------ GIoU (AB3DMOT's giou_3d)
def _oracle_hull(a, b):
  return MultiPoint(np.vstack([_oracle_corners(a), _oracle_corners(b)])).convex_hull.area


def _oracle_giou3d(a, b):
  """AB3DMOT's dist_metrics.iou(..., 'giou_3d'): I/U - (C - U)/C, C = BEV hull x height span."""
  inter = _oracle_inter(a, b) * _vertical_overlap_oracle(a, b)
  union = a[3] * a[4] * a[5] + b[3] * b[4] * b[5] - inter
  span = max(a[1], b[1]) - min(a[1] - a[3], b[1] - b[3])
  hull = _oracle_hull(a, b) * span
  return inter / union - (hull - union) / hull


_pair_hull = jax.jit(jax.vmap(boxes3d.bev_hull_area))


def _check_hull_against_oracle(a, b):
  a, b = _f32(a), _f32(b)
  ours = np.asarray(_pair_hull(a.astype(np.float32), b.astype(np.float32)), np.float64)
  ref = np.array([_oracle_hull(x, y) for x, y in zip(a, b)])
  err = np.abs(ours - ref)
  bad = err > REL_TOL * np.maximum(ref, a[:, 4] * a[:, 5])
  assert not bad.any(), (f"{bad.sum()} pairs off, worst {err.max()} at {a[np.argmax(err)]}, "
                         f"{b[np.argmax(err)]}: {ours[np.argmax(err)]} vs {ref[np.argmax(err)]}")
  return ours


def test_hull_area_random_pairs_match_shapely():
  rng = np.random.default_rng(11)
  near_a, near_b = _random_boxes(rng, 1500), _random_boxes(rng, 1500)
  far_a = _random_boxes(rng, 1500, far=True)
  far_b = _random_boxes(rng, 1500, far=True)  # tens of metres apart: long thin hulls
  ours = _check_hull_against_oracle(np.concatenate([near_a, far_a]),
                                    np.concatenate([near_b, far_b]))
  union = np.array([Polygon(_oracle_corners(x)).union(Polygon(_oracle_corners(y))).area
                    for x, y in zip(_f32(near_a), _f32(near_b))])
  assert np.all(ours[:1500] >= union * (1 - 1e-5))  # the hull holds both boxes


def test_hull_area_degenerate_cases_match_shapely():
  names = list(DEGENERATE)
  a = np.stack([DEGENERATE[n][0] for n in names])
  b = np.stack([DEGENERATE[n][1] for n in names])
  got = dict(zip(names, _check_hull_against_oracle(a, b)))
  assert abs(got["identical rotated"] - 8.0) < 8e-4  # identical corners: the box itself
  assert abs(got["touching edge (length)"] - 16.0) < 2e-3  # a 2 x 8 rectangle
  assert abs(got["octagon"] - 8 * (np.sqrt(2) - 1)) > 1.0  # the hull, not the intersection
  assert got["both zero size, same point"] == 0.0
  assert got["zero size, identical segment"] == 0.0


def test_hull_area_of_a_box_and_its_half_turn_is_the_box():
  """The same rectangle with ry + pi (added in float32): at KITTI distances its corners agree
  with the box's only to rounding (a few um apart), which the gift-wrapping hull of before
  walked wrongly in 7 of these 2000 pairs (areas up to 1.5x)."""
  rng = np.random.default_rng(13)
  a = _random_boxes(rng, 2000, far=True).astype(np.float32)
  b = a.copy()
  b[:, 6] += np.float32(np.pi)
  ours = _check_hull_against_oracle(a, b)
  np.testing.assert_allclose(ours, _f32(a[:, 4]) * _f32(a[:, 5]), rtol=1e-4)


@pytest.mark.slow
def test_giou3d_hand_values():
  # Unit cubes with a 1 m gap along x: I = 0, U = 2, C = 3 x 1 x 1, GIoU = -(3 - 2) / 3.
  a = _box(0.0, 0.0, 1.0, 1.0, 0.0, y=0.0, h=1.0)
  b = _box(2.0, 0.0, 1.0, 1.0, 0.0, y=0.0, h=1.0)
  assert float(boxes3d.giou3d(a.astype(np.float32), b.astype(np.float32))) == pytest.approx(
      -1 / 3, abs=1e-6)
  # Same BEV box, one on top of the other: I = 0, U = 2, C = 1 x 1 x 2: GIoU = 0.
  c = _box(0.0, 0.0, 1.0, 1.0, 0.0, y=-1.0, h=1.0)
  assert float(boxes3d.giou3d(a.astype(np.float32), c.astype(np.float32))) == pytest.approx(
      0.0, abs=1e-6)
  # Far apart: close to -1. Identical: 1.
  d = _box(60.0, 0.0, 1.0, 1.0, 0.0, y=0.0, h=1.0)
  assert float(boxes3d.giou3d(a.astype(np.float32), d.astype(np.float32))) < -0.9
  assert float(boxes3d.giou3d(a.astype(np.float32), a.astype(np.float32))) == pytest.approx(
      1.0, abs=1e-6)


@pytest.mark.slow
def test_giou3d_matrix_matches_oracle():
  rng = np.random.default_rng(12)
  a = _f32(_random_boxes(rng, 17, spread=4.0))
  b = _f32(_random_boxes(rng, 23, spread=4.0))
  b[:5] = a[:5]  # identical pairs: GIoU 1
  ref = np.array([[_oracle_giou3d(x, y) for y in b] for x in a])
  got = np.asarray(jax.jit(boxes3d.giou3d_matrix)(a.astype(np.float32), b.astype(np.float32)))
  assert got.shape == (17, 23) and got.dtype == np.float32
  np.testing.assert_allclose(got, ref, atol=1e-4)
  np.testing.assert_allclose(np.diag(got)[:5], 1.0, atol=1e-5)
  assert np.sum(ref < 0) > 50 and np.sum(ref > 0) > 5  # disjoint and overlapping pairs
  iou = np.asarray(boxes3d.iou3d_matrix(a.astype(np.float32), b.astype(np.float32)))
  assert np.all(got <= iou + 1e-6) and np.all(got >= -1.0)  # GIoU <= IoU, in [-1, 1]
  np.testing.assert_allclose(boxes3d.giou3d_matrix_np(a, b), got, atol=1e-7)
  assert boxes3d.giou3d_matrix_np(a[:0], b).shape == (0, 23)
  # Association's GIoU (the clipped-edge intersection) on the same pairs.
  fast = jax.jit(lambda x, y: boxes3d.FAST["giou3d"](x[:, None], y[None]))
  np.testing.assert_allclose(np.asarray(fast(a.astype(np.float32), b.astype(np.float32))), ref,
                             atol=1e-4)


@pytest.mark.slow
def test_giou3d_degenerate_cases_finite_and_match_oracle():
  names, a, b = _degenerate_batch()
  with jax.debug_nans(True):
    val = _check_finite(names, jax.jit(jax.vmap(jax.value_and_grad(
        boxes3d.giou3d, argnums=(0, 1)))), a, b)
  got = dict(zip(names, val))
  an, bn = np.asarray(a, np.float64), np.asarray(b, np.float64)
  for i, n in enumerate(names):
    x, y = an[i], bn[i]
    if x[4] * x[5] > 0 and y[4] * y[5] > 0:  # the oracle divides by the union
      assert abs(got[n] - _oracle_giou3d(x, y)) < 1e-4, n
  assert got["identical rotated"] == pytest.approx(1.0, abs=1e-5)
  assert got["touching edge (length)"] == pytest.approx(0.0, abs=1e-5)  # hull = union
  assert got["disjoint far"] < -0.5
  assert got["both zero size, same point"] == 0.0  # no volume at all: 0, not NaN


# ------------------------------------------------------------------ pre-gated matrices
# The association's overlaps are computed only for the pairs a conservative test keeps
# (boxes3d.pregated_matrix). On those pairs the values are the full matrix's up to float32
# rounding: XLA's vectorised loops round by lane position, so the full matrix itself moves by an
# ulp when only its shape changes (checked below); PREGATE_ATOL is 4 ulps at 1.
PREGATE_ATOL = 4.8e-7


def _pair_sweep(rng, n, spread=4.0):
  """[n, 7] boxes a and b: b at a random direction and distance 0..8 m from a (touching and
  near-threshold pairs among them), KITTI-scale positions, some flat (no vertical overlap)."""
  a = _random_boxes(rng, n, spread=spread, far=True)
  b = _random_boxes(rng, n, spread=spread)
  ang, dist = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.0, 8.0, n)
  b[:, 0] = a[:, 0] + dist * np.cos(ang)
  b[:, 2] = a[:, 2] + dist * np.sin(ang)
  b[::7, 1] = a[::7, 1] - a[::7, 3] - 0.1  # above a: no vertical overlap
  return a.astype(np.float32), b.astype(np.float32)


def test_pregate_overlap_bound_holds_on_pairs_near_contact():
  rng = np.random.default_rng(21)
  a, b = _pair_sweep(rng, 4000)
  inter, apart, iou, over = map(np.asarray, jax.jit(lambda x, y: (
      boxes3d.bev_intersection(x, y), boxes3d.bev_apart(x, y), boxes3d.iou3d(x, y),
      jax.vmap(lambda p, q: boxes3d.overlap_candidates(p[None], q[None])[0, 0])(x, y)))(a, b))
  assert 500 < apart.sum() < 3500 and (~apart & (inter == 0)).any()
  # Circles apart: the clipper keeps no vertex, the intersection is exactly 0 (not a sliver).
  assert np.all(inter[apart] == 0.0)
  # Every pair with a non-zero 3D IoU is a candidate; every other one has IoU exactly 0.
  assert np.all(over[iou > 0]) and np.all(iou[~over] == 0.0) and (~over).sum() > 1000


@pytest.mark.slow
def test_pregate_giou_bound_holds_on_pairs_near_contact():
  rng = np.random.default_rng(21)
  a, b = _pair_sweep(rng, 4000)
  gates = (1.2, 1.4, 1.6, 1.9)
  hull, apart, giou, lower, *cands = map(np.asarray, jax.jit(lambda x, y: (
      boxes3d.bev_hull_area(x, y), boxes3d.bev_apart(x, y), boxes3d.giou3d(x, y),
      boxes3d.hull_area_lower_bound(x, y, boxes3d.bev_apart(x, y)),
      *(jax.vmap(lambda p, q, g=g: boxes3d.giou_candidates(p[None], q[None], g)[0, 0])(x, y)
        for g in gates)))(a, b))
  assert np.all(lower <= hull * (1 - 1e-5)) and np.median(lower / hull) > 0.6
  # Every pair within each GIoU gate is a candidate, near-threshold pairs included.
  for gate, cand in zip(gates, cands):
    assert np.sum(np.abs((1 - giou) - gate) < 0.05) > 20, gate  # such pairs are in the sweep
    assert np.all(cand[1 - giou < gate]), gate
    if gate <= 1.6:  # the configs' gates; 1.9 admits nearly every pair within 8 m
      assert (~cand).sum() > 300, gate  # and the test rejects many pairs


def _kitti_like(rng, t, d, spread=8.0):
  """Tracks t and detections d in one street: each detection near a track, some far."""
  a = _random_boxes(rng, t, spread=spread, far=False)
  b = a[rng.integers(0, t, d)] + rng.normal(0, 0.4, (d, 7)) * [1, 0.1, 1, 0.1, 0.1, 0.2, 0.3]
  b[:, 4:6] = np.abs(b[:, 4:6]) + 0.1
  return a.astype(np.float32), b.astype(np.float32)


@pytest.mark.parametrize("name", ["iou3d", pytest.param("giou3d", marks=pytest.mark.slow)])
def test_pregated_matrix_equals_full_matrix_in_every_branch(name):
  rng = np.random.default_rng(22)
  t, d, budget = 8, 8, 6
  a, b = _kitti_like(rng, t, d)
  if name == "iou3d":
    pair, cand_fn, fill, gate = boxes3d.iou3d, boxes3d.overlap_candidates, 0.0, 0.99
  else:
    pair, fill, gate = boxes3d.giou3d, -1.0, 1.6
    cand_fn = lambda x, y: boxes3d.giou_candidates(x, y, gate)  # noqa: E731
  full, cand = map(np.asarray, jax.jit(lambda x, y: (pair(x[:, None], y[None]),
                                                     cand_fn(x, y)))(a, b))
  assert np.all(cand[1 - full < gate])
  run = jax.jit(lambda x, y, c: boxes3d.pregated_matrix(pair, x, y, c, fill, budget))
  idx = np.flatnonzero(cand)
  assert len(idx) > budget  # the full branch below
  for k in (0, 1, budget, len(idx)):  # none, sparse, sparse (full budget), full
    c = np.zeros(t * d, bool)
    c[idx[:k]] = True
    c = c.reshape(t, d)
    got = np.asarray(run(a, b, c))
    np.testing.assert_allclose(got[c], full[c], rtol=0, atol=PREGATE_ATOL)
    assert np.all(got[~c] == fill)
  if name == "iou3d":  # outside the candidates the full matrix IS the fill
    np.testing.assert_array_equal(full[~cand], 0.0)
  if name == "iou3d":
    return
  # The rounding allowance is what the full matrix moves by between shapes alone.
  a32, b32 = np.concatenate([a] * 4), np.concatenate([b] * 4)
  full32 = np.asarray(jax.jit(lambda x, y: pair(x[:, None], y[None]))(a32, b32))
  np.testing.assert_allclose(full32[:t, :d], full, rtol=0, atol=PREGATE_ATOL)


def _giou_inputs(t=6, d=5, seed=23):
  from mot_jax.contracts import PairInputs
  from mot_jax.tracking.types import Detections
  a, b = _kitti_like(np.random.default_rng(seed), t, d)
  valid = np.arange(d) < d - 1  # the last row is padding
  dets = Detections(b, np.ones(d, np.float32), np.zeros(d, np.int32), valid, valid)
  return a, b, valid, PairInputs(a, None, None, None, None, dets, None, None)


def _giou_term(stages, gate=1.6):
  from mot_jax import registry
  from mot_jax.costs import overlaps3d
  ctx = registry.BuildContext(settings={}, tracker=None, stages=stages)
  return registry.get("cost", "giou3d").build(overlaps3d.settings_of("giou3d", gate=gate), ctx)



def _stages():
  from mot_jax.tracking.stages import Stage
  gated = (Stage("main", cost="giou3d", gates=("giou3d",)),)
  mixed = gated + (Stage("other", cost="0.5*giou3d+0.5*centre3d", gates=("centre3d",)),)
  return gated, mixed


def test_cost_terms_pregate_only_where_every_reader_gates():
  from mot_jax.costs import overlaps3d
  from mot_jax.tracking.stages import Stage
  gated, mixed = _stages()
  assert overlaps3d.gated_wherever_read("giou3d", gated)
  assert not overlaps3d.gated_wherever_read("giou3d", mixed)  # a cost read without its gate
  assert not overlaps3d.gated_wherever_read("giou3d", ())  # built outside a config
  assert overlaps3d.gated_wherever_read("giou3d", (Stage("c", cost="centre3d",
                                                          gates=("centre3d", "giou3d")),))
  *_, inputs = _giou_inputs()
  for stages, pregated in ((gated, True), (mixed, False), ((), False)):
    jaxpr = str(jax.make_jaxpr(lambda i, t=_giou_term(stages): t.fn(None, i))(inputs))
    assert ("cond" in jaxpr) == pregated, stages  # the pre-gate's switch, or the full matrix


@pytest.mark.slow
def test_pregated_cost_term_keeps_the_gates_decisions():
  a, b, valid, inputs = _giou_inputs()
  full = 1 - np.asarray(jax.jit(boxes3d.giou3d_matrix)(a, b))
  got = np.asarray(jax.jit(lambda i, t=_giou_term(_stages()[0]): t.fn(None, i))(inputs))
  ok = valid[None] & (full < 1.6)
  assert ok.sum() >= 3
  np.testing.assert_array_equal(got[:, valid] < 1.6, ok[:, valid])
  np.testing.assert_allclose(got[ok], full[ok], rtol=0, atol=PREGATE_ATOL)
