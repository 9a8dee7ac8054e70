"""The Siamese appearance model (paper Sec. III-B to III-D, eq. 4 and 6) as pure JAX functions.

* :func:`embed`: a small SiamFC-style fully convolutional network (Flax Linen, no padding-aware
  or batch statistics, so every crop's template depends on that crop alone) turns each
  ``S x S`` detection crop into a template ``[h, w, c]`` (``h = w = S / prod(strides)``).
* :func:`xcorr`: the cross-correlation map of ONE pair of templates over the displacements
  ``-r..r`` (``r = SiameseConfig.xcorr_radius``) in template cells, normalised (below).
* :func:`pairwise_cost`: eq. 4, ``c = A * exp(-k * sum f)``, for all (track, detection) pairs:
  :func:`xcorr` vmapped over tracks and detections.
* :func:`update_template`: eq. 6, ``temp = gamma * temp_track + (1 - gamma) * temp_det``.

Normalisation of f (what makes ``A``, ``k`` and ``max_cost`` crop-size independent). For
templates a, b and a displacement (u, v), ``f(u, v) = <a, shift_{u,v}(b)> / (|a| |b| n)`` where
``shift`` moves b by (u, v) cells with zeros shifted in, ``|.|`` is the Frobenius norm over
(h, w, c) and ``n = (2 r + 1)^2`` is the number of displacements. So ``sum f`` is the mean,
over the displacements, of a cosine-like similarity; it lies in [-1, 1], does not change when
either template is scaled (a template averaged by eq. 6 has a smaller norm, that does not
matter), and does not grow with the template's size (crop size, channels) or the map's size.
With ``r = 0`` it is exactly the cosine similarity of the flattened templates. The cost
``A * exp(-k * sum f)`` therefore lies in ``[A exp(-k), A exp(k)]`` for every configuration,
and a pair is accepted when its cost is at most ``max_cost``, i.e. when
``sum f >= -log(max_cost / A) / k`` (see :func:`similarity_threshold`).

Correlating same-size templates over a few displacements (rather than SiamFC's exemplar over a
larger search image) is what a tracker needs here: detections are already localised, so the map
only has to tolerate a few pixels of box jitter.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from mot_jax import config_utils, weights_io
from mot_jax.errors import InputError

UPDATE_MODES = ("occlusion", "replace", "fixed")
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "siamese.msgpack"
# Pixel normalisation of the uint8 BGR crops (fixed: no data statistics at inference).
_PIXEL_MEAN = 128.0
_PIXEL_SCALE = 64.0


@dataclasses.dataclass(frozen=True)
class SiameseConfig:
  """The embedding network, eq. 4's constants and eq. 6's update mode.

  Attributes:
    crop_size: S, side of the square crops in pixels (the paper: 127; smaller for speed).
    channels: output channels of each 3x3 convolution (ReLU between, none after the last).
    strides: stride of each convolution; the template is ``S / prod(strides)`` cells square.
    xcorr_radius: r, the correlation map covers displacements -r..r cells in x and y.
    amplitude: eq. 4's A (> 0).
    rate: eq. 4's k (> 0).
    max_cost: acceptance threshold on eq. 4's cost: a (track, detection) pair costing more is
      rejected (Deep SORT's ``max_cosine_distance``). Must lie in (A exp(-k), A exp(k)).
    update_mode: eq. 6's gamma: "occlusion" (the matched detection's occluded fraction),
      "replace" (0: the template becomes the detection's) or "fixed" (``fixed_gamma``).
    fixed_gamma: gamma of the "fixed" mode (a running average), in [0, 1].
  """
  crop_size: int = 64
  channels: tuple[int, ...] = (32, 64, 96, 64)
  strides: tuple[int, ...] = (2, 2, 2, 1)
  xcorr_radius: int = 1
  amplitude: float = 1.0
  rate: float = 4.0
  max_cost: float = 1.0
  update_mode: str = "occlusion"
  fixed_gamma: float = 0.5

  def __post_init__(self):
    def fail(key, valid, value):
      raise InputError(f"SiameseConfig.{key}: expected {valid}, got {value!r}")

    if not isinstance(self.crop_size, int) or self.crop_size < 8:
      fail("crop_size", "an int >= 8", self.crop_size)
    if not self.channels or any(int(c) < 1 for c in self.channels):
      fail("channels", "a non-empty tuple of ints >= 1", self.channels)
    if len(self.strides) != len(self.channels) or any(int(s) < 1 for s in self.strides):
      fail("strides", f"{len(self.channels)} ints >= 1 (one per entry of channels)",
           self.strides)
    if self.crop_size % int(np.prod(self.strides)):
      fail("crop_size", f"a multiple of prod(strides) = {int(np.prod(self.strides))}",
           self.crop_size)
    if not 0 <= self.xcorr_radius < self.template_shape[0]:
      fail("xcorr_radius", f"an int in [0, {self.template_shape[0] - 1}] (template side - 1)",
           self.xcorr_radius)
    if not self.amplitude > 0:
      fail("amplitude", "a number > 0 (eq. 4's A)", self.amplitude)
    if not self.rate > 0:
      fail("rate", "a number > 0 (eq. 4's k)", self.rate)
    lo, hi = self.amplitude * math.exp(-self.rate), self.amplitude * math.exp(self.rate)
    if not lo < self.max_cost < hi:
      fail("max_cost", f"a number in ({lo:.4g}, {hi:.4g}) = (A exp(-k), A exp(k))",
           self.max_cost)
    if self.update_mode not in UPDATE_MODES:
      fail("update_mode", f"one of {UPDATE_MODES}", self.update_mode)
    if not 0.0 <= self.fixed_gamma <= 1.0:
      fail("fixed_gamma", "a number in [0, 1]", self.fixed_gamma)

  @property
  def template_shape(self) -> tuple[int, int, int]:
    """(h, w, c) of one template."""
    side = self.crop_size // int(np.prod(self.strides))
    return side, side, int(self.channels[-1])


def similarity_threshold(config: SiameseConfig) -> float:
  """The ``sum f`` at which eq. 4's cost equals ``max_cost``: pairs at or above it are accepted."""
  return -math.log(config.max_cost / config.amplitude) / config.rate


def max_cost_for_threshold(config: SiameseConfig, threshold: float) -> float:
  """The ``max_cost`` that accepts exactly the pairs with ``sum f >= threshold``."""
  return config.amplitude * math.exp(-config.rate * threshold)


class EmbeddingNet(nn.Module):
  """3x3 convolutions with ReLU between them, the last one linear. [N, S, S, 3] -> [N, h, w, c]."""
  channels: tuple[int, ...]
  strides: tuple[int, ...]

  @nn.compact
  def __call__(self, x):
    for i, (c, s) in enumerate(zip(self.channels, self.strides)):
      x = nn.Conv(int(c), (3, 3), strides=int(s), padding="SAME", name=f"conv{i}")(x)
      if i < len(self.channels) - 1:
        x = nn.relu(x)
    return x


def _module(config: SiameseConfig) -> EmbeddingNet:
  return EmbeddingNet(channels=tuple(config.channels), strides=tuple(config.strides))


def init_params(config: SiameseConfig, key: jax.Array) -> Any:
  """Fresh network parameters."""
  s = config.crop_size
  return _module(config).init(key, jnp.zeros((1, s, s, 3), jnp.float32))["params"]


def normalise_pixels(crops) -> jax.Array:
  """uint8 (or float 0..255) BGR crops -> float32 around 0 (fixed constants)."""
  return (jnp.asarray(crops, jnp.float32) - _PIXEL_MEAN) / _PIXEL_SCALE


def embed(params, config: SiameseConfig, crops) -> jax.Array:
  """Stage 1: all crops of a frame -> unit-norm templates, in one batched call.

  Each crop's template depends on that crop only (convolutions, no batch statistics), so the
  caller may pad the batch to a bucketed size with anything.

  Args:
    params: network parameters (:func:`init_params`, :func:`load_default`).
    config: the model config (static under jit).
    crops: [N, S, S, 3] uint8 BGR crops (:func:`mot_jax.crops.crop_and_resize`).

  Returns:
    [N, h, w, c] float32 templates, each of Frobenius norm 1 (0 for an all-zero output).
  """
  s = config.crop_size
  if crops.ndim != 4 or crops.shape[1:] != (s, s, 3):
    raise InputError(f"embed: expected crops of shape [N, {s}, {s}, 3] (SiameseConfig.crop_size "
                     f"= {s}), got {tuple(crops.shape)}")
  feats = _module(config).apply({"params": params}, normalise_pixels(crops))
  return jax.vmap(unit_norm)(feats)


def unit_norm(template) -> jax.Array:
  """One template scaled to Frobenius norm 1 (zeros stay zeros)."""
  n = jnp.sqrt(jnp.sum(jnp.square(template)))
  return template / jnp.maximum(n, 1e-12)


def _shifts(template, radius: int) -> jax.Array:
  """All displacements of one template [h, w, c] by -r..r cells, zeros shifted in.

  Returns:
    [(2r+1)^2, h, w, c]; entry (u + r) * (2r + 1) + (v + r) is shifted by u rows, v columns:
    ``out[x, y] = template[x + u, y + v]``.
  """
  h, w, _ = template.shape
  padded = jnp.pad(template, ((radius, radius), (radius, radius), (0, 0)))
  return jnp.stack([padded[radius + u:radius + u + h, radius + v:radius + v + w]
                    for u in range(-radius, radius + 1) for v in range(-radius, radius + 1)])


def xcorr(template_a, template_b, radius: int = 1) -> jax.Array:
  """The normalised cross-correlation map f of ONE pair of templates (eq. 4's f).

  ``f[u + r, v + r] = sum_{x, y, c} a[x, y, c] b[x + u, y + v, c] / (|a| |b| (2r + 1)^2)``,
  with b zero outside its grid; ``sum f`` lies in [-1, 1] (module docstring).

  Args:
    template_a: [h, w, c] (e.g. the track's template).
    template_b: [h, w, c] (e.g. the detection's template).
    radius: r, largest displacement in cells (static).

  Returns:
    [2r + 1, 2r + 1] float32.
  """
  if template_a.shape != template_b.shape:
    raise InputError(f"xcorr: templates differ in shape {template_a.shape} vs "
                     f"{template_b.shape}")
  n = (2 * radius + 1) ** 2
  raw = jnp.einsum("hwc,shwc->s", template_a, _shifts(template_b, radius))
  norm = jnp.sqrt(jnp.sum(jnp.square(template_a)) * jnp.sum(jnp.square(template_b)))
  return (raw / (jnp.maximum(norm, 1e-12) * n)).reshape(2 * radius + 1, 2 * radius + 1)


def pairwise_similarity(config: SiameseConfig, templates_a, templates_b) -> jax.Array:
  """``sum f`` of every pair: :func:`xcorr` vmapped to [A, B] (values in [-1, 1])."""
  one = lambda a, b: jnp.sum(xcorr(a, b, config.xcorr_radius))
  return jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None))(templates_a, templates_b)


