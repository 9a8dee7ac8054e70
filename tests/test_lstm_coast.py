"""The LSTM's coasting fallback (LSTMConfig.coast_mode / coast_after, issue 10): off by default
(same state pytree, same numbers), constant velocity or a frozen box after coast_after missed
frames, a Kalman filter's prediction ("kalman"), reset on a match; and resuming a workdir written before the keys existed."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import config_utils
from mot_jax.motion import kalman, lstm
from mot_jax.motion.lstm import COAST_MODES
from mot_jax.training import train_motion

CFG = lstm.LSTMConfig(hidden_size=16, head_hidden=8, anchors=(-1.0, 0.0, 1.0),
                      target_scale=100.0, features=("delta", "conf", "missed", "size",
                                                    "position"))
IMAGE = jnp.asarray([640.0, 480.0], jnp.float32)
BOX = jnp.asarray([320.0, 240.0, 40.0, 100.0], jnp.float32)


@pytest.fixture(scope="module")
def params():
  return lstm.init_params(CFG, jax.random.key(3))


def _run(config, params, n_obs=6, n_miss=7, v=(4.0, -2.0, 0.3, 0.6)):
  """Observes n_obs boxes moving at v, then coasts n_miss frames; the coasted boxes [n_miss, 4]
  and the final state (the last observed box is BOX + (n_obs - 1) v)."""
  w = lstm.pack_params(config, params)
  ms = lstm.init(config, w, BOX, jnp.float32(0.9), IMAGE)
  for t in range(1, n_obs):
    ms = lstm.update(config, w, ms, BOX + t * jnp.asarray(v), jnp.float32(0.9), True, IMAGE)
  boxes = []
  for _ in range(n_miss):
    ms = lstm.update(config, w, ms, jnp.zeros(4), jnp.float32(0.0), False, IMAGE)
    boxes.append(np.asarray(ms.last_box))
  return np.stack(boxes), ms


def test_default_keeps_the_state_pytree_and_the_numbers(params):
  assert CFG.coast_mode == "model" and lstm.LSTMConfig().coast_mode == "model"
  w = lstm.pack_params(CFG, params)
  ms = lstm.init(CFG, w, BOX, jnp.float32(0.9), IMAGE)
  assert ms.misses is None and ms.hold is None
  assert len(jax.tree.leaves(ms)) == 5  # carry (c, h), last_box, logits, reg
  # The default coasts on the LSTM's own prediction every frame: last box + decoded point.
  boxes, _ = _run(CFG, params)
  w_ms = lstm.init(CFG, w, BOX, jnp.float32(0.9), IMAGE)
  v = jnp.asarray((4.0, -2.0, 0.3, 0.6))
  for t in range(1, 6):
    w_ms = lstm.update(CFG, w, w_ms, BOX + t * v, jnp.float32(0.9), True, IMAGE)
  for k in range(len(boxes)):
    point = lstm.decode(CFG, w_ms.logits, w_ms.reg)["point"]
    want = w_ms.last_box + point * jnp.tile(IMAGE, 2) / CFG.target_scale
    want = want.at[2:].set(jnp.maximum(want[2:], 1.0))
    np.testing.assert_array_equal(boxes[k], np.asarray(want))
    w_ms = lstm.update(CFG, w, w_ms, jnp.zeros(4), jnp.float32(0.0), False, IMAGE)


@pytest.mark.parametrize("after", [1, 3])
@pytest.mark.slow
def test_velocity_repeats_the_last_lstm_delta_after_coast_after_frames(params, after):
  base, _ = _run(CFG, params)
  cfg = dataclasses.replace(CFG, coast_mode="velocity", coast_after=after)
  boxes, ms = _run(cfg, params)
  # Missed frames 1..after are the LSTM's own coasted boxes, exactly as without the fallback.
  np.testing.assert_array_equal(boxes[:after], base[:after])
  assert not np.allclose(boxes[after:], base[after:], atol=1e-3)  # the fallback acts
  # Later frames continue at the delta of frame `after` (constant velocity).
  last_obs = np.asarray(BOX) + 5 * np.asarray((4.0, -2.0, 0.3, 0.6), np.float32)
  prev = np.concatenate([last_obs[None], boxes])
  deltas = np.diff(prev, axis=0)
  for k in range(after, len(boxes)):
    np.testing.assert_allclose(deltas[k], deltas[after - 1], atol=1e-4)
  assert int(ms.misses) == len(boxes)
  np.testing.assert_allclose(np.asarray(ms.hold[:4]), deltas[after - 1], atol=1e-4)


def test_freeze_keeps_the_box_of_frame_coast_after(params):
  base, _ = _run(CFG, params)
  cfg = dataclasses.replace(CFG, coast_mode="freeze", coast_after=2)
  boxes, _ = _run(cfg, params)
  np.testing.assert_array_equal(boxes[:2], base[:2])
  for k in range(2, len(boxes)):
    np.testing.assert_array_equal(boxes[k], boxes[1])


@pytest.mark.parametrize("after", [1, 3])
@pytest.mark.slow
def test_kalman_coasting_follows_a_kalman_filter_on_the_same_boxes(params, after):
  """coast_mode "kalman": the coasted boxes from frame ``after`` on are the predictions of the
  Kalman tracker's own filter (default KalmanConfig) fed the same boxes: the matched ones, then
  the LSTM's coasted boxes for frames 1..after as misses (the filter only predicts there)."""
  base, _ = _run(CFG, params)
  cfg = dataclasses.replace(CFG, coast_mode="kalman", coast_after=after)
  boxes, ms = _run(cfg, params)
  np.testing.assert_array_equal(boxes[:after], base[:after])
  km = kalman.make_kalman_motion_model()
  v = jnp.asarray((4.0, -2.0, 0.3, 0.6))
  kf = km.init(km.params, BOX, jnp.float32(0.9), None)
  for t in range(1, 6):
    kf, _, _ = km.predict(km.params, kf, None)
    kf = km.update(km.params, kf, BOX + t * v, jnp.float32(0.9), True, None)
  want = []
  for k in range(len(boxes)):
    kf, pred, _ = km.predict(km.params, kf, None)
    want.append(np.asarray(pred))
  np.testing.assert_allclose(boxes[after:], np.stack(want)[after:], rtol=1e-5)
  assert not np.allclose(boxes[after:], base[after:], atol=1e-2)  # the fallback acts
  # A birth starts the filter as Kalman's init and predict leave it.
  w = lstm.pack_params(cfg, params)
  box = jnp.asarray([350.0, 230.0, 41.0, 101.0])
  born = lstm.update_or_init(cfg, w, ms, box, jnp.float32(0.8), False, True, IMAGE)
  fresh, _, _ = km.predict(km.params, km.init(km.params, box, jnp.float32(0.8), None), None)
  np.testing.assert_array_equal(np.asarray(born.kf[:5]), np.asarray(fresh))
  assert int(born.misses) == 0


