"""3D motion models: AB3DMOT's Kalman filter (mot_jax.motion.kalman3d) against a NumPy
transcription of the full 10-state filter, and the BEV LSTM (mot_jax.motion.bev_lstm)."""

from __future__ import annotations

import dataclasses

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


@pytest.mark.slow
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


# ----------------------------------------------------------------------------- BEV LSTM ---

from mot_jax.motion import bev_lstm  # noqa: E402


def _small_config(**kw):
  cfg = bev_lstm.BEVLSTMConfig(hidden_size=8, head_hidden=4, anchor_mode="fixed",
                               anchors=(-1.0, 0.0, 1.0),
                               delta_scale=(0.3, 0.05, 0.6, 0.05, 0.05, 0.1, 0.05), **kw)
  return cfg


def _track(n=6, seed=0):
  rng = np.random.default_rng(seed)
  t = np.arange(n)[:, None]
  base = np.array([[2.0, 1.6, 20.0, 1.5, 1.6, 3.9, 3.1]])
  vel = np.array([[0.3, 0.0, 1.0, 0, 0, 0, 0.02]])
  boxes = base + t * vel + rng.normal(0, 0.02, (n, 7))
  boxes[:, 6] = (boxes[:, 6] + np.pi) % (2 * np.pi) - np.pi
  return boxes.astype(np.float32)


@pytest.mark.parametrize("head_hidden", [4, 0])
@pytest.mark.slow
def test_packed_step_matches_the_flax_module(head_hidden):
  cfg = dataclasses.replace(_small_config(), head_hidden=head_hidden,
                            features=bev_lstm.FEATURES)
  params = bev_lstm.init_params(cfg, jax.random.key(1))
  x = jax.random.normal(jax.random.key(2), (5, cfg.input_size))
  carry = (jax.random.normal(jax.random.key(3), (5, 8)), jax.random.normal(jax.random.key(4),
                                                                            (5, 8)))
  want = bev_lstm._module(cfg).apply({"params": params}, carry, x)
  got = bev_lstm.packed_cell_step(cfg, bev_lstm.pack_params(cfg, params), carry, x)
  for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
    np.testing.assert_allclose(g, w, atol=1e-5)
  assert got[1].shape == (5, 3, 7)


@pytest.mark.slow
def test_tracker_contract_shapes_and_birth():
  cfg = _small_config()
  params = bev_lstm.init_params(cfg, jax.random.key(0))
  model = bev_lstm.make_bev_lstm_motion_model(params, cfg)
  boxes = jnp.asarray(_track(4))
  ctx = jnp.zeros(2)
  ms = jax.vmap(model.init, (None, 0, 0, None))(model.params, boxes, jnp.ones(4), ctx)
  ms2, pred, spread = jax.vmap(model.predict, (None, 0, None))(model.params, ms, ctx)
  assert pred.shape == (4, 7) and spread.shape == (4, 7)
  assert bool(jnp.all(spread > 0)) and bool(jnp.all(jnp.isfinite(pred)))
  assert bool(jnp.all(pred[:, 3:6] >= cfg.min_size))
  matched = jnp.array([True, False, True, True])
  new = jax.vmap(model.update, (None, 0, 0, None, 0, None))(model.params, ms2, boxes + 0.1,
                                                            1.0, matched, ctx)
  # Unmatched: the track coasts on its own prediction.
  np.testing.assert_allclose(new.last_box[1], pred[1], atol=1e-6)
  want = np.array(boxes[0] + 0.1)
  want[6] = (want[6] + np.pi) % (2 * np.pi) - np.pi  # headings are kept in [-pi, pi)
  np.testing.assert_allclose(new.last_box[0], want, atol=1e-5)
  # A birth through update_or_init is exactly init.
  fused = model.update_or_init(model.params, jax.tree.map(lambda x: x[0], new), boxes[2], 1.0,
                               False, True, ctx)
  fresh = model.init(model.params, boxes[2], 1.0, ctx)
  for a, b in zip(jax.tree.leaves(fused), jax.tree.leaves(fresh)):
    np.testing.assert_allclose(a, b, atol=1e-5)  # the heading's wrap rounds differently


