"""Per-slot observation memory for OC-SORT's observation-centric cost terms (issue 21).

OC-SORT (Cao et al. 2023, "Observation-Centric SORT") associates some pairs by what a track
last *observed* rather than by its prediction: ``iou_last`` (OCR, its recovery stage) reads a
track's last observed box, ``ocm`` (its momentum term) the direction a track moved in between an
observation about ``delta_t`` frames back and its last one. Both keep that memory as the
per-slot :class:`~mot_jax.contracts.SlotExtras` of their term, fixed-shape and updated in the
jitted step from the detection a slot was matched (or born) on, so the frame loop does not
change and a config without these terms carries none of it.

The birth detection counts as an observation here (it is one); OC-SORT's reference code
(``ocsort.py``) starts a track's observation record at its first match after birth, so there a
track has no direction until its second match, here from its first.
"""

from __future__ import annotations

import jax.numpy as jnp

from mot_jax.contracts import SlotExtras


def _no_features(params):
  del params
  return {}  # no per-detection features: nothing crosses the host/device boundary for them


def last_box_extras(box_dim: int) -> SlotExtras:
  """A slot's last observed box ``{"box": [B]}`` (internal layout), replaced on every match
  and birth and kept while the track coasts."""

  def init(params):
    del params
    return {"box": jnp.zeros((box_dim,), jnp.float32)}

  def update(params, extras, obs, matched, birth):
    del params
    return {"box": jnp.where(matched | birth, obs.box, extras["box"])}

  return SlotExtras(name="last observed box", params={}, init=init, update=update,
                    empty_features=_no_features)


def previous_centre(extras):
  """[2] (or [T, 2]): the centre OC-SORT's ``k_previous_obs`` takes: of the observation in the
  oldest of the last ``delta_t`` frames that has one, else of the last observation."""
  prev = extras["last"]
  k = extras["window"].shape[-2]
  for i in range(k):  # most recent frame first: the oldest observed one wins
    valid = extras["valid"][..., i, None]
    prev = jnp.where(valid, extras["window"][..., i, :], prev)
  return prev


def unit(v, eps: float = 1e-6):
  """``v / (|v| + eps)`` over the last axis (OC-SORT's ``speed_direction`` normalisation)."""
  return v / (jnp.sqrt(jnp.sum(jnp.square(v), axis=-1, keepdims=True)) + eps)


def direction_extras(delta_t: int) -> SlotExtras:
  """A slot's observation-centric momentum (OC-SORT's ``velocity`` and ``observations``):

  * ``window`` [K, 2], ``valid`` [K]: the observed box centres of the last K = ``delta_t``
    frames, most recent first (row i: i + 1 frames before the frame being associated);
  * ``last`` [2]: the centre of the last observation, however old;
  * ``direction`` [2]: the unit vector from :func:`previous_centre` (as it stood before the
    match) to the centre matched last, (0, 0) before a track's first match after birth.

  The step calls ``update`` once per slot and frame (matched or not), which shifts the window
  by one frame.
  """
  k = delta_t

  def init(params):
    del params
    return {"window": jnp.zeros((k, 2), jnp.float32), "valid": jnp.zeros((k,), bool),
            "last": jnp.zeros((2,), jnp.float32), "direction": jnp.zeros((2,), jnp.float32)}

  def update(params, extras, obs, matched, birth):
    del params
    seen = matched | birth
    centre = obs.box[:2]
    moved = unit(centre - previous_centre(extras))
    direction = jnp.where(birth, 0.0, jnp.where(matched, moved, extras["direction"]))
    window = jnp.concatenate([centre[None], extras["window"][:-1]], axis=0)
    valid = jnp.concatenate([seen[None], extras["valid"][:-1]], axis=0)
    valid = jnp.where(birth, jnp.arange(k) == 0, valid)  # a new track has no older frames
    return {"window": window, "valid": valid,
            "last": jnp.where(seen, centre, extras["last"]), "direction": direction}

  return SlotExtras(name="observation-centric momentum", params={}, init=init, update=update,
                    empty_features=_no_features)