@pytest.mark.slow
def test_filtered_observation_is_the_kalman_posterior_in_tracking_and_training(params):
  """observe "filtered": a matched frame feeds the LSTM the Kalman tracker's posterior after
  that box, and training's rollout (the same update) sees the same boxes."""
  cfg = dataclasses.replace(CFG, observe="filtered")
  assert cfg.uses_filter and not CFG.uses_filter
  w = lstm.pack_params(cfg, params)
  km = kalman.make_kalman_motion_model()
  rng = np.random.default_rng(0)
  obs = np.asarray(BOX) + np.cumsum(rng.normal(0, 3, (8, 4)), axis=0).astype(np.float32)
  obs[:, 2:] = np.abs(obs[:, 2:])
  ms = lstm.init(cfg, w, jnp.asarray(obs[0]), jnp.float32(0.9), IMAGE)
  kf = km.init(km.params, jnp.asarray(obs[0]), jnp.float32(0.9), None)
  np.testing.assert_array_equal(np.asarray(ms.last_box), obs[0])
  seen = [obs[0]]
  for t in range(1, len(obs)):
    ms = lstm.update(cfg, w, ms, jnp.asarray(obs[t]), jnp.float32(0.9), True, IMAGE)
    kf, _, _ = km.predict(km.params, kf, None)
    kf = km.update(km.params, kf, jnp.asarray(obs[t]), jnp.float32(0.9), True, None)
    np.testing.assert_allclose(np.asarray(ms.last_box), np.asarray(km.output(km.params, kf)),
                               rtol=1e-6)
    seen.append(np.asarray(ms.last_box))
  assert not np.allclose(np.stack(seen), obs, atol=0.1)  # the filter smooths
  out = lstm.rollout(cfg, params, jnp.asarray(obs), jnp.full(len(obs), 0.9),
                     jnp.zeros(len(obs), bool), IMAGE)
  np.testing.assert_allclose(np.asarray(out["last_box"]), np.stack(seen), rtol=1e-5)
  np.testing.assert_allclose(np.asarray(out["logits"][-1]), np.asarray(ms.logits), rtol=1e-4,
                             atol=1e-5)


