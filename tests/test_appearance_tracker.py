"""The Siamese appearance parts inside the tracker core (eq. 4-6 in the loop)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax.appearance import parts, siamese
from mot_jax.config import build_tracker, load_config
from mot_jax.contracts import Observation, PairInputs
from mot_jax.errors import ConfigError
from mot_jax.tracking.tracker import check_step_inputs
from occlusion_scene import scene as _scene


def _siamese_tracker(cfg, params, *overrides, gallery_size=1, coasting=False):
  """kalman_appearance's tracker on a Siamese term of these (untrained) weights."""
  ex = parts.template_extras(params, cfg, gallery_size, coasting_occlude=coasting)
  return build_tracker(load_config("kalman_appearance", list(overrides)),
                       costs={"siamese": parts.appearance_cost(cfg, extras=ex)})


def _pairs(extras, det_features):
  return PairInputs(pred=None, spread=None, motion=None, motion_params=None, extras=extras,
                    dets=None, det_features=det_features, ctx=None)


def test_fast_pairwise_similarity_equals_xcorr():
  cfg = siamese.SiameseConfig()
  k1, k2 = jax.random.split(jax.random.key(0))
  a = jax.random.normal(k1, (5,) + cfg.template_shape)
  b = jax.random.normal(k2, (7,) + cfg.template_shape).at[3].set(0.0)
  np.testing.assert_allclose(np.asarray(parts.pairwise_similarity(cfg, a, b)),
                             np.asarray(siamese.pairwise_similarity(cfg, a, b)), atol=1e-6)


def _ids(tracker, frames):
  rows = tracker.run(frames, (320, 240)).rows()
  before = rows[rows[:, 0] == 10]
  after = rows[rows[:, 0] == 40]
  red_after = after[np.argmax(after[:, 3]), 1] if len(after) else None  # the lower box
  return before[0, 1], red_after


@pytest.mark.slow
def test_siamese_gallery_costs_the_most_similar_entry_and_follows_eq6():
  """appearance.gallery_size K > 1 with the Siamese cost: eq. 4 of the most similar of a slot's
  valid entries; each matched frame writes eq. 6 of the newest entry."""
  cfg = siamese.SiameseConfig()
  ex = parts.template_extras(None, cfg, gallery_size=3)
  cost = parts.appearance_cost(cfg)
  keys = jax.random.split(jax.random.key(1), 4)
  t = [jax.random.normal(k, cfg.template_shape) for k in keys]
  obs = lambda f, occ=0.0: Observation(box=None, score=None, features=f,
                                      occlusion=jnp.float32(occ))
  s = ex.update(None, ex.init(None), obs(t[0]), jnp.bool_(False), jnp.bool_(True))
  s = ex.update(None, s, obs(t[1], 0.25), jnp.bool_(True), jnp.bool_(False))
  np.testing.assert_allclose(np.asarray(s["gallery"][1]), 0.25 * t[0] + 0.75 * t[1], atol=1e-6)
  np.testing.assert_array_equal(np.asarray(s["valid"]), [True, True, False])
  dets = jnp.stack([t[0], t[2], t[3]])
  got = np.asarray(cost.fn(None, _pairs(jax.tree.map(lambda x: x[None], s), dets)))[0]
  each = np.asarray(parts.appearance_cost(cfg).fn(None, _pairs(s["gallery"][:2], dets)))
  np.testing.assert_allclose(got, each.min(axis=0), rtol=1e-6)


@pytest.mark.slow
def test_reidentification_after_a_20_frame_occlusion():
  """Motion alone gives a's identity to the newcomer; the appearance cost keeps it on a."""
  frames = _scene()
  red_before, red_after = _ids(build_tracker(load_config("kalman")), frames)
  assert red_before != red_after  # the IoU tracker: a is a new track after the gap
  red_before, red_after = _ids(build_tracker(load_config("kalman_appearance")), frames)
  assert red_before == red_after


