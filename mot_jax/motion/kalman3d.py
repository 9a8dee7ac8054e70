"""AB3DMOT's constant-velocity 3D Kalman filter as a motion model (the 3D baseline).

AB3DMOT (Weng et al. 2020, ``AB3DMOT_libs/kalman_filter.py`` and ``model.py``): state
(x, y, z, theta, l, w, h, vx, vy, vz), observation the first seven, F = constant velocity on
the centre only, and filterpy's defaults scaled as AB3DMOT does: P0 = 10 I with 10 * 1000 on
the velocities, Q = I with 0.01 on the velocities, R = I (all variances, metres and radians).
Orientation correction before each update: if the (wrapped) predicted heading differs from the
detection's by more than 90 degrees (and less than 270) it is flipped by pi, and a remaining
difference of 270 degrees or more is removed by a full turn; headings are wrapped to
[-pi, pi) after every predict and update.

Boxes here are the tracker's 3D layout (x, y, z, h, w, l, ry) (:mod:`mot_jax.boxes3d`); the
filter is the same, its components reordered. F, H, Q, R and P0 couple each observed
coordinate only with its own velocity (x, y, z) or with nothing (h, w, l, ry), and P0 is
diagonal, so the 10 x 10 covariance stays block-diagonal forever: three 2 x 2 blocks
(position, velocity) and four scalars. We carry the blocks as (p_pp, p_pv, p_vv) per
component (zero velocity terms for h, w, l, ry) and predict / update in closed form, as
:mod:`mot_jax.motion.kalman` does in 2D: the same numbers as the full filter (tested against a
NumPy transcription of it), elementwise. The per-track state is one [5, 7] array (rows:
position, velocity, p_pp, p_pv, p_vv; columns: x, y, z, h, w, l, ry). ``ctx`` is ignored.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from mot_jax import registry
from mot_jax.contracts import MotionModel
from mot_jax.errors import ConfigError

HAS_VELOCITY = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)  # x, y, z move; h, w, l, ry are constant
RY = 6  # column of the heading


@dataclasses.dataclass(frozen=True)
class Kalman3DConfig:
  """AB3DMOT's noise settings (variances)."""
  init_var: float = 10.0  # P0 of the observed components (filterpy's I, times 10)
  init_velocity_var: float = 10000.0  # P0 of the velocities (I * 1000, times 10)
  process_var: float = 1.0  # Q of the observed components (filterpy's I)
  process_velocity_var: float = 0.01  # Q of the velocities
  measurement_var: float = 1.0  # R (filterpy's I)

  def __post_init__(self):
    for f in dataclasses.fields(self):
      v = getattr(self, f.name)
      positive = f.name == "measurement_var"  # R > 0 keeps the innovation invertible
      if not (v > 0 if positive else v >= 0):
        raise ConfigError(f"kalman3d.{f.name} must be {'> 0' if positive else '>= 0'} (a "
                         f"variance), got {v!r}")


def _params(cfg: Kalman3DConfig):
  return {k: jnp.float32(v) for k, v in dataclasses.asdict(cfg).items()}


def wrap_angle(theta, xp=jnp):
  """theta mapped to [-pi, pi) (xp=np on the host)."""
  return xp.mod(theta + math.pi, 2 * math.pi) - math.pi


def orientation_correction(theta_pred, theta_obs, xp=jnp):
  """AB3DMOT's heading fix: the predicted heading brought within 90 degrees of the detection.

  Returns:
    (corrected predicted heading, wrapped observed heading).
  """
  theta_pred, theta_obs = wrap_angle(theta_pred, xp), wrap_angle(theta_obs, xp)
  diff = xp.abs(theta_obs - theta_pred)
  flip = (diff > math.pi / 2) & (diff < 1.5 * math.pi)
  theta_pred = xp.where(flip, wrap_angle(theta_pred + math.pi, xp), theta_pred)
  turn = xp.abs(theta_obs - theta_pred) >= 1.5 * math.pi
  theta_pred = theta_pred + xp.where(turn, xp.where(theta_obs > 0, 2 * math.pi, -2 * math.pi),
                                     0.0)
  return theta_pred, theta_obs