@pytest.mark.slow
def test_a_match_resets_the_fallback_and_birth_starts_fresh(params):
  cfg = dataclasses.replace(CFG, coast_mode="velocity", coast_after=2)
  w = lstm.pack_params(cfg, params)
  _, ms = _run(cfg, params, n_miss=5)
  assert int(ms.misses) == 5
  box = jnp.asarray([350.0, 230.0, 41.0, 101.0])
  ms = lstm.update(cfg, w, ms, box, jnp.float32(0.8), True, IMAGE)
  assert int(ms.misses) == 0 and np.all(np.asarray(ms.hold) == 0)
  # Matched again: the prediction is the LSTM's (last box + decoded point).
  _, pred, _ = lstm.predict(cfg, w, ms, IMAGE)
  point = lstm.decode(cfg, ms.logits, ms.reg)["point"]
  np.testing.assert_allclose(np.asarray(pred), np.asarray(
      box + point * jnp.tile(IMAGE, 2) / cfg.target_scale), rtol=1e-6)
  # Birth over a coasting slot: the state of init on that box.
  _, coasting = _run(cfg, params, n_miss=4)
  born = lstm.update_or_init(cfg, w, coasting, box, jnp.float32(0.8), False, True, IMAGE)
  fresh = lstm.init(cfg, w, box, jnp.float32(0.8), IMAGE)
  for a, b in zip(jax.tree.leaves(born), jax.tree.leaves(fresh)):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)


@pytest.mark.slow
def test_fallback_jits_vmaps_and_trains_through_rollout(params):
  cfg = dataclasses.replace(CFG, coast_mode="velocity", coast_after=2)
  model = lstm.make_lstm_motion_model(params, cfg)
  n = 5
  boxes = jnp.tile(BOX, (n, 1)) + jnp.arange(n, dtype=jnp.float32)[:, None]
  ms = jax.jit(jax.vmap(model.init, in_axes=(None, 0, 0, None)))(
      model.params, boxes, jnp.full((n,), 0.9), IMAGE)
  assert ms.misses.shape == (n,) and ms.hold.shape == (n, 5)
  step = jax.jit(jax.vmap(model.update_or_init, in_axes=(None, 0, 0, 0, 0, 0, None)))
  matched = jnp.asarray([True, False, False, True, False])
  ms = step(model.params, ms, boxes, jnp.full((n,), 0.9), matched, jnp.zeros(n, bool), IMAGE)
  np.testing.assert_array_equal(np.asarray(ms.misses), [0, 1, 1, 0, 1])
  # Training scans the same update: a rollout through a gap longer than coast_after.
  t = 12
  obs = BOX + jnp.arange(t, dtype=jnp.float32)[:, None] * jnp.asarray([3.0, 1.0, 0.0, 0.0])
  missed = jnp.zeros(t, bool).at[3:9].set(True)

  def loss(p):
    out = lstm.rollout(cfg, p, obs, jnp.ones(t), missed, IMAGE)
    return jnp.sum(out["logits"] ** 2) + jnp.sum(out["reg"] ** 2)

  g = jax.grad(loss)(params)
  assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(g))


def test_config_rejects_bad_coast_values():
  with pytest.raises(ValueError, match="model.coast_mode"):
    lstm.LSTMConfig(coast_mode="bogus")
  for mode in COAST_MODES:  # a frame's prediction is made before it is known to be missed
    with pytest.raises(ValueError, match="model.coast_after"):
      lstm.LSTMConfig(coast_mode=mode, coast_after=0)
  with pytest.raises(ValueError, match="model.observe"):
    lstm.LSTMConfig(observe="kalman")
  # Weights written before the keys existed load with the defaults.
  d = config_utils.to_dict(CFG)
  del d["coast_mode"], d["coast_after"]
  assert lstm.config_from_json(json.dumps(d)) == CFG


