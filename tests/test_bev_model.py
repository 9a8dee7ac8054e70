"""3D motion models: AB3DMOT's Kalman filter (mot_jax.motion.kalman3d) against a NumPy
transcription of the full 10-state filter, and the BEV LSTM (mot_jax.motion.bev_lstm)."""

from __future__ import annotations

import numpy as np
import pytest

import jax
import jax.numpy as jnp

from mot_jax.motion import kalman3d


class _AB3DMOTFilter:
  """AB3DMOT's KF (filterpy's predict / update, Joseph form) on state
  (x, y, z, theta, l, w, h, vx, vy, vz), transcribed with full matrices."""

  def __init__(self, box):
    self.F = np.eye(10)
    self.F[0, 7] = self.F[1, 8] = self.F[2, 9] = 1
    self.H = np.eye(7, 10)
    self.P = np.eye(10)
    self.P[7:, 7:] *= 1000.0
    self.P *= 10.0
    self.Q = np.eye(10)
    self.Q[7:, 7:] *= 0.01
    self.R = np.eye(7)
    self.x = np.zeros(10)
    self.x[:7] = self.to_state(box)

  @staticmethod
  def to_state(box):  # (x, y, z, h, w, l, ry) -> (x, y, z, theta, l, w, h)
    x, y, z, h, w, l, ry = box
    return np.array([x, y, z, ry, l, w, h])

  @staticmethod
  def to_box(s):
    x, y, z, th, l, w, h = s[:7]
    return np.array([x, y, z, h, w, l, th])

  @staticmethod
  def within_range(theta):
    if theta >= np.pi:
      theta -= np.pi * 2
    if theta < -np.pi:
      theta += np.pi * 2
    return theta

  def predict(self):
    self.x = self.F @ self.x
    self.P = self.F @ self.P @ self.F.T + self.Q
    self.x[3] = self.within_range(self.x[3])
    S = self.H @ self.P @ self.H.T + self.R
    return self.to_box(self.x), self.to_box(np.sqrt(np.diag(S)))

  def update(self, box):
    z = self.to_state(box)
    pre, obs = self.within_range(self.x[3]), self.within_range(z[3])
    if np.pi / 2 < abs(obs - pre) < np.pi * 3 / 2:
      pre = self.within_range(pre + np.pi)
    if abs(obs - pre) >= np.pi * 3 / 2:
      pre += np.pi * 2 if obs > 0 else -np.pi * 2
    self.x[3], z[3] = pre, obs
    y = z - self.H @ self.x
    S = self.H @ self.P @ self.H.T + self.R
    K = self.P @ self.H.T @ np.linalg.inv(S)
    self.x = self.x + K @ y
    I_KH = np.eye(10) - K @ self.H
    self.P = I_KH @ self.P @ I_KH.T + K @ self.R @ K.T
    self.x[3] = self.within_range(self.x[3])
    return self.to_box(self.x)


def _detections():
  """A car driving forward and turning through the +-pi heading boundary, with one heading
  flipped by pi (PointRCNN's usual error) and one missed frame."""
  rng = np.random.default_rng(0)
  dets = []
  for t in range(8):
    heading = 3.0 + 0.08 * t  # crosses pi at t ~ 2
    box = np.array([2.0 + 0.3 * t, 1.6, 20.0 + 1.1 * t, 1.5, 1.6, 3.9, heading])
    box[:6] += rng.normal(0, 0.1, 6)
    if t == 5:
      box[6] += np.pi  # flipped heading
    dets.append(box)
  dets[3] = None  # missed
  return dets


