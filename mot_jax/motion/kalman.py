"""Constant-velocity Kalman motion model (the paper's "Kalman Filter (Ours)" baseline).

Deep SORT's filter: state (cx, cy, a, h, vcx, vcy, va, vh) with a = w / h, observation
(cx, cy, a, h), process and observation noise proportional to the box height, so the filter is
scale-free. Written for one track; the tracker vmaps it over slots (see `motion/base.py`).

F, H, Q and R of this model couple each observed coordinate only with its own velocity, and the
initial covariance is diagonal, so the 8x8 covariance stays block-diagonal in four 2x2 blocks
(position_i, velocity_i) forever. We therefore carry the four blocks as (p_pp, p_pv, p_vv) and
do the predict/update in closed form: the same numbers as the 8x8 filter (tested against it),
elementwise instead of a batched Cholesky, which keeps a frame well inside its CPU budget.
The per-track state is one [5, 4] array (rows: position, velocity, p_pp, p_pv, p_vv; columns:
cx, cy, a, h): one buffer per track field keeps the fused tracker step to few XLA kernels.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from mot_jax import registry
from mot_jax.contracts import MotionModel
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
  std_weight_position: float = 1.0 / 20  # Deep SORT's defaults
  std_weight_velocity: float = 1.0 / 160
  std_aspect: float = 1e-2
  std_aspect_velocity: float = 1e-5
  std_aspect_measurement: float = 1e-1
  # Floor on the predicted box height (pixels) while coasting, so that a box shrinking on its
  # height velocity stays a box. Deep SORT has none (-inf here): its height may go negative
  # and the noise, which scales with the height, follows it (config kalman_deepsort).
  min_height: float = 1.0

  def __post_init__(self):
    # The measurement noise must be > 0 (else the innovation covariance is singular and every
    # box becomes NaN); the process noise may be 0.
    for name, value in dataclasses.asdict(self).items():
      if name == "min_height":
        if value != value or value == float("inf"):
          raise ConfigError(f"kalman.min_height must be a number or -inf, got {value!r}")
        continue
      positive = name in ("std_weight_position", "std_aspect_measurement")
      if not (value > 0 if positive else value >= 0):
        raise ConfigError(f"kalman.{name} must be {'> 0' if positive else '>= 0'} (a noise "
                         f"standard deviation), got {value!r}")


def _xyah(box):
  return jnp.stack([box[0], box[1], box[2] / box[3], box[3]])


def _cxcywh(z):
  return jnp.stack([z[0], z[1], z[2] * z[3], z[3]])


def filter_params(cfg: KalmanConfig) -> dict:
  """The filter's parameters (every ``kalman.*`` setting as a float32 scalar)."""
  return {k: jnp.float32(v) for k, v in dataclasses.asdict(cfg).items()}


def _pos_vel_std(params, h):
  sp, sv = params["std_weight_position"], params["std_weight_velocity"]
  pos = jnp.stack([sp * h, sp * h, params["std_aspect"], sp * h])
  vel = jnp.stack([sv * h, sv * h, params["std_aspect_velocity"], sv * h])
  return pos, vel


def _measurement_var(params, h):
  sp = params["std_weight_position"]
  return jnp.stack([sp * h, sp * h, params["std_aspect_measurement"], sp * h])**2


def init(params, box, score, ctx):
  """New track from a detection box (cx, cy, w, h): zero velocity, broad velocity prior."""
  del score, ctx
  z = _xyah(box)
  pos, vel = _pos_vel_std(params, z[3])
  # Deep SORT's initial spread: 2 sp h and 10 sv h, except the aspect ratio (1e-2, 1e-5).
  pos = (2 * pos).at[2].set(params["std_aspect"])
  vel = (10 * vel).at[2].set(params["std_aspect_velocity"])
  return _pack({"pos": z, "vel": jnp.zeros(4), "p_pp": pos**2, "p_pv": jnp.zeros(4),
                "p_vv": vel**2})


_FIELDS = ("pos", "vel", "p_pp", "p_pv", "p_vv")


def _pack(d):
  return jnp.stack([d[k] for k in _FIELDS])


def _unpack(x):
  return dict(zip(_FIELDS, x))


def _projected(params, mstate):
  return mstate["pos"], mstate["p_pp"] + _measurement_var(params, mstate["pos"][3])


def predict(params, mstate, ctx):
  """One constant-velocity step; returns the predicted box and its 1-sigma spread (pixels)."""
  del ctx
  mstate = _unpack(mstate)
  q_pos, q_vel = _pos_vel_std(params, mstate["pos"][3])
  pos = mstate["pos"] + mstate["vel"]
  pos = pos.at[3].set(jnp.maximum(pos[3], params["min_height"]))  # coasting boxes stay boxes
  p_pp = mstate["p_pp"] + 2 * mstate["p_pv"] + mstate["p_vv"] + q_pos**2
  p_pv = mstate["p_pv"] + mstate["p_vv"]
  p_vv = mstate["p_vv"] + q_vel**2
  new = {"pos": pos, "vel": mstate["vel"], "p_pp": p_pp, "p_pv": p_pv, "p_vv": p_vv}
  z, s = _projected(params, new)
  std = jnp.sqrt(s)
  spread = jnp.stack([std[0], std[1], z[2] * std[3] + z[3] * std[2], std[3]])
  return _pack(new), _cxcywh(z), spread


