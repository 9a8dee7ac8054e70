"""The corner Kalman filter (motion=kalman_xyxy, mot_jax/motion/kalman_xyxy.py)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax.config import build_tracker, load_config
from mot_jax.errors import ConfigError
from mot_jax.motion import kalman_xyxy as kx


def _dense_filter(boxes_xyxy, observed, q=0.01, r=0.1, p0=1.0):
  """The 8x8 filter of the `trackers` package's XYXYStateEstimator, transcribed: state
  (x1, y1, x2, y2, vx1, vy1, vx2, vy2), F = [[I, I], [0, I]], H = [I, 0], Q = q I, R = r I,
  P0 = p0 I; predict then (if observed) update, frame by frame. Returns each frame's
  predicted corners and the state after the frame."""
  f = np.block([[np.eye(4), np.eye(4)], [np.zeros((4, 4)), np.eye(4)]])
  h = np.hstack([np.eye(4), np.zeros((4, 4))])
  x = np.concatenate([boxes_xyxy[0], np.zeros(4)])
  p = np.eye(8) * p0
  preds, states = [], []
  for z, seen in zip(boxes_xyxy[1:], observed[1:]):
    x, p = f @ x, f @ p @ f.T + q * np.eye(8)
    preds.append(x[:4].copy())
    if seen:
      s = h @ p @ h.T + r * np.eye(4)
      k = p @ h.T @ np.linalg.inv(s)
      x, p = x + k @ (z - h @ x), (np.eye(8) - k @ h) @ p
    states.append(x.copy())
  return np.array(preds), np.array(states)


def _walk(n=12, seed=0):
  rng = np.random.default_rng(seed)
  k = np.arange(n)[:, None]
  cxcywh = np.hstack([200 + 6 * k, 100 + 2 * k, 40 + 0.5 * k, 90 + k]) + rng.normal(0, 1.5,
                                                                                    (n, 4))
  observed = np.ones(n, bool)
  observed[[4, 5, 9]] = False
  return cxcywh, observed


def test_the_closed_form_equals_the_dense_8x8_filter():
  cxcywh, observed = _walk()
  xyxy = np.hstack([cxcywh[:, :2] - cxcywh[:, 2:] / 2, cxcywh[:, :2] + cxcywh[:, 2:] / 2])
  want_pred, want_state = _dense_filter(xyxy, observed)
  params = kx.filter_params(kx.KalmanXYXYConfig())
  m = kx.init(params, jnp.asarray(cxcywh[0], jnp.float32), 1.0, None)
  for i in range(1, len(cxcywh)):
    m, pred, spread = kx.predict(params, m, None)
    got = np.asarray(pred)
    np.testing.assert_allclose(got, [(want_pred[i - 1][0] + want_pred[i - 1][2]) / 2,
                                     (want_pred[i - 1][1] + want_pred[i - 1][3]) / 2,
                                     want_pred[i - 1][2] - want_pred[i - 1][0],
                                     want_pred[i - 1][3] - want_pred[i - 1][1]], rtol=1e-5)
    assert np.all(np.asarray(spread) > 0)
    m = kx.update(params, m, jnp.asarray(cxcywh[i], jnp.float32), 1.0, bool(observed[i]), None)
    np.testing.assert_allclose(np.asarray(m[0]), want_state[i - 1][:4], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(m[1]), want_state[i - 1][4:], rtol=1e-4, atol=1e-4)


def test_the_posterior_split_gives_the_updated_box():
  cxcywh, _ = _walk()
  params = kx.filter_params(kx.KalmanXYXYConfig(std_measurement=2.0))
  m = kx.init(params, jnp.asarray(cxcywh[0], jnp.float32), 1.0, None)
  m, _, _ = kx.predict(params, m, None)
  det = jnp.asarray(cxcywh[1], jnp.float32)
  want = kx.output(params, kx.update(params, m, det, 1.0, True, None))
  got = kx.output_host(np.asarray(kx.report(params, m, None))[None], np.asarray(det)[None])[0]
  np.testing.assert_allclose(got, np.asarray(want), rtol=1e-5)


def test_warp_moves_the_corners_and_scales_the_covariance():
  params = kx.filter_params(kx.KalmanXYXYConfig())
  m = kx.init(params, jnp.array([100.0, 50.0, 20.0, 40.0]), 1.0, None)
  m = m.at[1].set(jnp.array([1.0, 0.0, 1.0, 0.0]))  # moving right 1 px a frame
  zoom = jnp.array([[2.0, 0.0, 5.0], [0.0, 2.0, -3.0]])  # x2 about the origin, then a shift
  w = kx.warp(params, m, zoom)
  np.testing.assert_allclose(np.asarray(kx.output(params, w)), [205.0, 97.0, 40.0, 80.0])
  np.testing.assert_allclose(np.asarray(w[1]), [2.0, 0.0, 2.0, 0.0])
  np.testing.assert_allclose(np.asarray(w[2:]), np.asarray(m[2:]) * 4.0)


def test_a_coasting_box_keeps_a_positive_size():
  params = kx.filter_params(kx.KalmanXYXYConfig(min_size=2.0))
  m = kx.init(params, jnp.array([100.0, 50.0, 10.0, 10.0]), 1.0, None)
  m = m.at[1].set(jnp.array([3.0, 3.0, -3.0, -3.0]))  # corners closing in
  for _ in range(5):
    m, pred, _ = kx.predict(params, m, None)
  assert float(pred[2]) == 2.0 and float(pred[3]) == 2.0


def test_the_mahalanobis_distance_is_zero_at_the_prediction():
  params = kx.filter_params(kx.KalmanXYXYConfig())
  m = kx.init(params, jnp.array([100.0, 50.0, 20.0, 40.0]), 1.0, None)
  m, pred, _ = kx.predict(params, m, None)
  d = kx.mahalanobis(params, m, jnp.stack([pred, pred + 3.0]), None)
  assert float(d[0]) == pytest.approx(0.0, abs=1e-6) and float(d[1]) > 1.0


def test_the_tracker_runs_it_and_refuses_bad_noise():
  cfg = load_config("kalman", ["motion=kalman_xyxy"])
  trk = build_tracker(cfg)
  frames = [(np.array([[100.0 + 4 * k, 50.0, 30.0, 60.0]]), np.array([0.9])) for k in range(8)]
  res = trk.run(frames, (640, 480))
  assert len(set(res.ids)) == 1 and np.isfinite(res.boxes).all() and len(res.frame) >= 6
  assert trk.model.name == "kalman_xyxy" and float(trk.model.params["std_initial"]) == 1.0
  with pytest.raises(ConfigError, match="kalman_xyxy.std_measurement must be > 0"):
    load_config("kalman", ["motion=kalman_xyxy", "kalman_xyxy.std_measurement=0"])
  with pytest.raises(ConfigError, match="kalman_xyxy"):
    load_config("kalman", ["kalman_xyxy.std_velocity=0.5"])  # set, but motion is kalman