def _run_ours(dets, dtype):
  model = kalman3d.make_kalman3d_motion_model()
  params = jax.tree.map(lambda x: jnp.asarray(x, dtype), model.params)
  ctx = jnp.zeros(2)
  init, predict = jax.jit(model.init), jax.jit(model.predict)
  update, output = jax.jit(model.update), jax.jit(model.output)
  ms = init(params, jnp.asarray(dets[0], dtype), 1.0, ctx)
  preds, spreads, posts = [], [], []
  for det in dets[1:]:
    ms, pred, spread = predict(params, ms, ctx)
    matched = det is not None
    box = jnp.asarray(det if matched else np.zeros(7), dtype)
    ms = update(params, ms, box, 1.0, matched, ctx)
    preds.append(np.asarray(pred))
    spreads.append(np.asarray(spread))
    posts.append(np.asarray(output(params, ms)))
  return np.array(preds), np.array(spreads), np.array(posts)


def _run_reference(dets):
  kf = _AB3DMOTFilter(dets[0])
  preds, spreads, posts = [], [], []
  for det in dets[1:]:
    pred, spread = kf.predict()
    preds.append(pred)
    spreads.append(spread)
    posts.append(kf.update(det) if det is not None else kf.to_box(kf.x))
  return np.array(preds), np.array(spreads), np.array(posts)


def test_kalman3d_matches_the_full_filter():
  dets = _detections()
  want = _run_reference(dets)
  with jax.enable_x64(True):
    got64 = _run_ours(dets, jnp.float64)
  for g, w in zip(got64, want):
    np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9)
  got32 = _run_ours(dets, jnp.float32)
  for g, w in zip(got32, want):
    np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-4)
  preds, _, posts = want
  # The scenario exercises what it should: a heading wrap, the flip and the missed frame.
  assert np.any(posts[:, 6] < 0) and np.any(posts[:, 6] > 3.0)
  np.testing.assert_allclose(posts[2], preds[2])  # frame 3 missed: the posterior is the prior
  # The flipped detection: the prior is ~pi away from it, and AB3DMOT flips the TRACK's
  # heading before the update, so the posterior lies close to the detection (mod 2 pi).
  def angle(a, b):
    return abs(np.angle(np.exp(1j * (a - b))))
  assert angle(preds[4, 6], dets[5][6]) > 2.5 and angle(posts[4, 6], dets[5][6]) < 0.3


def test_kalman3d_orientation_correction_cases():
  oc = jax.jit(kalman3d.orientation_correction)
  for pre, obs in ((0.1, 0.2), (0.1, 3.0), (-3.0, 3.0), (3.1, -3.1), (2.0, -2.0), (0.0, -1.6),
                   (7.0, -0.5)):
    got = np.asarray(oc(pre, obs))
    kf = _AB3DMOTFilter(np.zeros(7))
    p, o = kf.within_range(kf.within_range(pre)), kf.within_range(obs)
    if np.pi / 2 < abs(o - p) < np.pi * 3 / 2:
      p = kf.within_range(p + np.pi)
    if abs(o - p) >= np.pi * 3 / 2:
      p += np.pi * 2 if o > 0 else -np.pi * 2
    np.testing.assert_allclose(got, [p, o], atol=1e-6)
    assert abs(got[1] - got[0]) <= np.pi / 2 + 1e-6


def test_kalman3d_vmaps_and_unmatched_keeps_prediction():
  model = kalman3d.make_kalman3d_motion_model()
  boxes = jnp.asarray(np.stack([d for d in _detections() if d is not None][:4]), jnp.float32)
  ctx = jnp.zeros(2)
  ms = jax.vmap(model.init, (None, 0, None, None))(model.params, boxes, jnp.ones(4), ctx)
  assert ms.shape == (4, 5, 7)
  ms, pred, spread = jax.vmap(model.predict, (None, 0, None))(model.params, ms, ctx)
  assert pred.shape == (4, 7) and bool(jnp.all(spread > 0))
  matched = jnp.array([True, False, True, False])
  new = jax.vmap(model.update, (None, 0, 0, None, 0, None))(model.params, ms, boxes + 0.5,
                                                            1.0, matched, ctx)
  np.testing.assert_array_equal(new[1], ms[1])
  assert not np.allclose(new[0], ms[0])
  with pytest.raises(ValueError, match="kalman3d.measurement_var"):
    kalman3d.Kalman3DConfig(measurement_var=0.0)
