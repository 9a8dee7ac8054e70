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

from mot_jax.config_utils import apply_overrides
from mot_jax.motion.kalman import KalmanConfig
from mot_jax.tracking.geometry import box2d
from mot_jax.tracking.tracker import Tracker, TrackerConfig

NAMED_CONFIGS = ("kalman", "lstm", "lstm_appearance")


@dataclasses.dataclass(frozen=True)
class Config:
  """Everything `mot-jax track` needs to build a tracker."""
  name: str = "kalman"
  motion: str = "kalman"  # "kalman" or "lstm"
  kalman: KalmanConfig = KalmanConfig()
  tracker: TrackerConfig = TrackerConfig()
  lstm_weights: str = ""  # "" = the default weights committed in mot_jax/weights/

  def __post_init__(self):
    if self.motion not in ("kalman", "lstm"):
      raise ValueError(f"motion must be 'kalman' or 'lstm', got {self.motion!r}")


def _flatten(d: dict, prefix: str = "") -> list[str]:
  out = []
  for k, v in d.items():
    if isinstance(v, dict):
      out += _flatten(v, f"{prefix}{k}.")
    else:
      out.append(f"{prefix}{k}={v!r}")
  return out


def load_config(name_or_file: str = "kalman", overrides: list[str] = ()) -> Config:
  """Returns a named or file config with ``key=value`` overrides applied."""
  path = Path(name_or_file)
  if name_or_file in NAMED_CONFIGS:
    if importlib.util.find_spec(f"mot_jax.configs.{name_or_file}") is None:
      raise ValueError(f"--config {name_or_file!r} is reserved for a part that is not built "
                       f"yet (see README.md, 'What works now')")
    module = importlib.import_module(f"mot_jax.configs.{name_or_file}")
    cfg = module.get_config()
  elif path.suffix == ".py" and path.is_file():
    spec = importlib.util.spec_from_file_location(f"_mot_jax_config_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "get_config"):
      raise ValueError(f"{path}: a config file must define get_config()")
    cfg = module.get_config()
  elif path.suffix == ".json" and path.is_file():
    try:
      data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
      raise ValueError(f"{path}:{e.lineno}: expected JSON ({e.msg})") from None
    cfg = apply_overrides(Config(), _flatten(data))
  else:
    raise ValueError(f"--config {name_or_file!r}: expected one of {NAMED_CONFIGS} or an "
                     f"existing .py/.json file")
  return apply_overrides(cfg, list(overrides))


def build_motion_model(cfg: Config):
  """The motion model a config names."""
  if cfg.motion == "kalman":
    from mot_jax.motion.kalman import make_kalman_motion_model
    return make_kalman_motion_model(cfg.kalman)
  from mot_jax.motion import lstm
  return lstm.load_default_lstm(cfg.lstm_weights or None)


def build_tracker(cfg: Config) -> Tracker:
  """The tracker a config describes: its geometry, motion model, cost term and extras."""
  return Tracker(build_motion_model(cfg), cfg.tracker, geometry=box2d(cfg.tracker.class_aware))
