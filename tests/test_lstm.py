"""The 2D LSTM anchor motion model: shapes, loss (eq. 1-3), gradients, causality, contract."""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from mot_jax.data import tracklets
from mot_jax.eval import prediction as predict_eval
from mot_jax.motion import lstm
from mot_jax.motion.base import MotionModel

CFG = lstm.LSTMConfig(hidden_size=16, head_hidden=8, anchors=(-1.0, 0.0, 1.0), target_scale=100.0,
                      features=("delta", "conf", "missed", "size", "position"))
IMAGE = jnp.asarray([640.0, 480.0], jnp.float32)
BOX = jnp.asarray([320.0, 240.0, 40.0, 100.0], jnp.float32)


@pytest.fixture(scope="module")
def params():
  return lstm.init_params(CFG, jax.random.key(0))


def _track(n=12, v=(3.0, -1.0, 0.2, 0.5)):
  t = np.arange(n, dtype=np.float32)[:, None]
  return jnp.asarray(np.asarray(BOX) + t * np.asarray(v, np.float32))


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.slow
def test_contract_shapes_and_dtypes(params, jit):
  model = lstm.make_lstm_motion_model(params, CFG)
  assert isinstance(model, MotionModel) and model.name == "lstm"
  wrap = jax.jit if jit else (lambda f: f)
  ms = wrap(model.init)(model.params, BOX, jnp.float32(0.9), IMAGE)
  p = CFG.num_bins
  assert ms.logits.shape == (p, 4) and ms.reg.shape == (p, 4)
  assert ms.carry[0].shape == ms.carry[1].shape == (CFG.hidden_size,)
  ms2, box, spread = wrap(model.predict)(model.params, ms, IMAGE)
  assert box.shape == spread.shape == (4,)
  assert box.dtype == spread.dtype == jnp.float32
  assert np.all(np.isfinite(box)) and np.all(np.asarray(spread) > 0)
  for matched in (True, False):
    ms3 = wrap(model.update)(model.params, ms2, BOX + 2.0, jnp.float32(0.8), jnp.asarray(matched), IMAGE)
    assert jax.tree.structure(ms3) == jax.tree.structure(ms)
    for a, b in zip(jax.tree.leaves(ms3), jax.tree.leaves(ms)):
      assert a.shape == b.shape and a.dtype == b.dtype


