"""The Siamese appearance parts: xcorr, eq. 4, eq. 6, embedding independence, crops, weights."""

from __future__ import annotations

import dataclasses
import math

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import boxes as box_ops
from mot_jax import crops
from mot_jax.appearance import siamese

TINY = siamese.SiameseConfig(crop_size=16, channels=(4, 6), strides=(2, 2), xcorr_radius=1)


def numpy_xcorr(a, b, r):
  """Direct correlation: f[u, v] = sum a[x, y] b[x + u, y + v] / (|a| |b| (2r+1)^2)."""
  h, w, _ = a.shape
  out = np.zeros((2 * r + 1, 2 * r + 1))
  for u in range(-r, r + 1):
    for v in range(-r, r + 1):
      s = 0.0
      for x in range(h):
        for y in range(w):
          if 0 <= x + u < h and 0 <= y + v < w:
            s += float(np.dot(a[x, y], b[x + u, y + v]))
      out[u + r, v + r] = s
  return out / (np.linalg.norm(a) * np.linalg.norm(b) * (2 * r + 1) ** 2)


@pytest.mark.parametrize("r", [0, 1, 2])
def test_xcorr_matches_direct_numpy_correlation(r):
  rng = np.random.default_rng(r)
  a = rng.normal(size=(5, 4, 3)).astype(np.float32)
  b = rng.normal(size=(5, 4, 3)).astype(np.float32)
  got = np.asarray(siamese.xcorr(jnp.asarray(a), jnp.asarray(b), r))
  np.testing.assert_allclose(got, numpy_xcorr(a, b, r), rtol=1e-5, atol=1e-6)
  jitted = jax.jit(siamese.xcorr, static_argnums=2)(a, b, r)
  np.testing.assert_allclose(np.asarray(jitted), got, rtol=1e-5, atol=1e-6)


def test_xcorr_normalisation_is_scale_free_and_cosine_at_radius_zero():
  rng = np.random.default_rng(0)
  a = rng.normal(size=(4, 4, 8)).astype(np.float32)
  b = rng.normal(size=(4, 4, 8)).astype(np.float32)
  f = siamese.xcorr(a, b, 1)
  np.testing.assert_allclose(siamese.xcorr(3.0 * a, 0.1 * b, 1), f, rtol=1e-5, atol=1e-6)
  cos = np.dot(a.ravel(), b.ravel()) / (np.linalg.norm(a) * np.linalg.norm(b))
  np.testing.assert_allclose(float(jnp.sum(siamese.xcorr(a, b, 0))), cos, rtol=1e-5)
  assert float(jnp.sum(siamese.xcorr(a, a, 0))) == pytest.approx(1.0, abs=1e-6)
  # The mean over displacements of cosine-like terms stays in [-1, 1].
  assert -1.0 <= float(jnp.sum(f)) <= 1.0


def test_pairwise_cost_is_eq4_with_hand_values():
  cfg = dataclasses.replace(TINY, xcorr_radius=0, amplitude=2.0, rate=3.0, max_cost=1.0)
  e0 = np.zeros((4, 4, 6), np.float32)
  e0[0, 0, 0] = 1.0
  e1 = np.zeros((4, 4, 6), np.float32)
  e1[1, 2, 3] = 1.0
  tracks = np.stack([e0, e1])
  dets = np.stack([e0, -e0, e1, (e0 + e1) / 2])
  got = np.asarray(siamese.pairwise_cost(cfg, tracks, dets))
  # sum f: identical 1, opposite -1, orthogonal 0, half-way 1/sqrt(2).
  s = np.array([[1, -1, 0, 2 ** -0.5], [0, 0, 1, 2 ** -0.5]])
  np.testing.assert_allclose(got, 2.0 * np.exp(-3.0 * s), rtol=1e-5)
  assert got.shape == (2, 4)
  assert siamese.similarity_threshold(cfg) == pytest.approx(math.log(2.0) / 3.0)


def test_pairwise_cost_equals_xcorr_of_each_pair():
  rng = np.random.default_rng(1)
  t = rng.normal(size=(3, 4, 4, 6)).astype(np.float32)
  d = rng.normal(size=(5, 4, 4, 6)).astype(np.float32)
  got = np.asarray(jax.jit(siamese.pairwise_cost, static_argnums=0)(TINY, t, d))
  want = np.array([[TINY.amplitude * np.exp(-TINY.rate * numpy_xcorr(a, b, 1).sum())
                    for b in d] for a in t])
  np.testing.assert_allclose(got, want, rtol=1e-4)


