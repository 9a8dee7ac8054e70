"""The ``siamese`` cost term: eq. 4's appearance cost A exp(-k sum f) of the Siamese embedding
(Sec. III-B) between each track's templates and each detection's, with the templates it reads
kept per slot and updated by eq. 6 (Sec. III-D). Its settings are ``siamese.*``; values left
None are the ones stored with the weights (``mot-jax config show`` prints them).

The feature stage crops every detection of a frame on the host (OpenCV) and embeds them in one
batched jitted call; the cost of the whole (tracks x detections) matrix is one call inside the
tracker's step (:mod:`mot_jax.appearance.parts`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mot_jax import registry, weights_io
from mot_jax.errors import ConfigError

UPDATE_MODES = ("occlusion", "replace", "fixed")
# What occludes a matched detection in eq. 6's gamma: the frame's other detections (the paper's
# occluded fraction), or also the predicted boxes of live tracks that took no detection.
OCCLUDERS = ("detections", "detections+coasting")


@dataclasses.dataclass(frozen=True)
class SiameseSettings:
  weights: str = ""  # "" = the committed mot_jax/weights/siamese.*
  amplitude: float | None = None  # eq. 4's A (None: the weights' value)
  rate: float | None = None  # eq. 4's k
  max_cost: float | None = None  # accept a pair when its (eq. 4 or mixed) cost is at most this
  update_mode: str | None = None  # eq. 6's gamma: "occlusion", "replace" or "fixed"
  fixed_gamma: float | None = None  # gamma of update_mode "fixed"
  # lambda of the mixed cost lambda (1 - IoU) + (1 - lambda) eq. 4, with eq. 4's veto
  iou_weight: float = 0.0
  # 1 = one eq. 6 template per track; K > 1 = the last K matched frames' templates, each eq. 6
  # of the one before; the most similar counts
  gallery_size: int = 1
  occluders: str = "detections"  # update_mode "occlusion": what occludes a detection (eq. 6)

  def __post_init__(self):
    if not 0.0 <= self.iou_weight <= 1.0:
      raise ConfigError(f"siamese.iou_weight must be in [0, 1], got {self.iou_weight!r}")
    if isinstance(self.gallery_size, bool) or not isinstance(self.gallery_size, int) or \
        self.gallery_size < 1:
      raise ConfigError(f"siamese.gallery_size must be an int >= 1, got {self.gallery_size!r}")
    if self.occluders not in OCCLUDERS:
      raise ConfigError(f"siamese.occluders must be one of {OCCLUDERS}, got "
                        f"{self.occluders!r}")
    if self.update_mode is not None and self.update_mode not in UPDATE_MODES:
      raise ConfigError(f"siamese.update_mode must be one of {UPDATE_MODES}, got "
                        f"{self.update_mode!r}")


_STORED = ("amplitude", "rate", "max_cost", "update_mode", "fixed_gamma")


def _weights_path(settings: SiameseSettings) -> Path:
  from mot_jax.appearance import siamese
  return Path(settings.weights) if settings.weights else siamese.DEFAULT_WEIGHTS


def _network_config(settings: SiameseSettings):
  """The weights' SiameseConfig with the settings' eq. 4 / eq. 6 values in place."""
  from mot_jax.appearance import siamese
  path = _weights_path(settings)
  for p in (path.with_suffix(".msgpack"), path.with_suffix(".json")):
    if not p.is_file():
      raise ConfigError(f"siamese.weights={settings.weights!r}: expected the weights files "
                        f"PATH.msgpack and PATH.json, missing {p}")
  stored = siamese._parse_doc(path, weights_io.read_doc(path))
  over = {k: getattr(settings, k) for k in _STORED if getattr(settings, k) is not None}
  try:
    return dataclasses.replace(stored, **over)
  except ValueError as e:  # SiameseConfig's range checks name its field
    raise ConfigError(f"siamese: {e}".replace("SiameseConfig.", "siamese.")) from None


def resolve(settings: SiameseSettings) -> SiameseSettings:
  net = _network_config(settings)
  return dataclasses.replace(settings, **{k: getattr(net, k) for k in _STORED})


def unread(settings: SiameseSettings) -> dict[str, str]:
  out = {}
  if settings.update_mode != "fixed":
    out["fixed_gamma"] = "only read with siamese.update_mode='fixed'"
  if settings.update_mode != "occlusion":
    out["occluders"] = "only read with siamese.update_mode='occlusion'"
  return out


def build(settings: SiameseSettings, ctx: registry.BuildContext):
  from mot_jax.appearance import parts, siamese
  net = _network_config(settings)
  params, _ = siamese.load_weights(_weights_path(settings))
  extras = parts.template_extras(params, net, settings.gallery_size,
                                 coasting_occlude=settings.occluders == "detections+coasting"
                                 and net.update_mode == "occlusion")
  return parts.appearance_cost(net, settings.iou_weight, extras)


registry.register(registry.PartSpec(
    kind="cost", name="siamese", build=build, settings=SiameseSettings, geometries=("box2d",),
    resolve=resolve, unread=unread,
    doc="eq. 4's Siamese appearance cost, templates updated by eq. 6 (needs frames)"))