@pytest.mark.slow
def test_mahalanobis_gate_reacquires_beyond_the_iou_gate():
  """a comes back 45 px below its prediction after 20 hidden frames: outside eq. 5's IoU gate
  (IoU < 0.1), inside Deep SORT's Mahalanobis gate (the coasting covariance has grown), so only
  stages.cascade.gates=mahalanobis gives it its old identity back."""
  frames = _scene(offset=45, newcomer=False)
  before, after = _ids(build_tracker(load_config("kalman_appearance")), frames)
  assert before != after
  cfg = load_config("kalman_appearance", ["stages.cascade.gates=mahalanobis"])
  before, after = _ids(build_tracker(cfg), frames)
  assert before == after


@pytest.mark.parametrize("gallery_size", [1, 3])
@pytest.mark.slow
def test_no_recompilation_as_detection_counts_vary_within_a_bucket(gallery_size):
  cfg = siamese.SiameseConfig()
  params = siamese.init_params(cfg, jax.random.key(0))
  tr = _siamese_tracker(cfg, params, "tracker.min_det_bucket=8", gallery_size=gallery_size)
  rng = np.random.default_rng(1)
  img = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
  traces = []

  def frames(counts):
    for n in counts:
      xy = rng.uniform(0, 250, (n, 2))
      yield np.column_stack([xy, np.full((n, 2), 30.0)]), np.full(n, 0.9), None, img

  tr.run(frames([5, 6, 7, 8, 5]), (320, 240))
  traces.append((tr.compile_count, tr.embed_compile_count))
  tr.run(frames([8, 7, 6, 5, 6, 7]), (320, 240))
  traces.append((tr.compile_count, tr.embed_compile_count))
  # (the feature stage is shared: 0 when an earlier tracker compiled its bucket of 8)
  assert traces[0] == traces[1] and traces[0][0] == 1 and traces[0][1] <= 1


@pytest.mark.slow
def test_template_update_modes_in_the_loop():
  """Eq. 6 through the tracker: 'replace' makes the template the last detection's."""
  cfg = dataclasses.replace(siamese.SiameseConfig(), update_mode="replace")
  params = siamese.init_params(cfg, jax.random.key(0))
  tr = _siamese_tracker(cfg, params, "tracker.n_init=1")
  ex = tr.extras["siamese"]
  frames = _scene(reappear=False, n_frames=3)
  state = tr.init(image_size=(320, 240))
  for b, s, _, img in frames:
    state, _ = tr.step(state, b, s, image=img)
  # The update of frame 3 is applied at the next step: run one empty frame.
  state, _ = tr.step(state, np.zeros((0, 4)), np.zeros(0), image=frames[-1][3])
  crops = ex.prepare(frames[-1][3], frames[-1][0])
  want = np.asarray(siamese.embed(params, cfg, crops))
  templates = np.asarray(state.slots.extras["siamese"])[np.flatnonzero(state.table.alive)]
  np.testing.assert_allclose(templates, want, atol=1e-5)


