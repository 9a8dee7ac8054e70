"""OC-SORT's observation-centric re-update (ORU) around a Kalman filter (``motion=oru``).

When a track that coasted for g > 0 frames is matched again, OC-SORT does not correct the
filter's long extrapolation with one update: it goes back to the filter's state at the track's
last observation and re-runs it over a virtual trajectory, the boxes linearly interpolated
(centre, width, height) between the last observation and the new one, one predict + update per
frame: g virtual observations, then the real one (g + 1 steps in all; the virtual box of the
new frame is the new observation). With g = 0 it is the filter's ordinary update.

``oru.base`` names the filter (``kalman``, Deep SORT's, or ``kalman_xyxy``, SORT's corners);
its own settings (``kalman.*`` / ``kalman_xyxy.*``) keep their meaning. The per-slot state is
the filter's, plus the filter's state at the last observation (OC-SORT's ``freeze``), the last
observed box and the frames predicted since it: fixed shapes. The re-run is a
``lax.fori_loop`` whose trip count is g + 1 for a slot re-found this frame and 0 for every
other, so a frame without re-found tracks runs no step of it.

Differences from the reference code (``kalmanfilter.py``'s ``freeze`` / ``unfreeze``, and the
``trackers`` package's ``OCSORTTracklet``), both deliberate:

* after replaying the virtual trajectory, whose last box is the new observation, the reference
  updates the filter with the new observation a second time; here it is used once;
* the box a re-found track reports in the frame it is re-found (``output=posterior``) is the
  filter's single-update posterior (the posterior split the host computes from the prediction
  before it knows the match, :mod:`mot_jax.tracking.outputs`); the re-updated state is what the
  track carries from then on. OC-SORT reports the detection (``output=detection``), which is
  unaffected.

Camera-motion compensation would have to move the remembered state too: this model has no
``warp``, so ``cmc.*`` is refused with it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mot_jax import registry
from mot_jax.contracts import MotionModel
from mot_jax.errors import ConfigError

BASES = ("kalman", "kalman_xyxy")  # filters whose update is a pure function of the state


@dataclasses.dataclass(frozen=True)
class ORUConfig:
  base: str = "kalman"  # the filter that is re-updated (its own settings: base.*)


def _checked(settings: ORUConfig) -> ORUConfig:
  # Checked when the part is used (the registry's resolve), not on construction: a config that
  # does not use oru refuses oru.* as unread whatever the value.
  if settings.base not in BASES:
    raise ConfigError(f"oru.base must be one of {BASES}, got {settings.base!r}")
  return settings


def observation_centric(base: MotionModel) -> MotionModel:
  """``base`` with ORU: its state wrapped as ``{"kf", "frozen", "last", "since"}`` (the filter's
  state, its state after the last observation, the last observed box [B], predictions since
  it)."""

  def init(params, box, score, ctx):
    kf = base.init(params, box, score, ctx)
    return {"kf": kf, "frozen": kf, "last": box, "since": jnp.int32(0)}

  def predict(params, s, ctx):
    kf, pred, spread = base.predict(params, s["kf"], ctx)
    return {**s, "kf": kf, "since": s["since"] + 1}, pred, spread

  def update(params, s, box, score, matched, ctx):
    n = s["since"]  # = g + 1 for a track that coasted g frames
    plain = base.update(params, s["kf"], box, score, True, ctx)
    last = s["last"]

    def step(i, x):
      x, _, _ = base.predict(params, x, ctx)
      virtual = last + (box - last) * ((i + 1) / n).astype(box.dtype)
      return base.update(params, x, virtual, score, True, ctx)

    refound = matched & (n > 1)
    replayed = jax.lax.fori_loop(0, jnp.where(refound, n, 0), step, s["frozen"])
    kf = jax.tree.map(lambda r, p, k: jnp.where(refound, r, jnp.where(matched, p, k)),
                      replayed, plain, s["kf"])
    keep = lambda new, old: jnp.where(matched, new, old)
    return {"kf": kf, "frozen": jax.tree.map(keep, kf, s["frozen"]),
            "last": keep(box, last), "since": keep(jnp.int32(0), n)}

  optional = {}
  if base.output is not None:
    optional["output"] = lambda params, s: base.output(params, s["kf"])
  if base.report is not None:
    optional["report"] = lambda params, s, ctx: base.report(params, s["kf"], ctx)
  if base.mahalanobis is not None:
    optional["mahalanobis"] = lambda params, s, boxes, ctx: base.mahalanobis(params, s["kf"],
                                                                             boxes, ctx)
  return MotionModel(name=f"oru({base.name})", params=base.params, init=init, predict=predict,
                     update=update, output_host=base.output_host, **optional)


def build(settings: ORUConfig, ctx: registry.BuildContext) -> MotionModel:
  spec = registry.get("motion", _checked(settings).base)
  own = ctx.settings.get(settings.base, spec.default_settings())
  return observation_centric(spec.build(own, ctx))


registry.register(registry.PartSpec(
    kind="motion", name="oru", settings=ORUConfig, geometries=("box2d",), build=build,
    reads=lambda s: (s.base,) if s.base in BASES else (), resolve=_checked,
    doc="OC-SORT's observation-centric re-update around the Kalman filter oru.base"))
