"""The BEV extension's losses (paper Sec. III-E/F): eq. 7-8 prediction loss, eq. 9 overlap
penalty, eq. 10 total, and the min-max of eq. 11.

Eq. 7, per object i of class c_i, with p in (C, S) = (x, y, z, h, w, l)::

    beta_c * ( sum_p alpha_p * Huber_{delta_p}(p_pred - p_gt) + alpha_theta * L_theta )
    L_theta = 0.5 * (1 - cos(theta_gt - theta_pred))                                (eq. 8)

Learnable weights that do not collapse. Minimising eq. 7 over its own weights drives alpha and
beta to 0 (and delta to 0: a smaller Huber margin is a smaller loss). We read eq. 7 as the
data term of a negative log-likelihood and add the normaliser that makes it one, so alpha, beta
and delta are fitted by maximum likelihood (``learn_weights=True``):

* position/size p: residual r ~ a Huber density with precision a = alpha_p * beta_c and margin
  delta_p, i.e. ``-log p(r) = a * Huber_delta(r) - 0.5 log a + log Z(delta sqrt(a))`` with
  ``Z(u) = sqrt(2 pi) erf(u / sqrt 2) + 2 exp(-u^2 / 2) / u`` (the integral of exp(-Huber_u)).
  a -> 0 or delta -> 0 sends the normaliser to +inf, so neither can collapse; for a large
  margin this is Kendall et al.'s uncertainty weighting ``a r^2 / 2 - 0.5 log a``.
* theta: a von Mises density with concentration kappa = alpha_theta * beta_c / 2, i.e.
  ``alpha_theta beta_c L_theta + log(2 pi) + log I0e(kappa)`` (I0e: the scaled Bessel function).
  kappa -> 0 only if the predicted headings carry no information (uniform residuals).

The normaliser depends on the weights only, so the gradient reaching the model is exactly
eq. 7's. Parametrisation: alpha = alpha_max * sigmoid(s) (positive; capped so that a
parameter the model predicts exactly, like KITTI's constant box sizes, cannot push its
precision to infinity), delta = softplus(d) + delta_floor (the ML margin may tend to 0 when
residuals are Laplace-like: the floor bounds it), beta_c = exp(b_c - mean(b)) (geometric mean
1: the overall precision scale lives in alpha, beta holds the relative class weights; without
the constraint alpha * beta has a flat direction). ``learn_weights=False`` is eq. 7 with
alpha = beta = 1 and delta = delta_init, no normaliser. tests/test_bev_loss.py trains a toy
problem for hundreds of steps and checks that the weights stay bounded away from zero (and
that the naive parametrisation does collapse).

Eq. 9 over the predicted boxes of each frame (pairs i < j, padded objects masked)::

    I = sum_{i<j} (1 + xi^2_{c_i, c_j}) * area(BEV_i ∩ BEV_j)

with the differentiable polygon intersection of :mod:`mot_jax.boxes3d`; xi is a symmetric
[C, C] matrix (its upper triangle is used). The constraint "no BEV overlap" does not hold
for every true box: KITTI's gt boxes of the same frame overlap by more than 0.01 m^2 in 9 of
88,725 pairs of train.seqmap and in 941 of 64,300 (1.5 %) of val.seqmap (738 of them
Pedestrian-Pedestrian), and eq. 9 as written pushes those correct predictions apart too (with
a multiplier that a dual ascent keeps raising while they persist). ``penalty_reference="gt"``
charges only the overlap beyond the true boxes' own, max(0, area(pred_i ∩ pred_j) -
area(gt_i ∩ gt_j)), which the true boxes satisfy (an ablation; the default is the paper's
"zero").

Eq. 10: L = LOSS_pred + penalty_weight * I, both divided by the number of predicted objects
(the paper's sums, made independent of the batch).

Eq. 11 reads (1 + xi^2) as a Lagrange multiplier, which it is only if xi is MAXIMISED while
the model is minimised: plain minimisation sends xi to 0 (dI/dxi = 2 xi area >= 0). The min-max
is one gradient of L with separate signs per parameter group: :func:`optimizer` descends on the
model and the loss weights and ascends on xi (:func:`dual_ascent`, projected to |xi| <= xi_max:
while overlaps persist the multiplier grows, geometrically since dI/dxi is proportional to
xi). ``penalty`` selects "dual" (that), "fixed" (xi constant: the ablation), "minimise" (xi
descends with the model: eq. 10 taken literally) or "none" (no eq. 9 term).

Pair budget. A frame of K objects has K (K - 1) / 2 pairs, and most of them are far apart
(KITTI train windows: 0.55 pairs per frame whose BEV bounding circles overlap, at most 6). The
clipping runs only on the ``pair_budget`` pairs of a call (in training: of one scene window,
all its frames) whose bounding circles overlap most; other pairs cannot intersect. Candidates
beyond the budget are counted in the stats ("pairs_dropped").
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.scipy.special import erf, i0e

from mot_jax import boxes3d
from mot_jax.motion.lstm import huber
from mot_jax.errors import InputError

PARAM_NAMES = ("x", "y", "z", "h", "w", "l")  # p in (C, S) of eq. 7; theta (ry) is separate
PENALTY_MODES = ("none", "fixed", "dual", "minimise")


@dataclasses.dataclass(frozen=True)
class BEVLossConfig:
  """Eq. 7-11 settings (see the module docstring)."""
  num_classes: int = 7
  learn_weights: bool = True  # False: alpha = beta = 1, delta = delta_init, no normaliser
  alpha_init: float = 1.0
  alpha_max: float = 1e4
  delta_init: float = 1.0  # Huber margin at init, in the units of the residuals
  delta_floor: float = 0.05
  penalty: str = "dual"  # one of PENALTY_MODES
  penalty_weight: float = 1.0  # eq. 10 adds I with weight 1
  xi_init: float = 1.0  # xi = 0 is a stationary point of the ascent: start away from it
  xi_max: float = 10.0  # projection of the dual ascent: multiplier <= 1 + xi_max^2
  # Step size of the ascent ("dual") or descent ("minimise") on xi. dI/dxi = 2 xi I, so with
  # KITTI's ~1e-3 m^2 of predicted overlap per object a step of 1 multiplies xi by ~1.003.
  xi_lr: float = 1.0
  pair_budget: int = 32  # pairs per call (scene window) whose overlap is computed; 0 = all
  # "zero": eq. 9 as written (any predicted overlap costs); "gt": only the overlap beyond the
  # true boxes' own (some KITTI gt boxes overlap, see the module docstring).
  penalty_reference: str = "zero"

  def __post_init__(self):
    if self.num_classes < 1:
      raise InputError(f"loss.num_classes must be >= 1, got {self.num_classes}")
    if not 0 < self.alpha_init < self.alpha_max:
      raise InputError(f"loss.alpha_init must be in (0, loss.alpha_max={self.alpha_max}), got "
                       f"{self.alpha_init}")
    if not self.delta_floor > 0:
      raise InputError(f"loss.delta_floor must be > 0, got {self.delta_floor}")
    if not self.delta_init > self.delta_floor:
      raise InputError(f"loss.delta_init must be > loss.delta_floor={self.delta_floor}, got "
                       f"{self.delta_init}")
    if self.penalty not in PENALTY_MODES:
      raise InputError(f"loss.penalty must be one of {PENALTY_MODES}, got {self.penalty!r}")
    if self.penalty_weight < 0:
      raise InputError(f"loss.penalty_weight must be >= 0, got {self.penalty_weight}")
    if not self.xi_max > 0 or self.xi_lr < 0:
      raise InputError(f"loss.xi_max must be > 0 and loss.xi_lr >= 0, got {self.xi_max}, "
                       f"{self.xi_lr}")
    if self.penalty_reference not in ("zero", "gt"):
      raise InputError(f"loss.penalty_reference must be 'zero' or 'gt', got "
                       f"{self.penalty_reference!r}")
    if self.pair_budget < 0:
      raise InputError(f"loss.pair_budget must be >= 0 (0 = all pairs), got "
                       f"{self.pair_budget}")


def init_params(cfg: BEVLossConfig) -> dict:
  """The loss's learnable parameters.

  Returns:
    {"weights": {"s_alpha": [7] (x, y, z, h, w, l, theta), "d_delta": [6], "b_beta": [C]},
     "xi": [C, C]}: unconstrained values, see :func:`loss_weights`.
  """
  s = math.log(cfg.alpha_init / (cfg.alpha_max - cfg.alpha_init))  # sigmoid^-1(init / max)
  d = math.log(math.expm1(cfg.delta_init - cfg.delta_floor))  # softplus^-1
  c = cfg.num_classes
  return {"weights": {"s_alpha": jnp.full((7,), s, jnp.float32),
                      "d_delta": jnp.full((6,), d, jnp.float32),
                      "b_beta": jnp.zeros((c,), jnp.float32)},
          "xi": jnp.full((c, c), cfg.xi_init, jnp.float32)}


def loss_weights(cfg: BEVLossConfig, weights: dict) -> dict:
  """Constrained weights from the unconstrained ones.

  Returns:
    {"alpha": [6], "alpha_theta": [], "delta": [6], "beta": [C]}.
  """
  if not cfg.learn_weights:
    dtype = weights["s_alpha"].dtype
    return {"alpha": jnp.ones(6, dtype), "alpha_theta": jnp.ones((), dtype),
            "delta": jnp.full(6, cfg.delta_init, dtype),
            "beta": jnp.ones(cfg.num_classes, dtype)}
  alpha = cfg.alpha_max * jax.nn.sigmoid(weights["s_alpha"])
  b = weights["b_beta"]
  return {"alpha": alpha[:6], "alpha_theta": alpha[6],
          "delta": jax.nn.softplus(weights["d_delta"]) + cfg.delta_floor,
          "beta": jnp.exp(b - jnp.mean(b))}


def theta_loss(theta_pred, theta_gt):
  """Eq. 8: 0.5 (1 - cos(theta_gt - theta_pred)); periodic, so pi and -pi agree."""
  return 0.5 * (1.0 - jnp.cos(theta_gt - theta_pred))


def _log_huber_normaliser(u):
  """log of the integral of exp(-Huber_u(x)) over x (u > 0)."""
  return jnp.log(math.sqrt(2 * math.pi) * erf(u / math.sqrt(2)) + 2 * jnp.exp(-0.5 * u * u) / u)


def prediction_loss(cfg: BEVLossConfig, params: dict, q_pred, q_gt, cls, mask, scale=None):
  """Eq. 7 (with the maximum-likelihood normaliser when the weights are learnt), averaged.

  Args:
    cfg: loss settings.
    params: :func:`init_params` structure (only "weights" is used).
    q_pred, q_gt: [..., 7] predicted and true (x, y, z, h, w, l, ry): boxes or per-frame
      deltas (the residual is the same); ry in radians.
    cls: [...] int class of each object (0..C-1).
    mask: [...] bool, the objects that count.
    scale: optional [6] divisor of the six position/size residuals (normalised units, where
      delta lives); theta stays in radians.

  Returns:
    (mean loss over the masked objects [], aux dict of [] arrays: "eq7" (data term),
    "normaliser", "huber_<p>" and "l_theta" (unweighted means)).
  """
  w = loss_weights(cfg, params["weights"])
  r = q_pred[..., :6] - q_gt[..., :6]
  if scale is not None:
    r = r / jnp.asarray(scale, r.dtype)
  hub = huber(r, w["delta"])  # [..., 6]
  l_theta = theta_loss(q_pred[..., 6], q_gt[..., 6])
  beta = w["beta"][cls]
  data = beta * (jnp.sum(w["alpha"] * hub, axis=-1) + w["alpha_theta"] * l_theta)
  if cfg.learn_weights:
    prec = w["alpha"] * beta[..., None]  # [..., 6]
    kappa = 0.5 * w["alpha_theta"] * beta
    norm = (jnp.sum(-0.5 * jnp.log(prec) + _log_huber_normaliser(w["delta"] * jnp.sqrt(prec)),
                    axis=-1) + math.log(2 * math.pi) + jnp.log(i0e(kappa)))
  else:
    norm = jnp.zeros_like(data)
  weight = mask.astype(data.dtype)
  denom = jnp.maximum(jnp.sum(weight), 1.0)

  def mean(v):
    return jnp.sum(v * weight) / denom

  aux = {"eq7": mean(data), "normaliser": mean(norm), "l_theta": mean(l_theta)}
  for j, name in enumerate(PARAM_NAMES):
    aux[f"huber_{name}"] = mean(hub[..., j])
  return mean(data + norm), aux


def symmetric_xi(xi):
  """xi [C, C] -> its symmetric version (upper triangle mirrored)."""
  return jnp.triu(xi) + jnp.triu(xi, 1).T


def overlap_penalty(cfg: BEVLossConfig, xi, boxes, cls, mask, ref_boxes=None):
  """Eq. 9 summed over frames: sum_{i<j} (1 + xi^2_{c_i c_j}) area(BEV_i ∩ BEV_j).

  Args:
    cfg: loss settings (``pair_budget``: the pairs of this call whose overlap is computed).
    xi: [C, C] class-pair parameters.
    boxes: [F, K, 7] predicted boxes (x, y, z, h, w, l, ry), metres, K objects per frame.
    cls: [F, K] int classes.
    mask: [F, K] bool, the objects present in each frame.
    ref_boxes: optional [F, K, 7] true boxes: each pair then pays only for the overlap beyond
      that of its true boxes, max(0, area_pred - area_true) (``penalty_reference="gt"``).

  Returns:
    (I [] summed over frames, stats dict of [] arrays: "overlap_area" (sum of intersection
    areas of the predicted boxes, m^2), "overlapping_pairs" (pairs with area > 0), "pairs"
    (valid pairs), "pairs_dropped" (candidate pairs beyond the budget), "penalised_area" (the
    area that eq. 9 charges: the overlap, or its excess over the true boxes')).
  """
  f, k = boxes.shape[:2]
  ii, jj = np.triu_indices(k, 1)
  q = len(ii)
  pair_ok = mask[:, ii] & mask[:, jj]  # [F, Q]
  budget = cfg.pair_budget
  flat_boxes = jnp.asarray(boxes).reshape(f * k, 7)
  flat_cls = jnp.asarray(cls).reshape(f * k)
  if budget and budget < f * q:
    cand = _candidates(boxes, ii, jj, pair_ok).reshape(-1)  # [F * Q]
    score = jnp.where(cand, _circle_overlap(boxes, ii, jj).reshape(-1), -jnp.inf)
    _, sel = jax.lax.top_k(score, budget)  # the pairs whose bounding circles overlap most
    ok = cand[sel]
    dropped = jnp.sum(cand) - jnp.sum(ok)
    frame, pair = sel // q, sel % q
    ia = frame * k + jnp.asarray(ii)[pair]
    ib = frame * k + jnp.asarray(jj)[pair]
  else:
    offset = (np.arange(f) * k)[:, None]
    ia, ib = (offset + ii[None]).reshape(-1), (offset + jj[None]).reshape(-1)
    ok, dropped = pair_ok.reshape(-1), jnp.zeros((), jnp.int32)
  area = jnp.where(ok, boxes3d.bev_intersection(flat_boxes[ia], flat_boxes[ib]), 0.0)
  charged = area
  if ref_boxes is not None:
    ref = jax.lax.stop_gradient(jnp.asarray(ref_boxes).reshape(f * k, 7))
    charged = jnp.maximum(area - boxes3d.bev_intersection(ref[ia], ref[ib]), 0.0)
  xs = symmetric_xi(xi)
  mult = 1.0 + jnp.square(xs[flat_cls[ia], flat_cls[ib]])
  stats = {"overlap_area": jnp.sum(area), "overlapping_pairs": jnp.sum(area > 0),
           "pairs": jnp.sum(pair_ok), "pairs_dropped": dropped,
           "penalised_area": jnp.sum(charged)}
  return jnp.sum(mult * charged), stats


def _circle_overlap(boxes, ii, jj):
  """(r_i + r_j)^2 - d_ij^2 of the BEV bounding circles, [F, Q] (> 0: they overlap)."""
  bx = jax.lax.stop_gradient(boxes)
  radius = 0.5 * jnp.sqrt(jnp.square(bx[..., 4]) + jnp.square(bx[..., 5]))  # [F, K]
  centre = bx[..., jnp.array([0, 2])]
  d2 = jnp.sum(jnp.square(centre[:, ii] - centre[:, jj]), axis=-1)
  return jnp.square(radius[:, ii] + radius[:, jj]) - d2


def _candidates(boxes, ii, jj, pair_ok):
  """Valid pairs whose bounding circles overlap (only these can intersect), [F, Q]."""
  return pair_ok & (_circle_overlap(boxes, ii, jj) > 0)


def total_loss(cfg: BEVLossConfig, params: dict, q_pred, q_gt, cls, mask, boxes_pred,
               scale=None, boxes_true=None):
  """Eq. 10: the eq. 7 loss plus penalty_weight x the eq. 9 penalty, per predicted object.

  Args:
    cfg, params: see :func:`prediction_loss` (``params["xi"]`` feeds eq. 9).
    q_pred, q_gt: [..., F, K, 7] regression outputs and targets (see :func:`prediction_loss`).
    cls, mask: [..., F, K] classes and the objects that count, per frame.
    boxes_pred: [..., F, K, 7] the predicted boxes in metres, for eq. 9. Leading dimensions
      are groups (scene windows) with a pair budget each.
    scale: optional [6] residual divisor (see :func:`prediction_loss`).
    boxes_true: [..., F, K, 7] the true boxes; used (and required) when
      ``penalty_reference == "gt"``.

  Returns:
    (total [], aux: :func:`prediction_loss`'s, plus "loss_pred", "penalty" (I / N) and the
    eq. 9 stats summed over groups; with penalty "none" the penalty is measured, not added).
  """
  pred, aux = prediction_loss(cfg, params, q_pred, q_gt, cls, mask, scale)
  n = jnp.maximum(jnp.sum(mask), 1).astype(pred.dtype)
  f, k = boxes_pred.shape[-3:-1]
  pen_fn = functools.partial(overlap_penalty, cfg, params["xi"])
  args = [boxes_pred.reshape((-1, f, k, 7)), cls.reshape((-1, f, k)), mask.reshape((-1, f, k))]
  if cfg.penalty_reference == "gt":
    if boxes_true is None:
      raise InputError("loss.penalty_reference='gt' needs the true boxes (boxes_true)")
    args.append(jnp.asarray(boxes_true).reshape((-1, f, k, 7)))
  pen, stats = jax.vmap(pen_fn)(*args)
  pen = jnp.sum(pen)
  stats = {key: jnp.sum(v) for key, v in stats.items()}
  if cfg.penalty == "none":
    pen = jax.lax.stop_gradient(pen)
    total = pred
  else:
    total = pred + cfg.penalty_weight * pen / n
  aux.update(stats)
  aux.update({"loss_pred": pred, "penalty": pen / n})
  return total, aux


def dual_ascent(learning_rate: float, max_abs: float | None = None
                ) -> optax.GradientTransformation:
  """Projected gradient ASCENT: params + lr * grad, clipped to |params| <= max_abs.

  The gradient is that of the loss being minimised elsewhere; used for xi (eq. 11).
  """

  def init(params):
    del params
    return optax.EmptyState()

  def update(updates, state, params=None):
    if params is None:
      raise InputError("dual_ascent needs params (for its projection)")

    def step(g, p):
      new = p + learning_rate * g
      if max_abs is not None:
        new = jnp.clip(new, -max_abs, max_abs)
      return new - p

    return jax.tree.map(step, updates, params), state

  return optax.GradientTransformation(init, update)


def xi_transform(cfg: BEVLossConfig) -> optax.GradientTransformation:
  """The update rule of xi for the config's penalty mode."""
  if cfg.penalty == "dual":
    return dual_ascent(cfg.xi_lr, cfg.xi_max)
  if cfg.penalty == "minimise":
    return optax.sgd(cfg.xi_lr)
  return optax.set_to_zero()  # "fixed", "none"


def param_labels(params: dict) -> dict:
  """Labels for :func:`optimizer` of a {"model": ..., "loss": init_params(...)} pytree."""
  return {"model": jax.tree.map(lambda _: "model", params["model"]),
          "loss": {"weights": jax.tree.map(lambda _: "weights", params["loss"]["weights"]),
                   "xi": "xi"}}


def optimizer(cfg: BEVLossConfig, model_tx: optax.GradientTransformation,
              weights_tx: optax.GradientTransformation | None = None
              ) -> optax.GradientTransformation:
  """The min-max of eq. 10-11 on {"model": model params, "loss": init_params(cfg)}.

  One gradient of the total loss; ``model_tx`` descends on the model, ``weights_tx`` (default:
  the same) on the loss weights alpha, beta, delta (frozen when ``learn_weights`` is False),
  and :func:`xi_transform` moves xi (ascent for "dual").
  """
  weights_tx = model_tx if weights_tx is None else weights_tx
  if not cfg.learn_weights:
    weights_tx = optax.set_to_zero()
  return optax.multi_transform({"model": model_tx, "weights": weights_tx,
                                "xi": xi_transform(cfg)}, param_labels)