@pytest.mark.parametrize("coasting_occlude", [False, True])
@pytest.mark.slow
def test_eq6_gamma_counts_coasting_tracks_as_occluders(coasting_occlude):
  """Two tracks; in frame 4 only one detection, wider, covering part of the other track's
  predicted box (the detector merged them). With siamese.occluders=detections+coasting the
  matched track's template becomes gamma * old + (1 - gamma) * new with gamma = IOA(detection,
  the coasting track's prediction); with the detections alone, gamma = 0 (no other detection)."""
  from mot_jax import boxes as bx
  cfg = dataclasses.replace(siamese.SiameseConfig(), max_cost=54.0)  # accepts all but sum f ~ -1
  params = siamese.init_params(cfg, jax.random.key(0))
  tr = _siamese_tracker(cfg, params, "tracker.n_init=1", coasting=coasting_occlude)
  ex = tr.extras["siamese"]
  img = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
  a, b = [20.0, 20.0, 30.0, 60.0], [58.0, 20.0, 30.0, 60.0]
  merged = np.array([[20.0, 20.0, 48.0, 60.0]])
  state = tr.init(image_size=(320, 240))
  for _ in range(3):
    state, _ = tr.step(state, np.array([a, b]), np.full(2, 0.9), image=img)
  state, _ = tr.step(state, merged, np.full(1, 0.9), image=img)
  alive = np.flatnonzero(state.table.alive)
  di = state.pending.det_index[alive]
  (sa,), (sb,) = alive[di == 0], alive[di < 0]  # a's slot took the merged box, b's coasts
  assert bool(state.pending.coasting[sb]) == coasting_occlude and not state.pending.coasting[sa]
  old = np.asarray(state.slots.extras["siamese"][sa])  # a's template after frame 3's update
  pred_b = np.asarray(state.slots.pred[sb])  # b's prediction into frame 4 (cx, cy, w, h)
  state, _ = tr.step(state, np.zeros((0, 4)), np.zeros(0), image=img)  # applies frame 4
  new = np.asarray(siamese.embed(params, cfg, ex.prepare(img, merged)))[0]
  gamma = 0.0
  if coasting_occlude:
    det = np.asarray(bx.xywh_to_cxcywh(jnp.asarray(merged)))
    gamma = float(bx.ioa_matrix(det, pred_b[None], np)[0, 0])
    assert 0.2 < gamma < 0.3  # about 10 of the box's 48 px width
  np.testing.assert_allclose(np.asarray(state.slots.extras["siamese"][sa]),
                             gamma * old + (1.0 - gamma) * new, atol=1e-5)


def test_occluders_setting_is_checked():
  with pytest.raises(ConfigError, match="siamese.occluders must be one of"):
    load_config("kalman_appearance", ["siamese.occluders=tracks"])
  tr = build_tracker(load_config("kalman_appearance",
                                 ["siamese.occluders=detections+coasting"]))
  assert tr.extras["siamese"].coasting_occlude
  assert not build_tracker(load_config(
      "kalman_appearance", ["siamese.occluders=detections"])).extras["siamese"].coasting_occlude
  # Eq. 6's occluders are read only where gamma is the occluded fraction.
  with pytest.raises(ConfigError, match="siamese.occluders is only read with siamese.update_mode"):
    load_config("kalman_appearance", ["siamese.update_mode=replace",
                                      "siamese.occluders=detections"])


def test_trackers_with_the_same_embedding_share_one_compiled_feature_stage():
  """A rebuilt tracker (a sweep's next entry, other weights) does not trace its network again;
  another network config does, and each tracker still embeds with its own weights."""
  cfg = siamese.SiameseConfig(crop_size=24, channels=(3, 5), strides=(2, 1))  # this test's own
  rng = np.random.default_rng(3)
  img = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
  boxes = np.column_stack([rng.uniform(0, 100, (3, 2)), np.full((3, 2), 20.0)])
  feats, counts = [], []
  for net, seed in ((cfg, 0), (cfg, 1), (dataclasses.replace(cfg, crop_size=32), 0)):
    tr = _siamese_tracker(net, siamese.init_params(net, jax.random.key(seed)))
    state = tr.init((160, 120))
    tr.step(state, boxes, np.full(3, 0.9), None, img)
    counts.append(tr.embed_compile_count)
    dets = tr._detections(*check_step_inputs(tr.geometry, boxes, np.full(3, 0.9), None), 32)[1]
    feats.append(np.asarray(tr._features(dets, img, 32, (160, 120))["siamese"]))
  assert counts == [1, 0, 1]
  assert not np.allclose(feats[0], feats[1])  # the second tracker's own weights


def test_an_unhashable_embedding_gets_a_feature_stage_of_its_own():
  from mot_jax.contracts import Embedding
  from mot_jax.tracking import tracker as tracker_module
  emb = Embedding(lambda p, config, x: x * config["scale"], {"scale": 2.0})  # a dict: unhashable
  fn, traces = tracker_module._feature_stage(emb)
  out = fn(None, np.ones((2, 3), np.float32), 4)
  assert out.shape == (4, 3) and float(out[0, 0]) == 2.0 and traces[0] == 1