@pytest.mark.slow
def test_heading_flip_is_corrected():
  """A detection whose heading is off by pi updates the track like the unflipped one."""
  cfg = _small_config()
  params = bev_lstm.init_params(cfg, jax.random.key(0))
  model = bev_lstm.make_bev_lstm_motion_model(params, cfg)
  boxes = _track(3)
  ctx = jnp.zeros(2)
  ms = model.init(model.params, boxes[0], 1.0, ctx)
  ms, _, _ = model.predict(model.params, ms, ctx)
  flipped = boxes[1].copy()
  flipped[6] = flipped[6] + np.pi
  a = model.update(model.params, ms, boxes[1], 1.0, True, ctx)
  b = model.update(model.params, ms, flipped, 1.0, True, ctx)
  for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
    np.testing.assert_allclose(x, y, atol=1e-5)
  # and the heading wraps: a track at 3.1 rad seeing -3.1 rad moved by 0.08 rad, not 6.2.
  d = bev_lstm.correct_heading(jnp.asarray(boxes[1]).at[6].set(-3.1), 3.1)[6] - 3.1
  np.testing.assert_allclose(d, 2 * np.pi - 6.2, atol=1e-5)


@pytest.mark.slow
def test_rollout_births_on_first_seen_frame_and_is_causal():
  cfg = _small_config()
  params = bev_lstm.init_params(cfg, jax.random.key(0))
  obs = jnp.asarray(_track(6))
  seen = jnp.array([False, False, True, True, False, True])
  out = jax.jit(lambda p, o: bev_lstm.rollout(cfg, p, o, seen))(params, obs)
  np.testing.assert_array_equal(out["started"], [False, False, True, True, True, True])
  np.testing.assert_allclose(out["last_box"][2], obs[2], atol=1e-6)  # born on frame 2
  # Frame 4 is missed: the track coasts on the prediction made after frame 3.
  coast = bev_lstm.apply_delta(cfg, out["last_box"][3],
                               bev_lstm.decode(cfg, out["logits"][3], out["reg"][3])["point"])
  np.testing.assert_allclose(out["last_box"][4], coast, atol=1e-5)
  # Causality: the pending prediction after frame 3 ignores frames 4 and 5 (and 0, 1: unseen).
  g = jax.jacobian(lambda o: bev_lstm.rollout(cfg, params, o, seen)["logits"][3])(obs)
  g = np.abs(np.asarray(g)).sum(axis=tuple(range(g.ndim - 2)))  # [T, 7]
  assert g[2:4].sum() > 0 and g[[0, 1, 4, 5]].sum() == 0
  # Matches a manual loop over the tracker functions.
  model = bev_lstm.make_bev_lstm_motion_model(params, cfg)
  ctx = jnp.zeros(2)
  ms = model.init(model.params, obs[2], 1.0, ctx)
  ms = model.update(model.params, model.predict(model.params, ms, ctx)[0], obs[3], 1.0, True,
                    ctx)
  np.testing.assert_allclose(ms.logits, out["logits"][3], atol=1e-5)


@pytest.mark.slow
def test_resolve_data_scales_and_weights_roundtrip(tmp_path):
  rng = np.random.default_rng(0)
  targets = rng.normal(0, [0.3, 0.05, 0.6, 0.0, 0.0, 0.0, 0.05], (5000, 7))
  cfg = bev_lstm.resolve_data_scales(bev_lstm.BEVLSTMConfig(num_anchors=5), targets)
  np.testing.assert_allclose(cfg.delta_scale, [0.3, 0.05, 0.6, 0.01, 0.01, 0.01, 0.05],
                             rtol=0.05)
  table = cfg.anchor_array()
  assert table.shape == (5, 7) and np.all(np.diff(table, axis=0) > 0)
  assert cfg.resolved and not bev_lstm.BEVLSTMConfig().resolved
  params = bev_lstm.init_params(cfg, jax.random.key(0))
  bev_lstm.save_weights(tmp_path / "w", params, cfg)
  loaded, cfg2 = bev_lstm.load_weights(tmp_path / "w")
  assert cfg2 == cfg
  for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(params)):
    np.testing.assert_array_equal(a, b)
  with pytest.raises(ValueError, match="unresolved"):
    bev_lstm.make_bev_lstm_motion_model(params, bev_lstm.BEVLSTMConfig())