def test_update_template_is_eq6_with_hand_values():
  track = np.full((2, 2, 3), 2.0, np.float32)
  det = np.full((2, 2, 3), -2.0, np.float32)
  np.testing.assert_allclose(siamese.update_template(track, det, 0.25, "occlusion"),
                             np.full((2, 2, 3), 0.25 * 2 - 0.75 * 2), rtol=1e-6)
  np.testing.assert_allclose(siamese.update_template(track, det, 0.25, "replace"), det)
  np.testing.assert_allclose(siamese.update_template(track, det, 0.25, "fixed", 0.9),
                             np.full((2, 2, 3), 0.9 * 2 - 0.1 * 2), rtol=1e-6)
  with pytest.raises(ValueError, match="mode"):
    siamese.update_template(track, det, 0.0, "bogus")


def test_update_with_gamma_from_constructed_overlaps():
  # Detection 0 is the one updated; its occluded fraction (eq. 6's gamma) by the others.
  # cxcywh: a 10x20 box at the origin.
  box = np.array([0.0, 0.0, 10.0, 20.0])
  cases = {
      "fully visible": (np.array([[100.0, 0.0, 10.0, 20.0]]), 0.0),
      "half hidden": (np.array([[5.0, 0.0, 10.0, 20.0]]), 0.5),
      "fully hidden": (np.array([[0.0, 0.0, 30.0, 40.0]]), 1.0),
  }
  track = np.ones((2, 2, 1), np.float32)
  det = np.zeros((2, 2, 1), np.float32)
  for name, (others, want) in cases.items():
    b = jnp.asarray(np.concatenate([box[None], others]))
    gamma = box_ops.occluded_fraction(b, jnp.ones(len(b), bool))[0]
    assert float(gamma) == pytest.approx(want), name
    new = siamese.update_template(track, det, gamma, "occlusion")
    # Fully visible: the detection's template replaces the track's; fully hidden: kept.
    np.testing.assert_allclose(new, np.full((2, 2, 1), want), atol=1e-6, err_msg=name)