def test_workdir_written_before_the_keys_existed_resumes_only_at_their_defaults(tmp_path):
  config = train_motion.TrainConfig()
  d = config_utils.to_dict(config)
  del d["model"]["coast_mode"], d["model"]["coast_after"]
  (tmp_path / "config.json").write_text(json.dumps(d))
  train_motion.check_resumable(tmp_path, config)  # missing keys count as their defaults
  changed = dataclasses.replace(config, model=dataclasses.replace(config.model,
                                                                  coast_mode="velocity"))
  with pytest.raises(ValueError, match="model.coast_mode"):
    train_motion.check_resumable(tmp_path, changed)
  other = dataclasses.replace(config, seed=1)
  with pytest.raises(ValueError, match="seed"):
    train_motion.check_resumable(tmp_path, other)


# ------------------------------------------------------------ delta_norm="box" (issue 10)

def test_box_normalised_deltas_scale_with_the_box_and_default_is_the_image():
  assert lstm.LSTMConfig().delta_norm == "image"
  with pytest.raises(ValueError, match="model.delta_norm"):
    lstm.LSTMConfig(delta_norm="height")
  cfg = dataclasses.replace(CFG, delta_norm="box")
  last = jnp.asarray([100.0, 100.0, 20.0, 50.0])
  nxt = last + jnp.asarray([2.0, -5.0, 1.0, 0.5])
  # Target: (d cx / w, d cy / h, d w / w, d h / h) * target_scale of the box it starts from.
  np.testing.assert_allclose(np.asarray(lstm.targets(cfg, last, nxt, IMAGE)),
                             [10.0, -10.0, 5.0, 1.0], rtol=1e-6)
  np.testing.assert_allclose(np.asarray(lstm.targets(CFG, last, nxt, IMAGE)),
                             100 * np.asarray([2 / 640, -5 / 480, 1 / 640, 0.5 / 480]),
                             rtol=1e-6)
  x = lstm.features(cfg, nxt - last, 1.0, False, nxt, IMAGE, last_box=last)
  np.testing.assert_allclose(np.asarray(x[:4]), [10.0, -10.0, 5.0, 1.0], rtol=1e-6)
  with pytest.raises(ValueError, match="last_box"):
    lstm.features(cfg, nxt - last, 1.0, False, nxt, IMAGE)


@pytest.mark.slow
def test_box_normalised_model_predicts_in_pixels_of_its_last_box(params):
  cfg = dataclasses.replace(CFG, delta_norm="box")
  w = lstm.pack_params(cfg, params)
  ms = lstm.init(cfg, w, BOX, jnp.float32(0.9), IMAGE)
  _, pred, spread = lstm.predict(cfg, w, ms, IMAGE)
  out = lstm.decode(cfg, ms.logits, ms.reg)
  unit = jnp.concatenate([BOX[2:], BOX[2:]]) / cfg.target_scale
  np.testing.assert_allclose(np.asarray(pred), np.asarray(BOX + out["point"] * unit), rtol=1e-6)
  np.testing.assert_allclose(np.asarray(spread), np.asarray(out["std"] * unit), rtol=1e-6)
  # A rollout trains on the same targets the tracker decodes: prediction + target = truth.
  t = 8
  obs = BOX + jnp.arange(t, dtype=jnp.float32)[:, None] * jnp.asarray([3.0, 1.0, 0.5, 1.0])
  ro = lstm.rollout(cfg, params, obs, jnp.ones(t), jnp.zeros(t, bool), IMAGE)
  tgt = lstm.targets(cfg, ro["last_box"][:-1], obs[1:], IMAGE)
  back = ro["last_box"][:-1] + tgt * lstm.delta_unit(cfg, ro["last_box"][:-1], IMAGE) / 100.0
  np.testing.assert_allclose(np.asarray(back), np.asarray(obs[1:]), rtol=1e-5)


def test_true_deltas_box_norm():
  from mot_jax.data import tracklets
  boxes = np.asarray([[[10, 10, 4, 8], [12, 6, 4, 8], [12, 6, 8, 8]]], np.float32)
  win = tracklets.Windows(boxes=boxes, valid=np.ones((1, 3), bool),
                          image_size=np.asarray([[100, 50]], np.float32),
                          source=np.zeros(1, np.int32), sources=("mot17",))
  np.testing.assert_allclose(tracklets.true_deltas(win, "box"),
                             [[0.5, -0.5, 0, 0], [0, 0, 1.0, 0]])
  np.testing.assert_allclose(tracklets.true_deltas(win), [[0.02, -0.08, 0, 0], [0, 0, 0.04, 0]])
  with pytest.raises(ValueError, match="delta_norm"):
    tracklets.true_deltas(win, "height")


