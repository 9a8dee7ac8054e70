"""Eq. 7-11 (mot_jax.losses.bev): gradients, wrap-around, the ML normaliser, non-collapse of the
learnable weights, eq. 9 against a direct sum, and dual ascent vs plain minimisation of xi."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.test_util import check_grads

from mot_jax import boxes3d
from mot_jax.losses import bev


def _box(x, z, w, l, ry, y=1.6, h=1.5):
  return [x, y, z, h, w, l, ry]


def test_theta_wraparound():
  assert abs(float(bev.theta_loss(jnp.float32(-np.pi), jnp.float32(np.pi)))) < 1e-7
  assert abs(float(bev.theta_loss(jnp.float32(np.pi), jnp.float32(-np.pi)))) < 1e-7
  np.testing.assert_allclose(bev.theta_loss(0.0, np.pi), 1.0, atol=1e-7)  # opposite headings
  g = jax.grad(bev.theta_loss)(jnp.float32(-np.pi), jnp.float32(np.pi))
  assert abs(float(g)) < 1e-6
  # In eq. 7 as a whole: predicting -pi for a true pi costs what predicting pi does.
  cfg = bev.BEVLossConfig(num_classes=2)
  params = bev.init_params(cfg)
  gt = jnp.array([[1.0, 2.0, 3.0, 1.5, 1.6, 3.9, np.pi]])
  cls, mask = jnp.array([0]), jnp.array([True])
  at_pi, _ = bev.prediction_loss(cfg, params, gt, gt, cls, mask)
  wrapped, aux = bev.prediction_loss(cfg, params, gt.at[0, 6].set(-np.pi), gt, cls, mask)
  np.testing.assert_allclose(wrapped, at_pi, atol=1e-6)
  assert float(aux["l_theta"]) < 1e-7


def test_normalisers_are_densities():
  """exp(-term) integrates to 1: the added normaliser makes eq. 7 a negative log-likelihood."""
  r = np.linspace(-200, 200, 400001)
  for a, delta in ((1.0, 1.0), (25.0, 0.1), (0.04, 3.0)):
    u = delta * np.sqrt(a)
    nll = a * np.where(np.abs(r) <= delta, 0.5 * r**2, delta * (np.abs(r) - delta / 2))
    nll += -0.5 * np.log(a) + float(bev._log_huber_normaliser(jnp.float32(u)))
    np.testing.assert_allclose(np.trapezoid(np.exp(-nll), r), 1.0, rtol=1e-4)
  t = np.linspace(-np.pi, np.pi, 200001)
  for ab in (0.1, 4.0, 60.0):
    nll = ab * 0.5 * (1 - np.cos(t)) + np.log(2 * np.pi) + np.log(float(
        jax.scipy.special.i0e(ab / 2)))
    np.testing.assert_allclose(np.trapezoid(np.exp(-nll), t), 1.0, rtol=1e-4)


def _random_objects(rng, f, k, c):
  gt = np.concatenate([rng.uniform(-10, 10, (f, k, 1)), rng.uniform(1, 2, (f, k, 1)),
                       rng.uniform(5, 30, (f, k, 1)), rng.uniform(1, 2, (f, k, 1)),
                       rng.uniform(1, 2, (f, k, 1)), rng.uniform(2, 5, (f, k, 1)),
                       rng.uniform(-np.pi, np.pi, (f, k, 1))], axis=-1)
  pred = gt + rng.normal(0, 0.5, gt.shape)
  cls = rng.integers(0, c, (f, k))
  mask = rng.random((f, k)) < 0.8
  return pred, gt, cls, mask


@pytest.mark.parametrize("learn", [True, pytest.param(False, marks=pytest.mark.slow)])
@pytest.mark.slow
def test_check_grads_eq7(learn):
  cfg = bev.BEVLossConfig(num_classes=3, learn_weights=learn)
  rng = np.random.default_rng(0)
  pred, gt, cls, mask = _random_objects(rng, 2, 5, 3)
  with jax.enable_x64(True):
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), bev.init_params(cfg))
    w = params["weights"]
    w = {"s_alpha": w["s_alpha"] + jnp.asarray(rng.normal(0, 0.3, 7)),
         "d_delta": w["d_delta"] + jnp.asarray(rng.normal(0, 0.3, 6)),
         "b_beta": jnp.asarray(rng.normal(0, 0.3, 3))}
    scale = jnp.asarray([0.3, 0.05, 0.6, 0.1, 0.1, 0.2])

    def f(q, s_alpha, d_delta, b_beta):
      p = {"weights": {"s_alpha": s_alpha, "d_delta": d_delta, "b_beta": b_beta},
           "xi": params["xi"]}
      return bev.prediction_loss(cfg, p, q, jnp.asarray(gt), jnp.asarray(cls),
                                 jnp.asarray(mask), scale)[0]

    args = (jnp.asarray(pred), w["s_alpha"], w["d_delta"], w["b_beta"])
    check_grads(jax.jit(f), args, order=1, modes=("fwd", "rev"), eps=1e-6, atol=1e-6,
                rtol=1e-6)
    grads = jax.grad(f, argnums=(1, 2, 3))(*args)
    if learn:  # the weights get gradients (ML), and the masked objects none
      assert all(float(jnp.max(jnp.abs(g))) > 1e-4 for g in grads)
    else:
      assert all(float(jnp.max(jnp.abs(g))) == 0 for g in grads)
    gq = jax.grad(f)(*args)
    assert float(jnp.max(jnp.abs(gq[~mask]))) == 0


def _overlapping_frame():
  boxes = np.array([_box(0.0, 10.0, 1.8, 4.2, 0.2), _box(1.0, 11.5, 1.7, 4.0, -0.3),
                    _box(0.5, 9.0, 0.6, 0.8, 1.0), _box(30.0, 40.0, 1.8, 4.0, 0.0),
                    _box(1.2, 10.2, 1.8, 4.2, 0.9)])
  cls = np.array([0, 1, 2, 0, 0])
  return boxes, cls


_inter_matrix = jax.jit(boxes3d.bev_intersection_matrix)


def _brute_force_penalty(xi, boxes, cls, mask):
  xs = np.triu(xi) + np.triu(xi, 1).T
  total, n = 0.0, 0
  for f in range(boxes.shape[0]):
    inter = np.asarray(_inter_matrix(boxes[f], boxes[f]))
    for i in range(boxes.shape[1]):
      for j in range(i + 1, boxes.shape[1]):
        if mask[f, i] and mask[f, j]:
          area = float(inter[i, j])
          total += (1 + xs[cls[f, i], cls[f, j]]**2) * area
          n += area > 0
  return total, n


@pytest.mark.slow
def test_penalty_matches_direct_sum_and_budget():
  boxes, cls = _overlapping_frame()
  boxes = np.stack([boxes, boxes[::-1] + np.array([0.3, 0, 0.2, 0, 0, 0, 0.1])])
  cls = np.stack([cls, cls[::-1]])
  mask = np.array([[True, True, True, True, True], [True, True, False, True, True]])
  xi = np.array([[0.5, 1.0, 2.0], [3.0, -1.5, 0.7], [0.0, 0.0, 0.2]], np.float32)
  want, n_overlap = _brute_force_penalty(xi, boxes, cls, mask)
  assert n_overlap >= 6

  def run(budget, x):
    cfg = bev.BEVLossConfig(num_classes=3, pair_budget=budget)
    return jax.jit(lambda x: bev.overlap_penalty(cfg, x, boxes, cls, mask))(x)

  # Pairs whose BEV bounding circles overlap: the candidates of the budgeted path.
  radius = 0.5 * np.hypot(boxes[..., 4], boxes[..., 5])
  n_cand = sum(bool(mask[f, i] and mask[f, j] and np.hypot(*(boxes[f, i, [0, 2]] - boxes[
      f, j, [0, 2]])) < radius[f, i] + radius[f, j]) for f in range(2) for i in range(5)
               for j in range(i + 1, 5))
  assert n_overlap <= n_cand < 16
  for budget in (0, n_cand):  # all pairs; a budget of exactly the candidate count
    got, stats = run(budget, xi)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    assert int(stats["overlapping_pairs"]) == n_overlap
    assert int(stats["pairs"]) == 10 + 6 and int(stats["pairs_dropped"]) == 0
  # xi enters as (1 + xi^2): its sign does not matter, and only its upper triangle does.
  got, _ = run(n_cand, -np.triu(xi) + np.tril(xi, -1) * 7)
  np.testing.assert_allclose(got, want, rtol=1e-5)
  got, stats = run(2, xi)
  assert int(stats["pairs_dropped"]) > 0 and 0 < float(got) < want
  # Against reference (true) boxes: only the overlap beyond theirs is charged.
  cfg = bev.BEVLossConfig(num_classes=3, pair_budget=0)
  same, st = bev.overlap_penalty(cfg, xi, boxes, cls, mask, ref_boxes=boxes)
  assert float(same) == 0 and float(st["overlap_area"]) > 0
  far = boxes.copy()
  far[..., 0] += np.arange(5) * 100.0  # disjoint true boxes: everything is excess
  got, st = bev.overlap_penalty(cfg, xi, boxes, cls, mask, ref_boxes=far)
  np.testing.assert_allclose(got, want, rtol=1e-5)
  np.testing.assert_allclose(st["penalised_area"], st["overlap_area"], rtol=1e-6)


@pytest.mark.slow
def test_check_grads_eq9_and_eq10():
  boxes, cls = _overlapping_frame()
  boxes, cls = boxes[None], cls[None]
  mask = np.ones_like(cls, bool)
  rng = np.random.default_rng(1)
  with jax.enable_x64(True):
    xi = jnp.asarray(rng.normal(0, 1, (3, 3)))
    cfg = bev.BEVLossConfig(num_classes=3, pair_budget=4)  # the candidate-selection path
    pen = jax.jit(lambda x, b: bev.overlap_penalty(cfg, x, b, cls, mask)[0])
    assert float(pen(xi, jnp.asarray(boxes))) > 0
    check_grads(pen, (xi, jnp.asarray(boxes)), order=1, modes=("fwd", "rev"), eps=1e-6,
                atol=1e-6, rtol=1e-6)
    cfg = bev.BEVLossConfig(num_classes=3, pair_budget=0)  # all pairs
    gt = jnp.asarray(boxes + rng.normal(0, 0.2, boxes.shape))
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), bev.init_params(cfg))

    def total(q, x, s_alpha):
      p = {"weights": dict(params["weights"], s_alpha=s_alpha), "xi": x}
      return bev.total_loss(cfg, p, q, gt, cls, mask, q)[0]

    check_grads(jax.jit(total), (jnp.asarray(boxes), xi, params["weights"]["s_alpha"]),
                order=1, modes=("rev",), eps=1e-6, atol=1e-6, rtol=1e-6)


@pytest.mark.slow
def test_total_loss_composition():
  boxes, cls = _overlapping_frame()
  boxes, cls, mask = boxes[None], cls[None], np.ones((1, 5), bool)
  gt = boxes + 0.1
  params = bev.init_params(bev.BEVLossConfig(num_classes=3))
  base = bev.BEVLossConfig(num_classes=3, penalty_weight=0.5)
  pred, _ = jax.jit(lambda p: bev.prediction_loss(base, p, boxes, gt, cls, mask))(params)
  pen, _ = jax.jit(lambda x: bev.overlap_penalty(base, x, boxes, cls, mask))(params["xi"])
  assert float(pen) > 0
  for mode in ("none", "dual"):
    cfg = dataclasses.replace(base, penalty=mode)
    total, aux = jax.jit(lambda p: bev.total_loss(cfg, p, boxes, gt, cls, mask, boxes))(params)
    want = pred + (0.0 if mode == "none" else 0.5 * pen / 5)
    np.testing.assert_allclose(total, want, rtol=1e-6)
    np.testing.assert_allclose(aux["penalty"], pen / 5, rtol=1e-6)  # measured in every mode


def _toy_problem(n=2048, seed=0):
  rng = np.random.default_rng(seed)
  x = rng.normal(size=(n, 8)).astype(np.float32)
  w_true = rng.normal(size=(8, 7)).astype(np.float32) * 0.5
  cls = rng.integers(0, 2, n)
  sigma = np.array([0.5, 0.3, 0.2, 0.1, 0.15, 0.4], np.float32)
  noise_scale = np.where(cls == 1, 3.0, 1.0)[:, None]  # class 1 is noisier
  q = x @ w_true
  q[:, :6] += rng.normal(size=(n, 6)) * sigma * noise_scale
  q[:, 6] += rng.vonmises(0.0, 50.0, n) * noise_scale[:, 0]
  return x, q.astype(np.float32), cls, sigma


def _train_toy(loss_fn, weights0, steps=300, lr=0.05):
  x, q, cls, _ = _toy_problem()
  params = {"model": jnp.zeros((8, 7)), "weights": weights0}
  tx = optax.adam(lr)
  state = tx.init(params)

  @jax.jit
  def step(params, state):
    def f(p):
      return loss_fn(p["weights"], x @ p["model"], q, cls)
    g = jax.grad(f)(params)
    upd, state = tx.update(g, state, params)
    return optax.apply_updates(params, upd), state

  history = []
  for _ in range(steps):
    params, state = step(params, state)
    history.append(params["weights"])
  return params, history


@pytest.mark.slow
def test_learned_weights_do_not_collapse():
  cfg = bev.BEVLossConfig(num_classes=2)
  mask = np.ones(2048, bool)

  def ours(w, q_pred, q, cls):
    return bev.prediction_loss(cfg, {"weights": w}, q_pred, q, cls, mask)[0]

  params, history = _train_toy(ours, bev.init_params(cfg)["weights"])
  traj = [bev.loss_weights(cfg, w) for w in history]
  alpha = np.array([np.concatenate([t["alpha"], t["alpha_theta"][None]]) for t in traj])
  delta = np.array([t["delta"] for t in traj])
  beta = np.array([t["beta"] for t in traj])
  # Bounded away from zero over the whole run (they start at 1).
  assert alpha.min() > 0.5 and delta.min() > 2 * cfg.delta_floor and beta.min() > 0.1
  # ... and fitted to the data: precision ordered like 1 / sigma^2, noisier class weighted less.
  _, _, _, sigma = _toy_problem()
  final = alpha[-1, :6]
  # Maximum likelihood: class precisions alpha_p beta_c = 1 / sigma_c^2 with sigma_1 = 3 sigma_0
  # and geometric mean beta 1 give beta = (3, 1/3) and alpha_p = 1 / (3 sigma_p^2).
  np.testing.assert_allclose(final, 1 / (3 * sigma**2), rtol=0.3)
  assert beta[-1, 0] > 2 * beta[-1, 1]
  np.testing.assert_allclose(np.prod(beta[-1]), 1.0, rtol=1e-5)  # geometric mean 1

  # The naive parametrisation (eq. 7 minimised over positive weights, no normaliser) collapses.
  def naive(w, q_pred, q, cls):
    alpha = jnp.exp(w["s_alpha"])
    delta = jax.nn.softplus(w["d_delta"]) + 1e-3
    beta = jnp.exp(w["b_beta"])[cls]
    hub = bev.huber(q_pred[:, :6] - q[:, :6], delta)
    lt = bev.theta_loss(q_pred[:, 6], q[:, 6])
    return jnp.mean(beta * (jnp.sum(alpha[:6] * hub, -1) + alpha[6] * lt))

  w0 = {"s_alpha": jnp.zeros(7), "d_delta": jnp.full(6, 0.5413), "b_beta": jnp.zeros(2)}
  _, hist = _train_toy(naive, w0)
  for key in ("s_alpha", "b_beta"):  # every weight falls, and is still falling at the end
    w = np.exp(np.array([h[key] for h in hist]))
    assert np.all(w[-1] < 0.3) and np.all(w[-1] < w[len(w) // 2]), (key, w[-1])


@pytest.mark.slow
def test_dual_ascent_raises_xi_where_boxes_overlap():
  boxes, cls = _overlapping_frame()
  boxes, cls, mask = boxes[None], cls[None], np.ones((1, 5), bool)
  gt = boxes.copy()
  cfg = bev.BEVLossConfig(num_classes=3, xi_lr=0.5, xi_max=1.2)
  params = {"model": {"boxes": jnp.asarray(boxes, jnp.float32)}, "loss": bev.init_params(cfg)}

  @jax.jit
  def loss(p):
    return bev.total_loss(cfg, p["loss"], p["model"]["boxes"], gt, cls, mask,
                          p["model"]["boxes"])[0]

  grads = jax.jit(jax.grad(loss))(params)
  assert float(grads["loss"]["xi"][0, 0]) > 0  # overlaps: the loss grows with |xi|
  moves = {}
  for mode in ("dual", "minimise", "fixed"):
    tx = bev.optimizer(dataclasses.replace(cfg, penalty=mode), optax.sgd(1e-3))
    upd, _ = tx.update(grads, tx.init(params), params)
    new = optax.apply_updates(params, upd)
    moves[mode] = np.asarray(new["loss"]["xi"] - params["loss"]["xi"])
    # The model always descends: the overlap penalty pushes the boxes apart.
    assert float(loss(dict(new, loss=params["loss"]))) < float(loss(params))
    if mode == "dual":
      assert np.all(np.asarray(new["loss"]["xi"]) <= 1.2 + 1e-6)  # projected
  # The class pairs (upper triangle) of the pairs that overlap.
  inter = np.asarray(_inter_matrix(boxes[0], boxes[0]))
  used = np.zeros((3, 3), bool)
  for i in range(5):
    for j in range(i + 1, 5):
      if inter[i, j] > 0:
        used[min(cls[0, i], cls[0, j]), max(cls[0, i], cls[0, j])] = True
  assert used.sum() >= 3
  assert np.all(moves["dual"][used] > 0) and np.all(moves["minimise"][used] < 0)
  assert np.all(moves["fixed"] == 0)
  assert np.all(moves["dual"][~used] == 0)  # no overlap, no gradient (lower triangle unused)


@pytest.mark.slow
def test_min_max_keeps_the_multiplier_growing_until_overlap_goes():
  """Two boxes whose targets overlap: dual ascent ends with less overlap than minimising xi."""
  gt = np.array([[_box(0.0, 10.0, 2.0, 4.0, 0.0), _box(1.6, 10.0, 2.0, 4.0, 0.0)]])
  cls, mask = np.zeros((1, 2), int), np.ones((1, 2), bool)
  out = {}
  for mode in ("dual", "minimise"):
    cfg = bev.BEVLossConfig(num_classes=1, penalty=mode, xi_lr=0.2, xi_max=5.0,
                            learn_weights=False)
    params = {"model": {"boxes": jnp.asarray(gt, jnp.float32)}, "loss": bev.init_params(cfg)}
    tx = bev.optimizer(cfg, optax.sgd(0.02))
    state = tx.init(params)

    @jax.jit
    def step(params, state):
      def loss(p):
        return bev.total_loss(cfg, p["loss"], p["model"]["boxes"], gt, cls, mask,
                              p["model"]["boxes"])
      (_, aux), g = jax.value_and_grad(loss, has_aux=True)(params)
      upd, state = tx.update(g, state, params)
      return optax.apply_updates(params, upd), state, aux

    for _ in range(200):
      params, state, aux = step(params, state)
    out[mode] = (float(params["loss"]["xi"][0, 0]), float(aux["overlap_area"]))
  assert out["dual"][0] > 2.0 and out["minimise"][0] < 0.5
  assert out["dual"][1] < 0.5 * out["minimise"][1]


def test_config_errors_name_the_key():
  with pytest.raises(ValueError, match="loss.penalty"):
    bev.BEVLossConfig(penalty="max")
  with pytest.raises(ValueError, match="loss.delta_init"):
    bev.BEVLossConfig(delta_init=0.01, delta_floor=0.05)
  with pytest.raises(ValueError, match="loss.pair_budget"):
    dataclasses.replace(bev.BEVLossConfig(), pair_budget=-1)


def test_init_values():
  cfg = bev.BEVLossConfig(num_classes=4, alpha_init=2.0, delta_init=0.5, xi_init=1.5)
  w = bev.loss_weights(cfg, bev.init_params(cfg)["weights"])
  np.testing.assert_allclose(w["alpha"], 2.0, rtol=1e-5)
  np.testing.assert_allclose(w["alpha_theta"], 2.0, rtol=1e-5)
  np.testing.assert_allclose(w["delta"], 0.5, rtol=1e-5)
  np.testing.assert_allclose(w["beta"], 1.0)
  assert bev.init_params(cfg)["xi"].shape == (4, 4)
  assert math.isclose(float(bev.init_params(cfg)["xi"][0, 0]), 1.5)
