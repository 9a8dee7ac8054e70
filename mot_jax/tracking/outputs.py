"""The box a matched track reports, registered as the output parts ``posterior``,
``detection`` and ``fused`` (``output=NAME``).

* ``posterior``: the motion model's filtered box (the Kalman posterior), through its split at
  the gain (:class:`~mot_jax.contracts.MotionModel` ``report`` / ``output_host``): the device
  returns P numbers per slot, the host computes the posterior of the matched pairs only.
  Refused for a motion model without one.
* ``detection``: the matched detection itself.
* ``fused``: the precision-weighted mean of the prediction (sigma = the motion model's spread)
  and the detection (sigma = ``fused.det_noise`` times the box height): a posterior for models
  without a filter.

New tracks report their detection; tracks reported while missed (``tracker.output_max_misses``)
their prediction.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax import registry
from mot_jax.contracts import OutputBox
from mot_jax.errors import ConfigError


def _posterior(settings, ctx: registry.BuildContext) -> OutputBox:
  model = ctx.motion
  if model.report is None or model.output_host is None:
    raise ConfigError(f"output='posterior' reports the motion model's filtered box, and the "
                      f"{model.name} motion model has none (kalman, kalman3d and an LSTM "
                      f"with its Kalman filter do): set output=detection or output=fused")
  shape = jax.ShapeDtypeStruct((2,), jnp.float32)  # a 2D context for models that read it
  mstate = jax.eval_shape(model.init, model.params, jnp.zeros(ctx.geometry.box_dim),
                          jnp.float32(0), shape)
  width = jax.eval_shape(model.report, model.params, mstate, shape).shape[0]
  return OutputBox("posterior", width,
                   report=lambda mp, ms, pred, spread, c: model.report(mp, ms, c),
                   host=lambda rep, pred, det: model.output_host(rep, det))


@dataclasses.dataclass(frozen=True)
class FusedSettings:
  det_noise: float = 0.05  # the detection's box sigma as a fraction of its height

  def __post_init__(self):
    if not self.det_noise > 0:
      raise ConfigError(f"fused.det_noise must be > 0 (it divides the weights), got "
                        f"{self.det_noise!r}")


def _fused(settings: FusedSettings, ctx: registry.BuildContext) -> OutputBox:
  h = ctx.geometry.height_index
  noise = settings.det_noise

  def host(spread, pred, det):
    w_pred = 1.0 / (np.square(spread) + 1e-6)
    w_det = 1.0 / np.square(noise * det[:, h:h + 1])
    return (w_pred * pred + w_det * det) / (w_pred + w_det)

  return OutputBox("fused", ctx.geometry.box_dim,
                   report=lambda mp, ms, pred, spread, c: spread, host=host,
                   reads_prediction=True)


registry.register(registry.PartSpec(
    kind="output", name="posterior", build=_posterior,
    doc="the motion model's filtered box (the Kalman posterior), split at its gain"))
registry.register(registry.PartSpec(
    kind="output", name="detection", build=lambda settings, ctx: OutputBox(
        "detection", 0, None, None), doc="the matched detection"))
registry.register(registry.PartSpec(
    kind="output", name="fused", build=_fused, settings=FusedSettings,
    doc="prediction and detection weighted by the motion model's spread and fused.det_noise"))
