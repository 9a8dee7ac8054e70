"""Constant-velocity Kalman filter on the box corners with noise in pixels (``motion=kalman_xyxy``).

The filter the SORT of Roboflow's ``trackers`` package uses by default (its
``XYXYStateEstimator``): state (x1, y1, x2, y2) and a velocity per corner coordinate,
observation (x1, y1, x2, y2), F the constant-velocity step, and noise that does not depend on
the box: process noise ``std_position**2`` / ``std_velocity**2`` per coordinate and frame,
measurement noise ``std_measurement**2``, initial covariance ``std_initial**2`` (position and
velocity). Its defaults are that package's (Q = 0.01 I, R = 0.1 I, P0 = I).

How it differs from Deep SORT's filter (``motion=kalman``, :mod:`mot_jax.motion.kalman`): a
box's width and height follow their own velocities (its corners move independently) instead of
a nearly frozen aspect ratio, and the noise is the same for a 30-pixel pedestrian as for a
300-pixel car, so a small box's velocity is averaged over many more frames than under noise
proportional to the height: the prediction of a small, noisily detected object coasts straight.
On KITTI's pedestrians this filter is what separates the package's SORT from SORT with its
original (cx, cy, s, r) filter (``docs/results/kitti2d.md``).

The four coordinates share F, Q, R and P0 and are all observed together, so their covariances
stay equal, each a 2x2 block (position, velocity) with no coupling between coordinates: the
filter is carried in closed form as in :mod:`mot_jax.motion.kalman` (the same [5, 4] layout:
rows position, velocity, p_pp, p_pv, p_vv; columns x1, y1, x2, y2), elementwise, the same
numbers as the 8x8 filter (tests/test_kalman_xyxy.py).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from mot_jax import registry
from mot_jax.contracts import MotionModel
from mot_jax.errors import ConfigError
from mot_jax.motion import kalman as _kf


@dataclasses.dataclass(frozen=True)
class KalmanXYXYConfig:
  std_position: float = 0.1  # process noise of each corner coordinate, pixels per frame
  std_velocity: float = 0.1  # process noise of each corner velocity, pixels per frame per frame
  std_measurement: float = 0.1 ** 0.5  # a detection's corner coordinate, pixels
  std_initial: float = 1.0  # a new track's position and velocity (pixels, pixels per frame)
  min_size: float = 1.0  # the predicted box's width and height floor (pixels)

  def __post_init__(self):
    for name, value in dataclasses.asdict(self).items():
      positive = name in ("std_measurement", "std_initial", "min_size")
      if not (value > 0 if positive else value >= 0) or value == float("inf"):
        raise ConfigError(f"kalman_xyxy.{name} must be {'> 0' if positive else '>= 0'} and "
                          f"finite, got {value!r}")


def _xyxy(box):
  """(cx, cy, w, h) -> (x1, y1, x2, y2) for a box [4] or boxes [N, 4]."""
  c, half = box[..., :2], box[..., 2:] / 2
  return jnp.concatenate([c - half, c + half], axis=-1)


def _cxcywh(z, min_size=0.0):
  lo, hi = z[..., :2], z[..., 2:]
  size = jnp.maximum(hi - lo, min_size)
  return jnp.concatenate([(lo + hi) / 2, size], axis=-1)


def filter_params(cfg: KalmanXYXYConfig) -> dict:
  return {k: jnp.float32(v) for k, v in dataclasses.asdict(cfg).items()}


def init(params, box, score, ctx):
  """A new track from a detection: its corners, zero velocity, ``std_initial`` spread."""
  del score, ctx
  p0 = jnp.full(4, params["std_initial"] ** 2)
  return _kf._pack({"pos": _xyxy(box), "vel": jnp.zeros(4), "p_pp": p0, "p_pv": jnp.zeros(4),
                    "p_vv": p0})


def _projected(params, m):
  return m["pos"], m["p_pp"] + params["std_measurement"] ** 2


def predict(params, mstate, ctx):
  """One constant-velocity step; the predicted box (cx, cy, w, h) and its 1-sigma spread."""
  del ctx
  m = _kf._unpack(mstate)
  new = {"pos": m["pos"] + m["vel"], "vel": m["vel"],
         "p_pp": m["p_pp"] + 2 * m["p_pv"] + m["p_vv"] + params["std_position"] ** 2,
         "p_pv": m["p_pv"] + m["p_vv"], "p_vv": m["p_vv"] + params["std_velocity"] ** 2}
  z, s = _projected(params, new)
  # cx = (x1 + x2) / 2 and w = x2 - x1 of independent corners
  spread = jnp.sqrt(jnp.stack([(s[0] + s[2]) / 4, (s[1] + s[3]) / 4, s[0] + s[2], s[1] + s[3]]))
  return _kf._pack(new), _cxcywh(z, params["min_size"]), spread


def update(params, mstate, box, score, matched, ctx):
  """Kalman correction with the matched box; unmatched tracks keep the prediction."""
  del score, ctx
  packed, m = mstate, _kf._unpack(mstate)
  z, s = _projected(params, m)
  k_p, k_v = m["p_pp"] / s, m["p_pv"] / s
  innovation = _xyxy(box) - z
  new = {"pos": m["pos"] + k_p * innovation, "vel": m["vel"] + k_v * innovation,
         "p_pp": m["p_pp"] - k_p * m["p_pp"], "p_pv": m["p_pv"] - k_p * m["p_pv"],
         "p_vv": m["p_vv"] - k_v * m["p_pv"]}
  return jnp.where(matched, _kf._pack(new), packed)


def warp(params, mstate, m):
  """Camera-motion compensation: every corner (and its velocity) through the similarity
  ``m`` [2, 3] (:mod:`mot_jax.tracking.cmc`). The coordinates' covariance blocks are equal
  (module docstring), ``p I`` per corner, so ``A (p I) A^T = s^2 p I``: every block scales by
  the similarity's squared scale."""
  del params
  x = _kf._unpack(mstate)
  a = m[:, :2]
  s2 = jnp.abs(a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])

  def move(v, shift):
    pts = v.reshape(2, 2)  # the two corners (x, y)
    return (pts @ a.T + shift).reshape(4)

  return _kf._pack({"pos": move(x["pos"], m[:, 2]), "vel": move(x["vel"], 0.0),
                    "p_pp": x["p_pp"] * s2, "p_pv": x["p_pv"] * s2, "p_vv": x["p_vv"] * s2})