def cost_from_similarity(config: SiameseConfig, similarity) -> jax.Array:
  """Eq. 4: A * exp(-k * sum f)."""
  return config.amplitude * jnp.exp(-config.rate * similarity)


def pairwise_cost(config: SiameseConfig, track_templates, det_templates) -> jax.Array:
  """Stage 2, eq. 4: appearance cost ``A * exp(-k * sum f)`` of every (track, detection) pair.

  f is :func:`xcorr`'s normalised map (module docstring), so for every crop size ``sum f`` is in
  [-1, 1] and the cost in [A exp(-k), A exp(k)]; accept a pair when its cost <= ``max_cost``.

  Args:
    config: the model config (static).
    track_templates: [T, h, w, c].
    det_templates: [D, h, w, c].

  Returns:
    [T, D] float32 costs (lower = more similar).
  """
  return cost_from_similarity(config, pairwise_similarity(config, track_templates, det_templates))


def update_template(track, det, gamma, mode: str = "occlusion", fixed_gamma: float = 0.5):
  """Eq. 6 for ONE track: ``temp = g * temp_track + (1 - g) * temp_det``.

  Args:
    track: [h, w, c] the track's template.
    det: [h, w, c] the matched detection's template.
    gamma: [] the matched detection's occluded fraction in [0, 1]
      (:func:`mot_jax.boxes.occluded_fraction`), used by mode "occlusion".
    mode: "occlusion" (g = gamma: a fully visible detection replaces the template, a fully
      occluded one leaves it), "replace" (g = 0) or "fixed" (g = fixed_gamma, a running
      average). Static.
    fixed_gamma: g of mode "fixed".

  Returns:
    [h, w, c] the new template (not renormalised: :func:`xcorr` divides by the norms).
  """
  if mode == "occlusion":
    g = jnp.clip(jnp.asarray(gamma, jnp.float32), 0.0, 1.0)
  elif mode == "replace":
    g = jnp.zeros((), jnp.float32)
  elif mode == "fixed":
    g = jnp.asarray(fixed_gamma, jnp.float32)
  else:
    raise InputError(f"update_template: mode must be one of {UPDATE_MODES}, got {mode!r}")
  return g * track + (1.0 - g) * det


