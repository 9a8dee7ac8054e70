"""The tracker's configuration: frozen dataclasses, named configs, overrides.

``--config`` takes a name (a module ``mot_jax/configs/<name>.py`` with ``get_config()``) or a
file: a ``.py`` file with ``get_config()`` or a ``.json`` file of nested overrides applied to
the default config. ``--set key=value`` overrides any field; an unknown key is an error.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
from pathlib import Path

from mot_jax.config_utils import apply_overrides, config_keys, exec_config_module
from mot_jax.errors import DataFormatError
from mot_jax.motion.kalman import KalmanConfig
from mot_jax.tracking.geometry import box2d, box3d
from mot_jax.tracking.tracker import Tracker, TrackerConfig

NAMED_CONFIGS = ("kalman", "lstm", "kalman_appearance", "lstm_appearance", "kalman3d",
                 "bev_lstm", "kalman_mobilenet", "lstm_mobilenet", "kalman_deepsort")
MOTIONS_2D = ("kalman", "lstm")
MOTIONS_3D = ("kalman3d", "bev_lstm")
APPEARANCE_MODELS = ("siamese", "mobilenet")
# What occludes a matched detection in eq. 6's gamma: the frame's other detections (the paper's
# occluded fraction), or also the predicted boxes of live tracks that took no detection.
OCCLUDERS = ("detections", "detections+coasting")


@dataclasses.dataclass(frozen=True)
class AppearanceConfig:
  """The appearance part (eq. 4-6): the Siamese embedding (``model="siamese"``, ``None`` = the
  value stored with the weights) or MobileNetV2 ImageNet features (``model="mobilenet"``,
  mot_jax/appearance/parts.py, ``FeatureCostConfig``; ``None`` = its default)."""
  enabled: bool = False
  model: str = "siamese"  # "siamese" (eq. 4 cross-correlation) or "mobilenet" (cosine)
  weights: str = ""  # "" = the default weights committed in mot_jax/weights/siamese.*
  amplitude: float | None = None  # eq. 4's A
  rate: float | None = None  # eq. 4's k
  max_cost: float | None = None  # accept a pair when its (eq. 4 or mixed) cost is at most this
  update_mode: str | None = None  # eq. 6's gamma: "occlusion", "replace" or "fixed"
  fixed_gamma: float | None = None  # gamma of update_mode "fixed"
  # both models: lambda of the mixed cost lambda (1 - IoU) + (1 - lambda) appearance cost
  iou_weight: float = 0.0
  # both models: 1 = one eq. 6 template per track; K > 1 = the last K matched frames' entries,
  # each eq. 6 of the one before (update_mode "replace": Deep SORT's gallery); the most similar
  # entry counts
  gallery_size: int = 1
  # both models, update_mode "occlusion": what occludes a detection in eq. 6's gamma (OCCLUDERS)
  occluders: str = "detections"
  # model="mobilenet" only:
  mobilenet_weights: str = ""  # "" = mot_jax.appearance.mobilenet.default_weights_path()
  crop_height: int = 128  # crops cut at crop_height x crop_width (Deep SORT's 128 x 64)
  crop_width: int = 64
  num_blocks: int = 19  # MobileNetV2 blocks run (19 = the 1280-d bottleneck)
  stripes: int = 1  # horizontal bands pooled separately
  crop_interpolation: str = "area"  # box -> crop resize: "area" or "linear" (Deep SORT's)
  crop_window: str = "pad"  # "pad" (rounded box, outside padded) or "clip" (Deep SORT's crop_bb)
  max_cosine_distance: float = 0.2  # Deep SORT's: pairs farther apart are rejected

  def __post_init__(self):
    if self.model not in APPEARANCE_MODELS:
      raise ValueError(f"appearance.model must be one of {APPEARANCE_MODELS}, got "
                       f"{self.model!r}")
    if not 0.0 <= self.iou_weight <= 1.0:
      raise ValueError(f"appearance.iou_weight must be in [0, 1], got {self.iou_weight!r}")
    if self.occluders not in OCCLUDERS:
      raise ValueError(f"appearance.occluders must be one of {OCCLUDERS}, got "
                       f"{self.occluders!r}")


@dataclasses.dataclass(frozen=True)
class ClassSettings:
  """One class's overrides of the 3D tracker settings; None = the shared value.

  ``mot-jax track3d`` runs one tracker per class (as AB3DMOT does), each built from
  :func:`class_config`: ``tracker.*`` and ``overlap3d`` with these fields replaced. Set them with
  ``--set per_class.pedestrian.max_age=3``.
  """
  overlap3d: str | None = None  # "iou3d", "bev_iou" or "giou3d"
  iou_gate: float | None = None  # tracker.iou_gate: admit pairs with 1 - overlap below this
  n_init: int | None = None  # tracker.n_init
  max_age: int | None = None  # tracker.max_age
  output_max_misses: int | None = None  # tracker.output_max_misses

  def __post_init__(self):
    kinds = {"overlap3d": (str, "a string"), "iou_gate": ((int, float), "a number")}
    for f in dataclasses.fields(self):
      value = getattr(self, f.name)
      kind, text = kinds.get(f.name, (int, "an int"))
      if value is not None and (isinstance(value, bool) or not isinstance(value, kind)):
        raise ValueError(f"{f.name} must be None or {text}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class PerClass:
  """Per-class overrides of the 3D tracker (KITTI's PointRCNN classes)."""
  car: ClassSettings = ClassSettings()
  pedestrian: ClassSettings = ClassSettings()
  cyclist: ClassSettings = ClassSettings()


@dataclasses.dataclass(frozen=True)
class Config:
  """Everything `mot-jax track` / `track3d` needs to build a tracker."""
  name: str = "kalman"
  motion: str = "kalman"  # 2D: "kalman" or "lstm"; 3D: "kalman3d" or "bev_lstm"
  geometry: str = "box2d"  # "box2d" (image boxes) or "box3d" (KITTI camera coordinates)
  overlap3d: str = "iou3d"  # box3d's gating overlap: "iou3d" or "bev_iou"
  kalman: KalmanConfig = KalmanConfig()
  tracker: TrackerConfig = TrackerConfig()
  appearance: AppearanceConfig = AppearanceConfig()
  lstm_weights: str = ""  # "" = the default weights committed in mot_jax/weights/
  per_class: PerClass = PerClass()  # 3D only: one tracker per class with these overrides

  def __post_init__(self):
    if self.geometry not in ("box2d", "box3d"):
      raise ValueError(f"geometry must be 'box2d' or 'box3d', got {self.geometry!r}")
    motions = MOTIONS_2D if self.geometry == "box2d" else MOTIONS_3D
    if self.motion not in motions:
      raise ValueError(f"motion must be one of {motions} for geometry {self.geometry!r}, got "
                       f"{self.motion!r}")
    if self.appearance.enabled and self.geometry != "box2d":
      raise ValueError("appearance.enabled needs geometry 'box2d' (image crops)")


def _flatten(d: dict, prefix: str = "") -> list[str]:
  out = []
  for k, v in d.items():
    if isinstance(v, dict):
      out += _flatten(v, f"{prefix}{k}.")
    else:
      out.append(f"{prefix}{k}={v!r}")
  return out


def load_config(name_or_file: str = "kalman", overrides: list[str] = ()) -> Config:
  """Returns a named or file config with ``key=value`` overrides applied.

  Raises:
    ValueError: (config_utils.ConfigError, errors.DataFormatError) an unknown name or key, a
      value of the wrong type or out of its range (the message names the key and the range),
      a malformed config file, or settings that contradict each other (:func:`check_config`).
  """
  path = Path(name_or_file)
  if name_or_file in NAMED_CONFIGS:
    if importlib.util.find_spec(f"mot_jax.configs.{name_or_file}") is None:
      raise ValueError(f"--config {name_or_file!r} is reserved for a part that is not built "
                       f"yet (see README.md, 'What works now')")
    module = importlib.import_module(f"mot_jax.configs.{name_or_file}")
    cfg = module.get_config()
  elif path.suffix == ".py" and path.is_file():
    module = exec_config_module(path)
    if not hasattr(module, "get_config"):
      raise ValueError(f"{path}: a config file must define get_config()")
    cfg = module.get_config()
    if not isinstance(cfg, Config):
      raise ValueError(f"{path}: get_config() must return a mot_jax.config.Config, got "
                       f"{type(cfg).__name__} (a dict of overrides belongs in a .json file)")
  elif path.suffix == ".json" and path.is_file():
    try:
      data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
      raise DataFormatError(path, e.lineno, f"expected JSON ({e.msg})") from None
    except UnicodeDecodeError:
      raise DataFormatError(path, None, "expected a UTF-8 JSON file") from None
    if not isinstance(data, dict):
      raise DataFormatError(path, None, "expected a JSON object of nested overrides, e.g. "
                            f'{{"tracker": {{"max_age": 50}}}}, got a {type(data).__name__}')
    cfg = apply_overrides(Config(), _flatten(data))
  else:
    raise ValueError(f"--config {name_or_file!r}: expected one of {NAMED_CONFIGS} or an "
                     f"existing .py/.json file")
  cfg = apply_overrides(cfg, list(overrides))
  check_config(cfg)
  return cfg


def check_config(cfg: Config) -> None:
  """Checks settings that depend on each other (each field checks its own range).

  Run after all overrides, so that their order does not matter.
  """
  # The Kalman filter's ranges (noise levels, height floor) are checked where they are
  # declared (KalmanConfig.__post_init__); rebuilding runs them on the final values.
  KalmanConfig(**dataclasses.asdict(cfg.kalman))
  if cfg.appearance.enabled and cfg.appearance.model == "mobilenet":
    from mot_jax.appearance import mobilenet, parts
    app = cfg.appearance
    parts.check_mobilenet_config(app)  # ranges of the mobilenet keys, before any work
    path = Path(app.mobilenet_weights) if app.mobilenet_weights else \
        mobilenet.default_weights_path()
    if not path.is_file():
      raise ValueError(f"appearance.mobilenet_weights: MobileNetV2 weights not found at "
                       f"{path}; run the set-up step `{mobilenet.SETUP_COMMAND}` first")
  if cfg.geometry == "box3d":
    from mot_jax.tracking.geometry import OVERLAP3D_MAX_DISTANCE, OVERLAPS_3D
    for f in dataclasses.fields(cfg.per_class):
      one = class_config(cfg, f.name)
      where = (f"{f.name}, per_class.{f.name}" if getattr(cfg.per_class, f.name)
               != ClassSettings() else f"{f.name}, the shared settings")
      if one.overlap3d not in OVERLAPS_3D:
        raise ValueError(f"overlap3d ({where}) must be one of {OVERLAPS_3D}, got "
                         f"{one.overlap3d!r}")
      top = OVERLAP3D_MAX_DISTANCE[one.overlap3d]
      if one.tracker.iou_gate > top:
        raise ValueError(f"tracker.iou_gate ({where}) must be in (0, {top}] for overlap3d "
                         f"{one.overlap3d!r} (its distance 1 - overlap reaches {top}), got "
                         f"{one.tracker.iou_gate!r}")
  elif cfg.tracker.iou_gate > 1.0:
    raise ValueError(f"tracker.iou_gate must be in (0, 1] for 2D boxes (an IoU distance), got "
                     f"{cfg.tracker.iou_gate!r}")
  elif cfg.per_class != PerClass():
    raise ValueError("per_class is set but geometry is 'box2d': per-class trackers are a 3D "
                     "setting (mot-jax track3d); it would be ignored")
  if cfg.lstm_weights:
    if cfg.motion not in ("lstm", "bev_lstm"):
      raise ValueError(f"lstm_weights is set ({cfg.lstm_weights!r}) but motion is "
                       f"{cfg.motion!r}: it would be ignored (set motion=lstm or drop it)")
    base = Path(cfg.lstm_weights).with_suffix("")
    missing = [str(p) for p in (base.with_suffix(".msgpack"), base.with_suffix(".json"))
               if not p.is_file()]
    if missing:
      raise ValueError(f"lstm_weights={cfg.lstm_weights!r}: expected the weights files "
                       f"PATH.msgpack and PATH.json, missing {', '.join(missing)}")


def class_config(cfg: Config, cls: str) -> Config:
  """The single-class config of class ``cls`` ("Car", ...): ``cfg`` with that class's
  :class:`ClassSettings` applied to ``tracker`` and ``overlap3d``, and no per-class part."""
  over = getattr(cfg.per_class, cls.lower())
  fields = {f.name: getattr(over, f.name) for f in dataclasses.fields(over)
            if f.name != "overlap3d" and getattr(over, f.name) is not None}
  key = f"per_class.{cls.lower()}"
  try:
    tracker = dataclasses.replace(cfg.tracker, **fields)
  except ValueError as e:  # the range check names tracker.<field>; name the override
    raise ValueError(f"{key}: {e}") from None
  return dataclasses.replace(cfg, tracker=tracker, overlap3d=over.overlap3d or cfg.overlap3d,
                             per_class=PerClass())


def describe(cfg: Config) -> str:
  """A short label for progress bars and logs: the config's name, and its motion model where
  an override changed it (``kalman, motion=lstm``)."""
  return cfg.name if cfg.motion == cfg.name else f"{cfg.name}, motion={cfg.motion}"


def config_lines(cfg: Config) -> list[str]:
  """Every key of a config with its value, as ``--set`` takes them (``tracker.max_age=30``)."""
  lines = []
  for key in config_keys(cfg):
    value = cfg
    for part in key.split("."):
      value = getattr(value, part)
    lines.append(f"{key}={value!r}")
  return lines


def build_motion_model(cfg: Config):
  """The motion model a config names."""
  if cfg.motion == "kalman":
    from mot_jax.motion.kalman import make_kalman_motion_model
    return make_kalman_motion_model(cfg.kalman)
  if cfg.motion == "kalman3d":
    from mot_jax.motion.kalman3d import make_kalman3d_motion_model
    return make_kalman3d_motion_model()
  if cfg.motion == "bev_lstm":
    from mot_jax.motion import bev_lstm
    return bev_lstm.load_default(cfg.lstm_weights or None)
  from mot_jax.motion import lstm
  return lstm.load_default_lstm(cfg.lstm_weights or None)


def build_appearance(cfg: AppearanceConfig):
  """(SlotExtras, CostTerm) of the appearance part (Siamese or MobileNetV2), or (None, None)
  when off. ``appearance.occluders`` applies to either part that reads occluders (eq. 6)."""
  if not cfg.enabled:
    return None, None
  from mot_jax.appearance import parts, siamese
  if cfg.model == "mobilenet":
    extras, cost = parts.mobilenet_parts(cfg)
  else:
    params, scfg = siamese.load_default(cfg.weights or None)
    over = {k: getattr(cfg, k) for k in ("amplitude", "rate", "max_cost", "update_mode",
                                         "fixed_gamma") if getattr(cfg, k) is not None}
    scfg = dataclasses.replace(scfg, **over)
    extras = parts.template_extras(params, scfg, cfg.gallery_size)
    cost = parts.appearance_cost(scfg, cfg.iou_weight)
  coasting = cfg.occluders == "detections+coasting" and extras.needs_occluders
  return dataclasses.replace(extras, coasting_occlude=coasting), cost


def build_geometry(cfg: Config):
  if cfg.geometry == "box3d":
    return box3d(cfg.overlap3d, cfg.tracker.class_aware)
  return box2d(cfg.tracker.class_aware)


def build_tracker(cfg: Config) -> Tracker:
  """The tracker a config describes: its geometry, motion model, cost term and extras."""
  extras, cost = build_appearance(cfg.appearance)
  return Tracker(build_motion_model(cfg), cfg.tracker, geometry=build_geometry(cfg), cost=cost,
                 extras=extras)