def test_default_weights_load_and_predict():
  if not bev_lstm.DEFAULT_WEIGHTS.exists():
    pytest.skip("default BEV LSTM weights not committed yet")
  model = bev_lstm.load_default()
  boxes = _track(5)
  ctx = jnp.zeros(2)
  ms = model.init(model.params, boxes[0], 1.0, ctx)
  errors = []
  for b in boxes[1:]:
    ms, pred, spread = model.predict(model.params, ms, ctx)
    assert np.all(np.isfinite(pred)) and np.all(spread > 0)
    errors.append(np.linalg.norm(np.asarray(pred)[[0, 2]] - b[[0, 2]]))
    ms = model.update(model.params, ms, b, 1.0, True, ctx)
  # Once it has seen the motion (1.04 m a frame), it predicts it: better than no motion.
  assert max(errors[2:]) < 0.5, errors
  size = bev_lstm.DEFAULT_WEIGHTS.stat().st_size
  assert size < 100_000, size


# ------------------------------------------------------------------------- 3D tracklets ---

from mot_jax.data import kitti, tracklets3d  # noqa: E402


@pytest.mark.slow
def test_kitti_tracklets3d_and_scene_windows(data):
  label = data / tracklets3d.LABEL_DIR / "0001.txt"
  tracks = tracklets3d.kitti_tracklets3d(label)
  labels = kitti.read_labels(label)
  care = labels.type != "DontCare"
  assert sum(len(t.boxes) for t in tracks) == care.sum()  # every labelled box, once
  tr = max(tracks, key=lambda t: len(t.boxes))
  rows = care & (labels.ids == tr.track_id)
  order = np.argsort(labels.frame[rows])
  want = np.concatenate([labels.loc, labels.dims, labels.rot_y[:, None]], 1)[rows][order]
  np.testing.assert_allclose(tr.boxes, want[:len(tr.boxes)])
  assert tracklets3d.CLASSES[tr.cls] == labels.type[rows][0]
  assert tracklets3d.class_index("Person_sitting") == tracklets3d.CLASSES.index("Pedestrian")
  w = tracklets3d.make_scene_windows(tracks, window_len=10, stride=5)
  assert w.boxes.shape[1:] == (w.boxes.shape[1], 11, 7)
  # Every labelled cell of a window is the label of that object at that frame.
  for i in (0, len(w) // 2, len(w) - 1):
    frames = w.start[i] + np.arange(11)
    for k in range(w.boxes.shape[1]):
      for t in np.nonzero(w.valid[i, k])[0]:
        hit = [tt for tt in tracks if tt.first_frame <= frames[t] < tt.first_frame
               + len(tt.boxes) and np.allclose(tt.boxes[frames[t] - tt.first_frame],
                                               w.boxes[i, k, t])]
        assert hit, (i, k, t)
  # Objects of one frame sit in one window together (eq. 9 sees them all).
  n_frame = np.bincount(labels.frame[care])
  f = int(np.argmax(n_frame))
  i = int(np.nonzero((w.start <= f) & (w.start + 10 >= f))[0][0])
  assert w.valid[i, :, f - w.start[i]].sum() <= n_frame[f]
  assert w.valid[i, :, f - w.start[i]].sum() >= n_frame[f] - 2  # only 1-frame objects left out
  with pytest.raises(ValueError, match="max_objects"):
    tracklets3d.make_scene_windows(tracks, 10, 5, max_objects=2)


@pytest.mark.slow
def test_augment_keeps_clean_windows_exact():
  boxes = jnp.asarray(np.tile(_track(11)[None, None], (64, 3, 1, 1)))
  valid = jnp.ones((64, 3, 11), bool)
  cfg = tracklets3d.Data3DConfig(p_clean=0.5, p_drop=0.0, p_gap=0.0)
  obs, seen = tracklets3d.augment(jax.random.key(0), boxes, valid, cfg)
  exact = np.all(np.asarray(obs) == np.asarray(boxes), axis=(1, 2, 3))
  assert 10 < exact.sum() < 54 and bool(jnp.all(seen))
  assert bool(jnp.all(obs[..., 3:6] >= 0.1))
  cfg = tracklets3d.Data3DConfig(p_drop=0.2)
  _, seen = tracklets3d.augment(jax.random.key(1), boxes, valid, cfg)
  assert 0.05 < 1 - float(jnp.mean(seen)) < 0.5


# ---------------------------------------------------------------------- training smoke ---


def _synthetic_tracklets():
  """Three cars over 16 frames of one sequence: two side by side, one crossing later."""
  t = np.arange(16)[:, None].astype(np.float64)
  def car(x0, z0, vx, vz, ry):
    b = np.concatenate([x0 + vx * t, np.full_like(t, 1.6), z0 + vz * t, np.full_like(t, 1.5),
                        np.full_like(t, 1.6), np.full_like(t, 3.9), np.full_like(t, ry)], 1)
    return b
  return [tracklets3d.Tracklet3D(car(-1.0, 10.0, 0.0, 1.0, -1.57), 0, "syn", 0, 0),
          tracklets3d.Tracklet3D(car(1.2, 11.0, 0.0, 1.1, -1.57), 0, "syn", 1, 0),
          tracklets3d.Tracklet3D(car(-8.0, 20.0, 0.8, 0.0, 0.0)[4:], 1, "syn", 2, 4)]


@pytest.mark.slow
def test_training_smoke_resume_and_evaluate(tmp_path):
  from mot_jax.losses.bev import BEVLossConfig
  from mot_jax.training import train_bev, train_motion
  tracks = _synthetic_tracklets()
  windows = tracklets3d.make_scene_windows(tracks, window_len=5, stride=3)
  cfg = train_bev.BEVTrainConfig(
      model=bev_lstm.BEVLSTMConfig(hidden_size=8, head_hidden=4, num_anchors=3),
      loss=BEVLossConfig(num_classes=len(tracklets3d.CLASSES), pair_budget=4),
      batch_size=2, num_steps=3, log_every=1, eval_every=1, checkpoint_every=1,
      eval_windows=2)
  model_cfg = train_bev.build_model_config(cfg, windows)
  assert model_cfg.resolved and len(model_cfg.anchor_table) == 3
  # Interrupted after 2 steps, then resumed; against one uninterrupted run.
  _, s1 = train_bev.train(cfg, model_cfg, tmp_path / "a", windows, windows, stop_after=2)
  assert s1["steps"] == 2
  params_a, s2 = train_bev.train(cfg, model_cfg, tmp_path / "a", windows, windows)
  params_b, _ = train_bev.train(cfg, model_cfg, tmp_path / "b", windows, windows)
  assert s2["steps"] == 3
  for a, b in zip(jax.tree.leaves(params_a), jax.tree.leaves(params_b)):
    np.testing.assert_allclose(a, b, atol=1e-6)
  rows = train_motion.read_metrics(tmp_path / "a")
  assert [r["step"] for r in rows] == [1, 2, 3]
  assert all(np.isfinite(v) for r in rows for v in r.values())
  want = {"loss", "ce", "loss_pred", "penalty", "val_loss", "alpha_x", "xi_abs_max"}
  assert want <= set(rows[-1])
  assert (tmp_path / "a" / "training_curves.png").exists()
  # A changed config does not silently resume.
  with pytest.raises(ValueError, match="different config"):
    train_motion.check_resumable(tmp_path / "a", dataclasses.replace(cfg, lambda_c=0.5))
  model = bev_lstm.make_bev_lstm_motion_model(params_a["model"], model_cfg)
  res = train_bev.evaluate({"lstm": model}, tracks, cfg.data)
  for setting in ("clean", "noisy"):
    assert set(res[setting]) == {"lstm", "kalman3d", "last_box"}
    m = res[setting]["kalman3d"]
    assert m["n"] == 15 + 15 + 11 and np.isfinite(m["mae_x"]) and m["pairs"] > 0
  # Constant-velocity cars: the Kalman filter beats the no-motion predictor.
  assert res["clean"]["kalman3d"]["mae_z"] < res["clean"]["last_box"]["mae_z"]
