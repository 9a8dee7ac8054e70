"""The Siamese appearance model as tracker parts (paper Sec. III-B to III-D).

* :func:`template_extras`: a :class:`~mot_jax.tracking.parts.SlotExtras` that keeps one
  template per track slot, born from the detection's template and updated by eq. 6 with the
  matched detection's occluded fraction as gamma (or the ablation modes). Its feature stage
  crops all detections of a frame on the host (OpenCV) and embeds them in one batched jitted
  call (stage 1 of the paper's two).
* :func:`appearance_cost`: a :class:`~mot_jax.tracking.parts.CostTerm`, eq. 4 for the whole
  (tracks x detections) matrix in one vmapped call inside the tracker's jitted step (stage 2),
  accepted up to ``SiameseConfig.max_cost``; eq. 5 gates it with the IoU of the motion
  prediction in the association.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mot_jax.appearance import crops, siamese
from mot_jax.tracking.parts import CostTerm, SlotExtras


def template_extras(params, config: siamese.SiameseConfig) -> SlotExtras:
  """Per-slot templates [h, w, c] with eq. 6's update (``config.update_mode``)."""
  shape = config.template_shape

  def update(p, template, obs, matched, birth):
    del p
    new = siamese.update_template(template, obs.features, obs.occlusion, config.update_mode,
                                  config.fixed_gamma)
    # Unmatched slots keep their template: a lost track is re-identified for max_age frames.
    return jnp.where(birth, obs.features, jnp.where(matched, new, template))

  return SlotExtras(
      name="siamese templates", params=params,
      init=lambda p: jnp.zeros(shape, jnp.float32),
      update=update,
      empty_features=lambda p: jnp.zeros(shape, jnp.float32),
      prepare=lambda image, boxes_xywh: crops.crop_and_resize(image, boxes_xywh,
                                                              config.crop_size),
      embed=lambda p, c: siamese.embed(p, config, c),
      needs_image=True,
      needs_occluders=True)  # eq. 6's gamma counts below-threshold detections as occluders


def pairwise_similarity(config: siamese.SiameseConfig, track_templates, det_templates):
  """``sum f`` of every (track, detection) pair, [T, D]: the same numbers as
  :func:`siamese.pairwise_similarity`, as ONE matmul of the track templates against the
  (2r + 1)^2 shifted copies of each detection template (shifted once per detection, not once
  per pair), which is what keeps the whole matrix inside a frame's budget on the CPU."""
  r = config.xcorr_radius
  n = (2 * r + 1) ** 2
  shifted = jax.vmap(lambda b: siamese._shifts(b, r))(det_templates)  # [D, S, h, w, c]
  raw = jnp.einsum("thwc,dshwc->td", track_templates, shifted)  # summed over the shifts
  norm_t = jnp.sqrt(jnp.sum(jnp.square(track_templates), axis=(1, 2, 3)))
  norm_d = jnp.sqrt(jnp.sum(jnp.square(det_templates), axis=(1, 2, 3)))
  return raw / (jnp.maximum(norm_t[:, None] * norm_d[None, :], 1e-12) * n)


def appearance_cost(config: siamese.SiameseConfig) -> CostTerm:
  """Eq. 4, A * exp(-k * sum f), of every (slot template, detection template) pair."""

  def fn(params, slots, dets, det_features, ctx):
    del params, dets, ctx
    sim = pairwise_similarity(config, slots.extras, det_features)
    return siamese.cost_from_similarity(config, sim)

  return CostTerm(name="appearance", params=None, fn=fn, max_cost=config.max_cost)
