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
* :func:`feature_gallery_extras` / :func:`feature_cost` (the ``mobilenet`` cost term): the
  same two stages with MobileNetV2 ImageNet features (:mod:`mot_jax.appearance.mobilenet`): a
  per-track feature gallery (one eq. 6 template, or Deep SORT's last-K budget) and the cosine
  distance, optionally mixed with the IoU distance, with Deep SORT's ``max_cosine_distance``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mot_jax import boxes as bx
from mot_jax import crops
from mot_jax.errors import ConfigError
from mot_jax.appearance import mobilenet, siamese
from mot_jax.contracts import CostTerm, Embedding, SlotExtras


def _ring_gallery(k: int, shape: tuple[int, ...], write):
  """``(init, update)`` of a per-slot ring {"gallery" [k, *shape], "valid" [k], "next" []} of the
  last k matched frames' entries: a birth starts it with the detection's features, a match writes
  ``write(newest entry, obs)`` at "next", an unmatched slot keeps its ring (a lost track is
  re-identified for max_age frames)."""

  def init(p):
    del p
    return {"gallery": jnp.zeros((k, *shape), jnp.float32), "valid": jnp.zeros((k,), bool),
            "next": jnp.zeros((), jnp.int32)}

  def update(p, ex, obs, matched, birth):
    del p
    slot = ex["next"]
    entry = write(ex["gallery"][(slot - 1) % k], obs)
    upd = {"gallery": ex["gallery"].at[slot].set(entry),
           "valid": ex["valid"].at[slot].set(True), "next": (slot + 1) % k}
    born = {"gallery": jnp.zeros((k, *shape), jnp.float32).at[0].set(obs.features),
            "valid": jnp.zeros((k,), bool).at[0].set(True),
            "next": jnp.asarray(1 % k, jnp.int32)}
    pick = lambda b, u, o: jnp.where(birth, b, jnp.where(matched, u, o))
    return jax.tree.map(pick, born, upd, ex)

  return init, update


def template_extras(params, config: siamese.SiameseConfig, gallery_size: int = 1,
                    coasting_occlude: bool = False) -> SlotExtras:
  """Per-slot templates [h, w, c] with eq. 6's update (``config.update_mode``).

  ``gallery_size`` K > 1: a gallery {"gallery" [K, h, w, c], "valid" [K], "next" []} of the last
  K matched frames' templates, each eq. 6 applied to the one before (Deep SORT's ``nn_budget``
  of features with the occlusion-aware update); the cost takes the most similar entry."""
  shape = config.template_shape
  k = int(gallery_size)
  if k < 1:
    raise ConfigError(f"siamese.gallery_size must be an int >= 1, got {gallery_size!r}")

  def eq6(template, obs):
    return siamese.update_template(template, obs.features, obs.occlusion, config.update_mode,
                                   config.fixed_gamma)

  if k == 1:
    def init(p):
      return jnp.zeros(shape, jnp.float32)

    def update(p, template, obs, matched, birth):
      del p
      # Unmatched slots keep their template: a lost track is re-identified for max_age frames.
      return jnp.where(birth, obs.features, jnp.where(matched, eq6(template, obs), template))
  else:
    init, update = _ring_gallery(k, shape, eq6)

  return SlotExtras(
      name="siamese templates", params=params,
      init=init,
      update=update,
      empty_features=lambda p: jnp.zeros(shape, jnp.float32),
      prepare=lambda image, boxes_xywh: crops.crop_and_resize(image, boxes_xywh,
                                                              config.crop_size),
      embed=Embedding(siamese.embed, config),
      needs_image=True,
      # eq. 6's gamma counts below-threshold detections as occluders
      needs_occluders=config.update_mode == "occlusion",
      coasting_occlude=coasting_occlude)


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


def appearance_cost(config: siamese.SiameseConfig, iou_weight: float = 0.0,
                    extras: SlotExtras | None = None) -> CostTerm:
  """Eq. 4, A * exp(-k * sum f), of every (slot template, detection template) pair.

  With ``iou_weight`` lambda > 0 the matching cost of a pair that eq. 4 accepts (cost <=
  ``max_cost``) is ``lambda * (1 - IoU(pred, det)) + (1 - lambda) * c`` instead, pairs that
  eq. 4 rejects stay rejected, and the acceptance threshold becomes ``lambda + (1 - lambda) *
  max_cost`` (the largest mixed cost of an accepted pair): appearance still vetoes, the IoU of
  the prediction now also ranks the candidates inside the gate.
  """
  lam = float(iou_weight)
  if not 0.0 <= lam <= 1.0:
    raise ConfigError(f"siamese.iou_weight must be in [0, 1], got {iou_weight!r}")
  threshold = lam + (1.0 - lam) * config.max_cost if lam > 0 else config.max_cost

  def fn(params, inputs):
    del params
    ex, det_features = inputs.extras, inputs.det_features
    if isinstance(ex, dict):  # a gallery (template_extras with gallery_size > 1)
      t, k = ex["valid"].shape
      sim = pairwise_similarity(config, ex["gallery"].reshape(t * k, *ex["gallery"].shape[2:]),
                                det_features).reshape(t, k, -1)
      sim = jnp.max(jnp.where(ex["valid"][:, :, None], sim, -1.0), axis=1)  # sum f >= -1
    else:
      sim = pairwise_similarity(config, ex, det_features)
    cost = siamese.cost_from_similarity(config, sim)
    if lam == 0:
      return cost
    mixed = lam * (1.0 - bx.iou_matrix(inputs.pred, inputs.dets.boxes)) + (1.0 - lam) * cost
    return jnp.where(cost <= config.max_cost, mixed, threshold + 1.0)

  return CostTerm(name="siamese", params=None, fn=fn, accept=threshold, gate=threshold,
                  extras=extras)


# --------------------------------------------------------------------------------------------
# MobileNetV2 ImageNet features (Deep SORT's embedder network), cosine distance


@dataclasses.dataclass(frozen=True)
class FeatureCostConfig:
  """How MobileNetV2 features enter eq. 5's matching cost (``mobilenet.*`` keys).

  The cost of a (track, detection) pair inside the IoU gate is
  ``iou_weight * (1 - IoU) + (1 - iou_weight) * d_cos`` with ``d_cos`` the smallest cosine
  distance between the detection's feature and the track's gallery, and the pair is rejected
  when ``d_cos > max_cosine_distance`` (Deep SORT's threshold) or the cost exceeds ``max_cost``.
  ``iou_weight = 0`` is Deep SORT's rule (appearance alone decides inside the gate).

  Attributes:
    gallery_size: K features kept per track, the nearest one counts. 1: one template updated
      by eq. 6 (``update_mode``: gamma = the detection's occluded fraction, 0 = replace, or
      fixed); K > 1: the last K matched frames' entries, each eq. 6 applied to the one before
      (``update_mode="replace"``: the detections' own features, Deep SORT's ``nn_budget``).
    iou_weight: lambda in [0, 1].
    max_cosine_distance: in (0, 2]; features are unit-norm, so d_cos = 1 - cosine.
    max_cost: acceptance threshold of the mixed cost, in (0, 2].
    update_mode, fixed_gamma: eq. 6.
  """
  gallery_size: int = 1
  iou_weight: float = 0.0
  max_cosine_distance: float = 0.2
  max_cost: float = 1.0
  update_mode: str = "occlusion"
  fixed_gamma: float = 0.5

  def __post_init__(self):
    def need(ok, key, valid):
      if not ok:
        raise ConfigError(f"mobilenet.{key} must be {valid}, got {getattr(self, key)!r}")

    need(isinstance(self.gallery_size, int) and self.gallery_size >= 1, "gallery_size",
         "an int >= 1")
    need(0.0 <= self.iou_weight <= 1.0, "iou_weight", "in [0, 1]")
    need(0.0 < self.max_cosine_distance <= 2.0, "max_cosine_distance", "in (0, 2]")
    need(0.0 < self.max_cost <= 2.0, "max_cost", "in (0, 2] for the MobileNetV2 cost")
    need(self.update_mode in siamese.UPDATE_MODES, "update_mode",
         f"one of {siamese.UPDATE_MODES}")
    need(0.0 <= self.fixed_gamma <= 1.0, "fixed_gamma", "in [0, 1]")


def feature_gallery_extras(params, net: mobilenet.MobileNetConfig, cfg: FeatureCostConfig,
                           coasting_occlude: bool = False) -> SlotExtras:
  """Per-slot gallery {"gallery" [K, d], "valid" [K] bool, "next" [] int32} of unit-norm
  MobileNetV2 features; the feature stage crops every detection at ``crop_height x crop_width``
  (OpenCV, host) and embeds them in one batched jitted call."""
  k, dim = cfg.gallery_size, net.feature_dim

  def write(last, obs):
    # Eq. 6 of the newest entry and the detection's feature, renormalised (cosine needs unit
    # norm); "replace" writes the feature itself (Deep SORT's nn_budget gallery); with gamma =
    # the occluded fraction, a half-hidden detection writes a feature half of which is the
    # track's last.
    if cfg.update_mode == "replace":
      return obs.features
    new = siamese.update_template(last, obs.features, obs.occlusion, cfg.update_mode,
                                  cfg.fixed_gamma)
    return new / jnp.maximum(jnp.linalg.norm(new), 1e-12)

  init, update = _ring_gallery(k, (dim,), write)
  size = (net.crop_height, net.crop_width)
  return SlotExtras(
      name="mobilenet features", params=params, init=init, update=update,
      empty_features=lambda p: jnp.zeros((dim,), jnp.float32),
      prepare=lambda image, boxes_xywh: crops.crop_and_resize(
          image, boxes_xywh, size, interpolation=net.interpolation, window=net.window),
      embed=Embedding(mobilenet.embed, net),
      needs_image=True,
      needs_occluders=cfg.update_mode == "occlusion",
      coasting_occlude=coasting_occlude)


def cosine_distance(gallery, valid, det_features) -> jax.Array:
  """Smallest cosine distance of each detection to each slot's gallery: [T, K, d], [T, K],
  [D, d] -> [T, D] (2 where a slot has no feature)."""
  sim = jnp.einsum("tkd,nd->tkn", gallery, det_features)
  sim = jnp.where(valid[:, :, None], sim, -1.0)
  return 1.0 - jnp.max(sim, axis=1)


def feature_cost(cfg: FeatureCostConfig, extras: SlotExtras | None = None) -> CostTerm:
  """``iou_weight * (1 - IoU(pred, det)) + (1 - iou_weight) * d_cos`` for all pairs, rejected
  (``max_cost + 1``) where ``d_cos > max_cosine_distance``; eq. 5 gates it by the IoU."""
  lam = float(cfg.iou_weight)
  reject = cfg.max_cost + 1.0

  def fn(params, inputs):
    del params
    ex = inputs.extras
    d_cos = cosine_distance(ex["gallery"], ex["valid"], inputs.det_features)
    cost = d_cos
    if lam > 0:
      cost = lam * (1.0 - bx.iou_matrix(inputs.pred, inputs.dets.boxes)) + (1.0 - lam) * d_cos
    return jnp.where(d_cos <= cfg.max_cosine_distance, cost, reject)

  return CostTerm(name="mobilenet", params=None, fn=fn, accept=cfg.max_cost, gate=cfg.max_cost,
                  extras=extras)