@pytest.mark.slow
def test_jitter_floor_adds_noise_at_confidence_one_and_default_is_unchanged():
  from mot_jax.data import tracklets
  boxes = jnp.tile(jnp.asarray([100.0, 100.0, 40.0, 80.0]), (512, 21, 1))
  key = jax.random.key(0)
  # Every window clean (confidence 1): no jitter by default, jitter_floor * size with a floor.
  cfg = tracklets.DataConfig(p_clean=1.0)
  obs, conf, _ = tracklets.augment(key, boxes, cfg)
  assert np.all(np.asarray(conf) == 1.0)
  np.testing.assert_array_equal(np.asarray(obs), np.asarray(boxes))
  obs, _, _ = tracklets.augment(key, boxes, dataclasses.replace(cfg, jitter_floor=0.05))
  std = np.std(np.asarray(obs - boxes), axis=(0, 1))
  np.testing.assert_allclose(std, 0.05 * np.asarray([40.0, 80.0, 40.0, 80.0]), rtol=0.05)
  # The default draws exactly what a zero floor always drew.
  noisy = tracklets.DataConfig()
  a = tracklets.augment(key, boxes, noisy)[0]
  normal = jax.random.normal(jax.random.split(key, 7)[2], boxes.shape)
  c = tracklets.augment(key, boxes, noisy)[1]
  size = jnp.concatenate([boxes[..., 2:], boxes[..., 2:]], axis=-1)
  want = boxes + normal * noisy.jitter * (1.0 - c)[..., None] * size
  want = want.at[..., 2:].set(jnp.maximum(want[..., 2:], 1.0))
  np.testing.assert_array_equal(np.asarray(a), np.asarray(want))


@pytest.mark.slow
def test_mahalanobis_is_kalmans_about_the_lstm_prediction(params):
  """gate="mahalanobis" with the LSTM: Deep SORT's distance under the filter's innovation
  covariance, centred on the LSTM's predicted box; while coasting on the filter (coast_mode
  "kalman") that box is the filter's, so the distance is the Kalman tracker's own."""
  cfg = dataclasses.replace(CFG, coast_mode="kalman", coast_after=1)
  w = lstm.pack_params(cfg, params)
  model = lstm.make_lstm_motion_model(params, cfg)
  assert model.mahalanobis is not None
  assert lstm.make_lstm_motion_model(params, CFG).mahalanobis is None  # no filter: no gate
  boxes = jnp.asarray([[330.0, 235.0, 42.0, 103.0], [360.0, 250.0, 30.0, 80.0]])
  _, ms = _run(cfg, params, n_miss=1)  # a first miss still predicts with the LSTM ...
  ms = lstm.update(cfg, w, ms, BOX + 6 * jnp.asarray((4.0, -2.0, 0.3, 0.6)), jnp.float32(0.9),
                   True, IMAGE)  # ... and a match resets the misses: the LSTM's prediction
  _, pred, _ = lstm.predict(cfg, w, ms, IMAGE)
  assert not np.allclose(np.asarray(pred), np.asarray(kalman.output(lstm._KALMAN, ms.kf[:5])),
                         atol=1e-2)
  z = np.array([pred[0], pred[1], pred[2] / pred[3], pred[3]], np.float64)
  s = np.asarray(kalman.projected_variance(lstm._KALMAN, ms.kf[:5]), np.float64)
  b = np.asarray(boxes, np.float64)
  obs = np.column_stack([b[:, 0], b[:, 1], b[:, 2] / b[:, 3], b[:, 3]])
  want = np.sum((obs - z) ** 2 / s, axis=1)
  np.testing.assert_allclose(np.asarray(model.mahalanobis(w, ms, boxes, IMAGE)), want,
                             rtol=1e-5)
  _, ms = _run(cfg, params, n_miss=2)  # coasting: the filter's prediction
  np.testing.assert_allclose(np.asarray(model.mahalanobis(w, ms, boxes, IMAGE)),
                             np.asarray(kalman.mahalanobis(lstm._KALMAN, ms.kf[:5], boxes, None)),
                             rtol=1e-5)