def output(params, mstate):
  """The filtered box (cx, cy, w, h) after an update."""
  return _cxcywh(mstate[0], params["min_size"])


def report(params, mstate, ctx):
  """[8]: the predicted corners z and the gain of each coordinate (:func:`output_host`)."""
  del ctx
  m = _kf._unpack(mstate)
  z, s = _projected(params, m)
  return jnp.concatenate([z, m["p_pp"] / s])


def output_host(rep, box):
  """NumPy: the posterior boxes (cx, cy, w, h) [M, 4] of M (slot, detection) pairs from their
  slots' :func:`report` rows [M, 8] and the detections [M, 4]: ``output(update(...))``."""
  z, k = rep[:, :4], rep[:, 4:]
  box = np.asarray(box, np.float32)
  half = box[:, 2:] / 2
  obs = np.concatenate([box[:, :2] - half, box[:, :2] + half], axis=1)
  post = z + k * (obs - z)
  # (a posterior between two boxes' corners has positive size: no floor needed)
  return np.concatenate([(post[:, :2] + post[:, 2:]) / 2, post[:, 2:] - post[:, :2]], axis=1)


def mahalanobis(params, mstate, boxes, ctx):
  """[D]: squared Mahalanobis distances of boxes [D, 4] (cx, cy, w, h) to the predicted
  corners (a sum of four variance-scaled squared innovations: the covariance is diagonal)."""
  del ctx
  z, s = _projected(params, _kf._unpack(mstate))
  return jnp.sum(jnp.square(_xyxy(boxes) - z) / s, axis=1)


def make_kalman_xyxy_motion_model(config: KalmanXYXYConfig = KalmanXYXYConfig()) -> MotionModel:
  return MotionModel(name="kalman_xyxy", params=filter_params(config), init=init,
                     predict=predict, update=update, output=output, report=report,
                     output_host=output_host, mahalanobis=mahalanobis, warp=warp)


registry.register(registry.PartSpec(
    kind="motion", name="kalman_xyxy", settings=KalmanXYXYConfig, geometries=("box2d",),
    build=lambda settings, ctx: make_kalman_xyxy_motion_model(settings), warps=True,
    doc="a constant-velocity Kalman filter on the box corners, noise in pixels (the trackers "
        "package's SORT filter)"))