def init(params, box, score, ctx):
  """New track on a detection (x, y, z, h, w, l, ry): zero velocity, AB3DMOT's prior."""
  del score, ctx
  dtype = params["init_var"].dtype  # float32 (float64 in the tests' x64 comparison)
  box = jnp.asarray(box, dtype)
  box = box.at[RY].set(wrap_angle(box[RY]))
  has_vel = jnp.asarray(HAS_VELOCITY, dtype)
  return jnp.stack([box, jnp.zeros(7, dtype), jnp.full(7, params["init_var"]),
                    jnp.zeros(7, dtype), has_vel * params["init_velocity_var"]])


def predict(params, mstate, ctx):
  """One constant-velocity step; returns (state, predicted box, its 1-sigma innovation spread)."""
  del ctx
  pos, vel, p_pp, p_pv, p_vv = mstate
  has_vel = jnp.asarray(HAS_VELOCITY, mstate.dtype)
  pos = pos + vel
  pos = pos.at[RY].set(wrap_angle(pos[RY]))
  p_pp = p_pp + 2 * p_pv + p_vv + params["process_var"]
  p_pv = p_pv + p_vv
  p_vv = p_vv + has_vel * params["process_velocity_var"]
  spread = jnp.sqrt(p_pp + params["measurement_var"])
  return jnp.stack([pos, vel, p_pp, p_pv, p_vv]), pos, spread


def update(params, mstate, box, score, matched, ctx):
  """Kalman correction with the matched detection (after the orientation correction);
  unmatched tracks keep the prediction."""
  del score, ctx
  pos, vel, p_pp, p_pv, p_vv = mstate
  box = jnp.asarray(box, mstate.dtype)
  theta_pred, theta_obs = orientation_correction(pos[RY], box[RY])
  pos = pos.at[RY].set(theta_pred)
  obs = box.at[RY].set(theta_obs)
  s = p_pp + params["measurement_var"]
  k_p, k_v = p_pp / s, p_pv / s  # gain of each 2 x 2 block (scalar blocks: k_v = 0)
  innovation = obs - pos
  new_pos = pos + k_p * innovation
  new_pos = new_pos.at[RY].set(wrap_angle(new_pos[RY]))
  new = jnp.stack([new_pos, vel + k_v * innovation, p_pp - k_p * p_pp, p_pv - k_p * p_pv,
                   p_vv - k_v * p_pv])
  return jnp.where(matched, new, mstate)


def output(params, mstate):
  """The filtered box (x, y, z, h, w, l, ry): the posterior after an update."""
  del params
  return mstate[0]


def report(params, mstate, ctx):
  """[14]: the predicted box and the gain of each component (state-only: R is constant), from
  which :func:`output_host` gives the posterior of any detection."""
  del ctx
  p_pp = mstate[2]
  return jnp.concatenate([mstate[0], p_pp / (p_pp + params["measurement_var"])])


def output_host(rep, box):
  """NumPy: posterior boxes [M, 7] of M (slot, detection) pairs from their slots'
  :func:`report` rows [M, 14] and the detections [M, 7]: ``output(update(...))``, with the
  same orientation correction and wrap."""
  pos, k = rep[:, :7].copy(), rep[:, 7:]
  obs = np.array(box, np.float32)
  pos[:, RY], obs[:, RY] = orientation_correction(pos[:, RY], obs[:, RY], np)
  post = pos + k * (obs - pos)
  post[:, RY] = wrap_angle(post[:, RY], np)
  return post


def make_kalman3d_motion_model(config: Kalman3DConfig = Kalman3DConfig()) -> MotionModel:
  """The AB3DMOT filter as a :class:`MotionModel` on B = 7 boxes."""
  return MotionModel(name="kalman3d", params=_params(config), init=init, predict=predict,
                     update=update, output=output, report=report, output_host=output_host)


registry.register(registry.PartSpec(
    kind="motion", name="kalman3d", settings=Kalman3DConfig, geometries=("box3d",),
    build=lambda settings, ctx: make_kalman3d_motion_model(settings),
    doc="AB3DMOT's constant-velocity 3D Kalman filter"))