@functools.lru_cache(maxsize=8)
def jitted_embed(config: SiameseConfig):
  """``embed`` jitted for one config: ``fn(params, crops [N, S, S, 3] uint8) -> [N, h, w, c]``."""
  return jax.jit(lambda params, crops: embed(params, config, crops))


# --------------------------------------------------------------------------------------------
# Weights on disk


def config_to_json(config: SiameseConfig) -> str:
  return json.dumps(config_utils.to_dict(config), indent=2)


def config_from_json(text: str) -> SiameseConfig:
  return config_utils.from_dict(SiameseConfig, json.loads(text))


def save_weights(path: str | os.PathLike, params, config: SiameseConfig,
                 provenance: dict | None = None) -> None:
  """Writes ``<path>.msgpack`` (flax.serialization) and ``<path>.json``.

  The JSON holds {"config": SiameseConfig, "provenance": what it was trained on}.
  """
  weights_io.save(path, params, {"config": config_utils.to_dict(config),
                                 "provenance": provenance or {}})


def _parse_doc(path, doc: dict) -> SiameseConfig:
  if not isinstance(doc, dict) or "config" not in doc:
    raise InputError(f"{Path(path).with_suffix('.json')}: expected a JSON object with a "
                     f"'config' key")
  return config_utils.from_dict(SiameseConfig, doc["config"])


def load_weights(path: str | os.PathLike) -> tuple[Any, SiameseConfig]:
  """Reads weights written by :func:`save_weights`; checks the shapes against the config."""
  return weights_io.load(path, functools.partial(_parse_doc, path), init_params)


def load_default(path: str | os.PathLike | None = None) -> tuple[Any, SiameseConfig]:
  """The committed default weights ``mot_jax/weights/siamese.{msgpack,json}``: (params, config).

  They were trained on MOT17 + KITTI + synthetic crops only (never PETS09-S2L1 or TUD-Campus);
  the exact recipe is in the JSON's "provenance" and ``experiments/configs/siamese.py``.
  """
  return load_weights(DEFAULT_WEIGHTS if path is None else path)