def update(params, mstate, box, score, matched, ctx):
  """Kalman correction with the matched box; unmatched tracks keep the prediction."""
  del score, ctx
  packed, mstate = mstate, _unpack(mstate)
  z, s = _projected(params, mstate)
  k_p, k_v = mstate["p_pp"] / s, mstate["p_pv"] / s  # gain of each 2x2 block
  innovation = _xyah(box) - z
  new = {"pos": mstate["pos"] + k_p * innovation, "vel": mstate["vel"] + k_v * innovation,
         "p_pp": mstate["p_pp"] - k_p * mstate["p_pp"],
         "p_pv": mstate["p_pv"] - k_p * mstate["p_pv"],
         "p_vv": mstate["p_vv"] - k_v * mstate["p_pv"]}
  return jnp.where(matched, _pack(new), packed)


def warp(params, mstate, m):
  """Camera-motion compensation of one track: the state carried from frame k-1 into frame k's
  pixels by the similarity ``m`` [2, 3] (:mod:`mot_jax.tracking.cmc`), before ``predict``.

  BoT-SORT's ``multi_gmc``: the centre goes to ``A c + t`` and its velocity to ``A v`` (``A =
  m[:, :2]`` = s R), the height and its velocity scale by s = sqrt(det A), the aspect ratio
  stays; the covariance goes to ``A P A^T``. This filter's cx and cy blocks are equal and
  uncorrelated (same noise, same gains), ``p I``, so ``A (p I) A^T = s^2 p I``: every cx / cy
  entry (position, cross, velocity) and every h entry scales by s^2, the aspect ratio's by 1,
  exactly the 8x8 result in the block layout. (A general affine would couple cx and cy; the
  estimators give similarities.)
  """
  del params
  x = _unpack(mstate)
  a = m[:, :2]
  s2 = jnp.abs(a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
  s = jnp.sqrt(s2)

  def move(v, shift):
    xy = jnp.stack([a[0, 0] * v[0] + a[0, 1] * v[1], a[1, 0] * v[0] + a[1, 1] * v[1]]) + shift
    return jnp.concatenate([xy, v[2:3], v[3:4] * s])

  g = jnp.stack([s2, s2, jnp.ones_like(s2), s2])
  return _pack({"pos": move(x["pos"], m[:, 2]), "vel": move(x["vel"], 0.0),
                "p_pp": x["p_pp"] * g, "p_pv": x["p_pv"] * g, "p_vv": x["p_vv"] * g})


def output(params, mstate):
  """The filtered box (cx, cy, w, h) after an update."""
  del params
  return _cxcywh(mstate[0])


def report(params, mstate, ctx):
  """[8]: the predicted observation z (cx, cy, a, h) and the gain k of each coordinate. The
  gain depends on the state only (the noise scales with the predicted height), so the
  posterior of any detection is z + k * (xyah(box) - z): :func:`output_host`."""
  del ctx
  mstate = _unpack(mstate)
  z, s = _projected(params, mstate)
  return jnp.concatenate([z, mstate["p_pp"] / s])


def output_host(rep, box):
  """NumPy: the posterior boxes (cx, cy, w, h) [M, 4] of M (slot, detection) pairs from their
  slots' :func:`report` rows [M, 8] and the detections [M, 4]: ``output(update(...))``."""
  z, k = rep[:, :4], rep[:, 4:]
  obs = np.array(box, np.float32)  # -> (cx, cy, a, h) in place: fewer NumPy calls than _xyah
  obs[:, 2] /= obs[:, 3]
  post = z + k * (obs - z)
  post[:, 2] *= post[:, 3]  # -> (cx, cy, w, h)
  return post


def mahalanobis(params, mstate, boxes, ctx):
  """[D]: squared Mahalanobis distances of boxes [D, 4] (cx, cy, w, h) to the predicted
  observation, over all four observed coordinates: Deep SORT's ``gating_distance`` (its
  ``only_position=False``). The projected covariance of this filter is diagonal (module
  docstring), so the distance is a sum of four squared, variance-scaled innovations."""
  del ctx
  z, s = _projected(params, _unpack(mstate))
  return squared_mahalanobis(z, s, boxes)


def projected_variance(params, mstate):
  """[4] the variance of the predicted observation (cx, cy, a, h), measurement noise included
  (the diagonal of the innovation covariance)."""
  return _projected(params, _unpack(mstate))[1]


def squared_mahalanobis(z, s, boxes):
  """[D]: sum over (cx, cy, a, h) of (obs - z)^2 / s for boxes [D, 4] (cx, cy, w, h)."""
  obs = jnp.stack([boxes[:, 0], boxes[:, 1], boxes[:, 2] / boxes[:, 3], boxes[:, 3]], axis=1)
  return jnp.sum(jnp.square(obs - z) / s, axis=1)


def make_kalman_motion_model(config: KalmanConfig = KalmanConfig()) -> MotionModel:
  return MotionModel(name="kalman", params=filter_params(config), init=init, predict=predict,
                     update=update, output=output, report=report, output_host=output_host,
                     mahalanobis=mahalanobis, warp=warp)


registry.register(registry.PartSpec(
    kind="motion", name="kalman", settings=KalmanConfig, geometries=("box2d",),
    build=lambda settings, ctx: make_kalman_motion_model(settings), warps=True,
    doc="Deep SORT's constant-velocity Kalman filter (the paper's Kalman baseline)"))