def test_update_matched_uses_box_and_coasting_uses_prediction(params):
  weights = lstm.pack_params(CFG, params)
  ms = lstm.init(CFG, weights, BOX, 1.0, IMAGE)
  _, pred, _ = lstm.predict(CFG, weights, ms, IMAGE)
  obs = BOX + jnp.asarray([5.0, 3.0, 1.0, 2.0])
  hit = lstm.update(CFG, weights, ms, obs, 1.0, True, IMAGE)
  miss = lstm.update(CFG, weights, ms, obs, 1.0, False, IMAGE)
  np.testing.assert_allclose(hit.last_box, obs)
  np.testing.assert_allclose(miss.last_box, pred)
  # The coasting input is (predicted delta, confidence 0, missed 1).
  x = lstm.features(CFG, pred - BOX, 0.0, True, pred, IMAGE)
  carry, logits, _ = lstm.cell_step(CFG, params, ms.carry, x)
  np.testing.assert_allclose(miss.logits, logits, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(miss.carry[1], carry[1], rtol=1e-5, atol=1e-6)


def test_decode_mean_and_spread_by_hand():
  cfg = dataclasses.replace(CFG, spread_floor=0.0)
  logits = jnp.zeros((3, 4)).at[:, 0].set(jnp.log(jnp.asarray([0.2, 0.3, 0.5])))
  reg = jnp.zeros((3, 4)).at[:, 0].set(jnp.asarray([0.1, 0.0, -0.5]))
  out = lstm.decode(cfg, logits, reg)
  values = np.asarray([-0.9, 0.0, 0.5])  # anchors (-1, 0, 1) + offsets
  w = np.asarray([0.2, 0.3, 0.5])
  mean = float(w @ values)
  np.testing.assert_allclose(out["mean"][0], mean, rtol=1e-5)
  np.testing.assert_allclose(out["std"][0], math.sqrt(w @ (values - mean) ** 2), rtol=1e-5)
  np.testing.assert_allclose(out["point"][0], 0.5, rtol=1e-6)  # argmax bin: anchor 1 - 0.5
  np.testing.assert_allclose(out["conf"][0], 0.5, rtol=1e-5)
  # Uniform logits, zero offsets: the mean is the anchors' mean, spread their std.
  np.testing.assert_allclose(out["mean"][1], 0.0, atol=1e-6)
  np.testing.assert_allclose(out["std"][1], math.sqrt(2 / 3), rtol=1e-5)


@pytest.mark.parametrize("reg_mask", ["pred", "true"])
def test_loss_matches_hand_computation(reg_mask):
  """One step, two anchors {-1, 1}: eq. 1-3 written out by hand."""
  anchors = np.tile(np.asarray([[-1.0], [1.0]], np.float32), (1, 4))
  target = jnp.asarray([[0.5, -2.0, 0.2, -0.1]])  # true bins: 1, 0, 1, 0
  logits = jnp.asarray([[[0.0, 1.0, 2.0, 0.0], [1.0, 0.0, 0.0, 0.0]]])  # argmax: 1, 0, 0, 0
  reg = jnp.asarray([[[0.3, -0.5, 0.0, 0.4], [-1.0, 2.0, -0.6, 0.0]]])
  cfg = lstm.LossConfig(lambda_c=0.7, lambda_r=1.3, huber_delta=1.0, reg_mask=reg_mask)
  loss, aux = lstm.motion_loss(cfg, anchors, logits, reg, target, jnp.ones((1,)))

  def lse(a, b):
    return math.log(math.exp(a) + math.exp(b))

  # CE per parameter: -log softmax(logits)[true bin].
  ce = ((lse(0, 1) - 1) + (lse(1, 0) - 1) + (lse(2, 0) - 0) + (lse(0, 0) - 0))

  def hub(x):
    return 0.5 * x * x if abs(x) <= 1 else abs(x) - 0.5

  if reg_mask == "true":
    # Bins 1, 0, 1, 0: R_true = y - anchor = -0.5, -1.0, -0.8, 0.9.
    reg_loss = hub(-1.0 - (-0.5)) + hub(-0.5 - (-1.0)) + hub(-0.6 - (-0.8)) + hub(0.4 - 0.9)
  else:
    # Predicted bins 1, 0, 0, 0: R_true = -0.5, -1.0, 1.2, 0.9.
    reg_loss = hub(-1.0 - (-0.5)) + hub(-0.5 - (-1.0)) + hub(0.0 - 1.2) + hub(0.4 - 0.9)
  np.testing.assert_allclose(aux["ce"], ce, rtol=1e-5)
  np.testing.assert_allclose(aux["reg"], reg_loss, rtol=1e-5)
  np.testing.assert_allclose(loss, 0.7 * ce + 1.3 * reg_loss, rtol=1e-5)


def test_loss_weights_average_over_valid_steps():
  anchors = CFG.anchor_array()
  k = jax.random.split(jax.random.key(1), 3)
  logits = jax.random.normal(k[0], (5, 3, 4))
  reg = jax.random.normal(k[1], (5, 3, 4))
  target = jax.random.normal(k[2], (5, 4))
  weight = jnp.asarray([1, 1, 0, 1, 0], jnp.float32)
  loss = jax.jit(functools.partial(lstm.motion_loss, lstm.LossConfig(), anchors))
  full, _ = loss(logits, reg, target, weight)
  keep = np.asarray(weight, bool)
  sub, _ = loss(logits[keep], reg[keep], target[keep], jnp.ones(3))
  np.testing.assert_allclose(full, sub, rtol=1e-6)


@pytest.mark.parametrize("reg_mask", ["pred", "true"])
@pytest.mark.slow
def test_loss_gradients(reg_mask):
  with jax.enable_x64(True):
    anchors = np.asarray(CFG.anchor_array(), np.float64)
    k = jax.random.split(jax.random.key(2), 3)
    # Well separated logits (no argmax ties) and offsets away from the Huber kink at +-delta.
    logits = jnp.asarray(np.random.default_rng(0).permutation(24).reshape(2, 3, 4) * 0.3,
                         jnp.float64)
    reg = jax.random.uniform(k[1], (2, 3, 4), jnp.float64, -2.0, 2.0)
    target = jnp.asarray([[0.3, -0.8, 1.6, -2.4], [0.05, 0.6, -1.3, 2.2]], jnp.float64)
    cfg = lstm.LossConfig(lambda_c=0.5, lambda_r=2.0, huber_delta=0.7, reg_mask=reg_mask)

    def f(logits, reg):
      return lstm.motion_loss(cfg, anchors, logits, reg, target, jnp.ones(2))[0]

    r_true = np.asarray(target)[:, None, :] - anchors
    assert np.min(np.abs(np.abs(np.asarray(reg) - r_true) - 0.7)) > 1e-2
    check_grads(jax.jit(f), (logits, reg), order=1, modes=["fwd", "rev"], atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_causality(params):
  """Predictions made after frame t do not depend on observations after t."""
  n = 8
  obs = _track(n)

  def preds(obs):
    out = lstm.rollout(CFG, params, obs, jnp.ones(n), jnp.zeros(n, bool), IMAGE)
    return lstm.decode(CFG, out["logits"], out["reg"])["mean"]  # [n, 4]

  jac = np.asarray(jax.jit(jax.jacrev(preds))(obs))  # [n, 4, n, 4]
  per_pair = np.abs(jac).sum(axis=(1, 3))  # [t_out, t_in]
  assert np.all(per_pair[np.triu_indices(n, k=1)] == 0.0)
  assert np.all(np.diag(per_pair)[1:] > 0)  # and they do depend on the current frame


@pytest.mark.slow
def test_rollout_equals_step_by_step(params):
  n = 6
  obs = _track(n)
  missed = jnp.asarray([False, False, True, True, False, False])
  conf = jnp.linspace(0.5, 1.0, n)
  out = jax.jit(functools.partial(lstm.rollout, CFG))(params, obs, conf, missed, IMAGE)
  weights = lstm.pack_params(CFG, params)
  ms = lstm.init(CFG, weights, obs[0], conf[0], IMAGE)
  for t in range(1, n):
    ms = lstm.update(CFG, weights, ms, obs[t], conf[t], ~missed[t], IMAGE)
    np.testing.assert_allclose(out["logits"][t], ms.logits, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(out["last_box"][t], ms.last_box, rtol=1e-5)


@pytest.mark.parametrize("slots", [1, 16])
@pytest.mark.slow
def test_vmapped_tracker_functions_compile_once(params, slots):
  model = lstm.make_lstm_motion_model(params, CFG)
  traces = {"init": 0, "predict": 0, "update": 0}

  def counted(name, fn):
    def f(*args):
      traces[name] += 1
      return fn(*args)
    return f

  init = jax.jit(jax.vmap(counted("init", model.init), in_axes=(None, 0, 0, None)))
  predict = jax.jit(jax.vmap(counted("predict", model.predict), in_axes=(None, 0, None)))
  update = jax.jit(jax.vmap(counted("update", model.update), in_axes=(None, 0, 0, 0, 0, None)))
  rng = np.random.default_rng(slots)
  boxes = jnp.asarray(np.asarray(BOX) + rng.normal(0, 5, (slots, 4)), jnp.float32)
  ms = init(model.params, boxes, jnp.ones(slots), IMAGE)
  for k in range(4):
    ms, pred, spread = predict(model.params, ms, IMAGE)
    assert pred.shape == spread.shape == (slots, 4)
    matched = jnp.asarray(rng.random(slots) < 0.5)
    ms = update(model.params, ms, pred + k, jnp.full(slots, 0.7, jnp.float32), matched, IMAGE)
    assert np.all(np.isfinite(pred))
  assert traces == {"init": 1, "predict": 1, "update": 1}


def test_config_rejects_bad_values():
  with pytest.raises(ValueError, match="anchor_mode"):
    lstm.LSTMConfig(anchor_mode="nope")
  with pytest.raises(ValueError, match="features"):
    lstm.LSTMConfig(features=("conf",))
  with pytest.raises(ValueError, match="reg_mask"):
    lstm.LossConfig(reg_mask="both")
  with pytest.raises(ValueError, match="resolve_anchors"):
    lstm.LSTMConfig(anchor_mode="kmeans").anchor_array()


@pytest.mark.parametrize("mode", ["quantile", "kmeans"])
@pytest.mark.slow
def test_data_driven_anchors(mode):
  rng = np.random.default_rng(0)
  deltas = np.concatenate([np.zeros((500, 4)), rng.normal(0, 0.01, (1500, 4))])
  cfg = lstm.resolve_anchors(dataclasses.replace(CFG, anchor_mode=mode, num_anchors=5), deltas)
  table = cfg.anchor_array()
  assert table.shape == (5, 4)
  assert np.all(np.diff(table, axis=0) > 0)  # distinct and sorted per parameter
  assert table.min() < 0 < table.max()  # signed


def test_weights_round_trip(tmp_path, params):
  lstm.save_weights(tmp_path / "w", params, CFG)
  loaded, cfg = lstm.load_weights(tmp_path / "w.msgpack")
  assert cfg == CFG
  for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(params)):
    np.testing.assert_array_equal(a, b)
  bad = dataclasses.replace(CFG, hidden_size=CFG.hidden_size + 1)
  (tmp_path / "w.json").write_text(lstm.config_to_json(bad))
  with pytest.raises(ValueError):
    lstm.load_weights(tmp_path / "w")


def test_default_weights_load_and_predict():
  path = lstm.DEFAULT_WEIGHTS
  assert path.stat().st_size < 1_000_000
  model = lstm.load_default_lstm()
  image = jnp.asarray([1920.0, 1080.0], jnp.float32)
  box = jnp.asarray([900.0, 500.0, 60.0, 150.0], jnp.float32)
  ms = model.init(model.params, box, jnp.float32(1.0), image)
  for k in range(10):
    ms, pred, spread = model.predict(model.params, ms, image)
    assert np.all(np.isfinite(pred)) and np.all(np.isfinite(spread))
    ms = model.update(model.params, ms, box + jnp.asarray([4.0 * k, 0, 0, 0]), jnp.float32(1.0),
                      jnp.asarray(k % 3 != 2), image)
  # A pedestrian walking right at 4 px/frame: the prediction follows it, within 10 px.
  ms, pred, _ = model.predict(model.params, ms, image)
  assert abs(float(pred[1]) - 500.0) < 10.0 and float(pred[0]) > 900.0


@pytest.mark.slow
def test_eval_runs_on_short_and_long_tracklets(params):
  tr = [tracklets.Tracklet(np.asarray(_track(n)), (640.0, 480.0), "syn", f"t{n}")
        for n in (2, 7, 30)]
  out = predict_eval.run_lstm(params, CFG, tr, horizon=5)
  assert out["pred1"].shape == (3, 30, 4)
  res = predict_eval.score(tr, out)
  assert all(np.isfinite(v) for v in res.values())


def test_average_precision_by_hand():
  conf = np.asarray([0.6, 0.9, 0.7, 0.8])
  hit = np.asarray([True, True, True, False])
  # Ranked hits 1, 0, 1, 1: precision 1, 1/2, 2/3, 3/4; envelope 1, 3/4, 3/4, 3/4.
  np.testing.assert_allclose(predict_eval.average_precision(conf, hit), (1 + 0.75 + 0.75) / 4)
  np.testing.assert_allclose(predict_eval.average_precision(conf, np.ones(4, bool)), 1.0)


def test_box_iou_matches_pairwise_iou():
  from mot_jax.boxes import iou_matrix
  rng = np.random.default_rng(0)
  a = np.concatenate([rng.uniform(0, 100, (20, 2)), rng.uniform(5, 40, (20, 2))], axis=1)
  b = a + rng.normal(0, 8, a.shape)
  b[:, 2:] = np.abs(b[:, 2:]) + 1
  np.testing.assert_allclose(predict_eval.box_iou(a, b), np.diag(iou_matrix(a, b, xp=np)),
                             rtol=1e-12)


def test_kalman_predictor_locks_onto_constant_velocity():
  tr = [tracklets.Tracklet(np.asarray(_track(40), np.float64), (640.0, 480.0), "syn", "t")]
  out = predict_eval.run_kalman(tr, horizon=5)
  truth = np.asarray(_track(40))
  assert np.abs(out["pred1"][0, 30:] - truth[30:]).max() < 0.5
  # predh[t] is the 5-step-ahead prediction of frame t + 4.
  assert np.abs(out["predh"][0, 30:36] - truth[34:40]).max() < 1.0
  res = predict_eval.score(tr, out)
  assert res["avg_iou"] > 95


def test_fused_update_or_init_equals_init_and_update():
  """The tracker's one-pass birth/update gives init's state on births, update's otherwise."""
  from mot_jax.motion import base
  model = lstm.load_default_lstm()
  default = base.update_or_init(dataclasses.replace(model, update_or_init=None))
  size = jnp.array([1920.0, 1080.0])
  st = model.init(model.params, jnp.array([500.0, 400, 40, 100]), 0.9, size)
  st = model.update(model.params, st, jnp.array([505.0, 401, 40, 101]), 0.8, True, size)
  box = jnp.array([900.0, 300, 30, 80])
  for matched, birth in [(True, False), (False, False), (False, True), (True, True)]:
    got = model.update_or_init(model.params, st, box, 0.7, matched, birth, size)
    want = default(model.params, st, box, 0.7, matched, birth, size)
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
      np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_cell_step_equals_flax_module():
  """The concatenated-weight cell is exactly AnchorLSTM.apply (the module that owns the params)."""
  for head_hidden in (32, 0):
    cfg = dataclasses.replace(lstm.load_weights(lstm.DEFAULT_WEIGHTS)[1], head_hidden=head_hidden)
    params = lstm.init_params(cfg, jax.random.key(3))
    x = jax.random.normal(jax.random.key(4), (5, cfg.input_size))
    carry = (jax.random.normal(jax.random.key(5), (5, cfg.hidden_size)),
             jax.random.normal(jax.random.key(6), (5, cfg.hidden_size)))
    want = lstm._module(cfg).apply({"params": params}, carry, x)
    got = lstm.cell_step(cfg, params, carry, x)
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
      np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-5)


def test_explicit_anchors_override_data_driven_mode():
  from mot_jax import config_utils
  base = dataclasses.replace(lstm.LSTMConfig(), anchor_mode="kmeans")

  @dataclasses.dataclass(frozen=True)
  class Top:
    model: lstm.LSTMConfig = base

  sets = lstm.with_explicit_anchors(["model.anchors=[-0.1,0,0.1]"])
  cfg = config_utils.apply_overrides(Top(), sets).model
  assert cfg.anchor_mode == "fixed" and cfg.anchors == (-0.1, 0.0, 0.1)
  assert cfg.num_bins == 3
  # An explicit mode wins, and other overrides pass through unchanged.
  sets = ["model.anchors=[-0.1,0,0.1]", "model.anchor_mode='quantile'"]
  assert lstm.with_explicit_anchors(sets) == sets
  assert lstm.with_explicit_anchors(["loss.lambda_c=0.5"]) == ["loss.lambda_c=0.5"]