def test_embed_of_a_crop_ignores_the_rest_of_the_batch_and_padding():
  params = siamese.init_params(TINY, jax.random.key(0))
  rng = np.random.default_rng(0)
  batch = rng.integers(0, 256, (5, 16, 16, 3), dtype=np.uint8)
  alone = np.asarray(siamese.embed(params, TINY, batch[:1]))
  full = np.asarray(siamese.embed(params, TINY, batch))
  padded = np.concatenate([batch[:1], np.zeros((7, 16, 16, 3), np.uint8)])
  jitted = np.asarray(siamese.jitted_embed(TINY)(params, padded))
  other = np.concatenate([batch[:1], 255 - batch[1:]])
  mixed = np.asarray(siamese.embed(params, TINY, other))
  assert full.shape == (5,) + TINY.template_shape and full.dtype == np.float32
  for got in (full[:1], jitted[:1], mixed[:1]):
    np.testing.assert_allclose(got, alone, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(np.linalg.norm(full.reshape(5, -1), axis=1), 1.0, rtol=1e-5)
  with pytest.raises(ValueError, match="crop_size"):
    siamese.embed(params, TINY, np.zeros((1, 8, 8, 3), np.uint8))


def test_crop_and_resize_inside_box_is_the_resized_window():
  rng = np.random.default_rng(0)
  image = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
  out = crops.crop_and_resize(image, np.array([[10.0, 5.0, 20.0, 40.0], [0, 0, 80, 60]]), 16)
  assert out.shape == (2, 16, 16, 3) and out.dtype == np.uint8
  np.testing.assert_array_equal(out[0], cv2.resize(image[5:45, 10:30], (16, 16),
                                                   interpolation=cv2.INTER_AREA))
  np.testing.assert_array_equal(out[1], cv2.resize(image, (16, 16), interpolation=cv2.INTER_AREA))


def test_crop_and_resize_interpolation():
  """"linear" is cv2.resize's default (Deep SORT's); enlarging with "area" repeats pixels."""
  rng = np.random.default_rng(1)
  image = rng.integers(0, 256, (30, 30, 3), dtype=np.uint8)
  box = np.array([[3.0, 4.0, 8.0, 10.0]])
  lin = crops.crop_and_resize(image, box, (40, 32), interpolation="linear")[0]
  np.testing.assert_array_equal(lin, cv2.resize(image[4:14, 3:11], (32, 40)))
  area = crops.crop_and_resize(image, box, (40, 32))[0]
  assert len(np.unique(area.reshape(-1, 3), axis=0)) <= 8 * 10  # blocks of the 8 x 10 window
  assert len(np.unique(lin.reshape(-1, 3), axis=0)) > 8 * 10
  with pytest.raises(ValueError, match="interpolation"):
    crops.crop_and_resize(image, box, 8, interpolation="cubic")
  with pytest.raises(ValueError, match="crop_interpolation"):
    from mot_jax.appearance import mobilenet
    mobilenet.MobileNetConfig(interpolation="nearest")


def test_crop_and_resize_partly_outside_is_padded():
  image = np.zeros((20, 20, 3), np.uint8)
  image[:, :10] = 200  # left half bright
  box = np.array([[-10.0, 0.0, 20.0, 20.0]])  # left half outside the image
  edge = crops.crop_and_resize(image, box, 20, pad="edge")[0]
  const = crops.crop_and_resize(image, box, 20, pad="constant", fill=7)[0]
  # Edge padding repeats column 0 (bright); constant padding is the fill value.
  np.testing.assert_array_equal(edge, np.full((20, 20, 3), 200, np.uint8))
  np.testing.assert_array_equal(const[:, :10], np.full((20, 10, 3), 7, np.uint8))
  np.testing.assert_array_equal(const[:, 10:], np.full((20, 10, 3), 200, np.uint8))
  # Wholly outside: the fill value.
  far = crops.crop_and_resize(image, np.array([[100.0, 100.0, 5.0, 5.0]]), 8, fill=3)
  np.testing.assert_array_equal(far, np.full((1, 8, 8, 3), 3, np.uint8))


def test_crop_and_resize_margin_and_empty():
  image = np.arange(40 * 40 * 3, dtype=np.uint8).reshape(40, 40, 3)
  empty = crops.crop_and_resize(image, np.zeros((0, 4)), 12)
  assert empty.shape == (0, 12, 12, 3) and empty.dtype == np.uint8
  grown = crops.crop_and_resize(image, np.array([[10.0, 10.0, 16.0, 16.0]]), 24, margin=0.25)
  np.testing.assert_array_equal(grown[0], cv2.resize(image[6:30, 6:30], (24, 24),
                                                     interpolation=cv2.INTER_AREA))
  with pytest.raises(ValueError, match="uint8"):
    crops.crop_and_resize(image.astype(np.float32), np.zeros((1, 4)), 8)


def test_config_validation_names_the_key():
  with pytest.raises(ValueError, match="update_mode"):
    siamese.SiameseConfig(update_mode="average")
  with pytest.raises(ValueError, match="max_cost"):
    siamese.SiameseConfig(amplitude=1.0, rate=1.0, max_cost=10.0)
  with pytest.raises(ValueError, match="crop_size"):
    siamese.SiameseConfig(crop_size=60, strides=(2, 2, 2, 1))
  with pytest.raises(ValueError, match="fixed_gamma"):
    siamese.SiameseConfig(fixed_gamma=1.5)
  assert siamese.SiameseConfig().template_shape == (8, 8, 64)


def test_weights_round_trip(tmp_path):
  params = siamese.init_params(TINY, jax.random.key(3))
  siamese.save_weights(tmp_path / "w", params, TINY, {"trained_on": {"mot17": ["x"]}})
  got, cfg = siamese.load_weights(tmp_path / "w")
  assert cfg == TINY
  for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(got)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  other = dataclasses.replace(TINY, channels=(4, 8))
  (tmp_path / "w.json").write_text(
      (tmp_path / "w.json").read_text().replace('"channels": [\n      4,\n      6',
                                                '"channels": [\n      4,\n      8'))
  assert siamese.config_from_json(siamese.config_to_json(other)) == other
  with pytest.raises(ValueError, match="shape"):
    siamese.load_weights(tmp_path / "w")


@pytest.mark.slow
def test_default_weights_load_and_embed():
  params, cfg = siamese.load_default()
  s = cfg.crop_size
  t = siamese.jitted_embed(cfg)(params, np.zeros((3, s, s, 3), np.uint8))
  assert t.shape == (3,) + cfg.template_shape
  assert np.all(np.isfinite(np.asarray(t)))
  # The committed default never saw the two sequences the tracker is evaluated on.
  import json
  doc = json.loads(siamese.DEFAULT_WEIGHTS.with_suffix(".json").read_text())
  seen = json.dumps(doc["provenance"]["trained_on"])
  assert "PETS09" not in seen and "TUD-Campus" not in seen
