"""The ``mobilenet`` cost term: the cosine distance between MobileNetV2 ImageNet features (Deep
SORT's embedder network and weights, converted by ``data_prep/convert_mobilenetv2.py``) of each
detection and the nearest entry of each track's gallery, optionally mixed with the IoU
distance, pairs farther than ``mobilenet.max_cosine_distance`` rejected (Deep SORT's threshold).
The gallery holds one eq. 6 template per track or the last K matched frames' features (Deep
SORT's ``nn_budget``). Settings ``mobilenet.*`` (:mod:`mot_jax.appearance.parts`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mot_jax import registry
from mot_jax.costs.siamese import OCCLUDERS, UPDATE_MODES
from mot_jax.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class MobileNetSettings:
  weights: str = ""  # "" = the set-up step's converted weights (mobilenet.default_weights_path)
  crop_height: int = 128  # crops cut at crop_height x crop_width (Deep SORT's 128 x 64)
  crop_width: int = 64
  num_blocks: int = 19  # MobileNetV2 blocks run (19 = the 1280-d bottleneck)
  stripes: int = 1  # horizontal bands pooled separately
  crop_interpolation: str = "area"  # box -> crop resize: "area" or "linear" (Deep SORT's)
  crop_window: str = "pad"  # "pad" (rounded box, outside padded) or "clip" (Deep SORT's crop_bb)
  max_cosine_distance: float = 0.2  # Deep SORT's: pairs farther apart are rejected
  max_cost: float = 1.0  # accept a pair when its (mixed) cost is at most this
  iou_weight: float = 0.0  # lambda of lambda (1 - IoU) + (1 - lambda) cosine distance
  gallery_size: int = 1  # features kept per track (the nearest counts)
  update_mode: str = "occlusion"  # eq. 6: "occlusion", "replace" (raw features) or "fixed"
  fixed_gamma: float = 0.5  # gamma of update_mode "fixed"
  occluders: str = "detections"  # update_mode "occlusion": what occludes a detection (eq. 6)

  def __post_init__(self):
    if self.occluders not in OCCLUDERS:
      raise ConfigError(f"mobilenet.occluders must be one of {OCCLUDERS}, got "
                        f"{self.occluders!r}")
    if self.update_mode not in UPDATE_MODES:
      raise ConfigError(f"mobilenet.update_mode must be one of {UPDATE_MODES}, got "
                        f"{self.update_mode!r}")
    try:
      self.configs()
    except ValueError as e:  # the network's and the cost's range checks name their key
      raise ConfigError(str(e).replace("appearance.", "mobilenet.")) from None

  def configs(self):
    """(MobileNetConfig, FeatureCostConfig) of these settings."""
    from mot_jax.appearance import mobilenet, parts
    net = mobilenet.MobileNetConfig(crop_height=self.crop_height, crop_width=self.crop_width,
                                    num_blocks=self.num_blocks, stripes=self.stripes,
                                    interpolation=self.crop_interpolation,
                                    window=self.crop_window)
    cost = parts.FeatureCostConfig(gallery_size=self.gallery_size, iou_weight=self.iou_weight,
                                   max_cosine_distance=self.max_cosine_distance,
                                   max_cost=self.max_cost, update_mode=self.update_mode,
                                   fixed_gamma=self.fixed_gamma)
    return net, cost


def unread(settings: MobileNetSettings) -> dict[str, str]:
  out = {}
  if settings.update_mode != "fixed":
    out["fixed_gamma"] = "only read with mobilenet.update_mode='fixed'"
  if settings.update_mode != "occlusion":
    out["occluders"] = "only read with mobilenet.update_mode='occlusion'"
  return out


def weights_path(settings: MobileNetSettings) -> Path:
  from mot_jax.appearance import mobilenet
  path = Path(settings.weights) if settings.weights else mobilenet.default_weights_path()
  if not path.is_file():
    raise ConfigError(f"mobilenet.weights: MobileNetV2 weights not found at {path}; run the "
                      f"set-up step `{mobilenet.SETUP_COMMAND}` first")
  return path


def build(settings: MobileNetSettings, ctx: registry.BuildContext):
  from mot_jax.appearance import mobilenet, parts
  net, cost = settings.configs()
  params = mobilenet.load_params(net, weights_path(settings))
  extras = parts.feature_gallery_extras(
      params, net, cost, coasting_occlude=settings.occluders == "detections+coasting"
      and settings.update_mode == "occlusion")
  return parts.feature_cost(cost, extras)


registry.register(registry.PartSpec(
    kind="cost", name="mobilenet", build=build, settings=MobileNetSettings,
    geometries=("box2d",), unread=unread,
    resolve=lambda s: (weights_path(s), s)[1],  # the set-up step's weights, checked up front
    doc="cosine distance of MobileNetV2 ImageNet features, Deep SORT's gallery (needs frames)"))
