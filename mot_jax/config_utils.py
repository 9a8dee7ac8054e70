"""Command-line overrides and JSON round trips for nested frozen-dataclass configs.

``apply_overrides(cfg, ["loss.lambda_c=0.5", "model.anchors=[-0.1,0,0.1]"])`` returns a new
config. Values are parsed with ``ast.literal_eval`` (a bare word is kept as a string) and must
match the type of the field's current value: bool for bool (True/False, or true/false as in
JSON), int for int (not bool), float for float (ints accepted), str for str, tuple for tuple
(lists accepted, elements checked against the current elements' type when there are any),
anything for a field that is currently None.
An unknown key fails with its close matches and the keys of its group.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import hashlib
import importlib.util
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mot_jax.errors import ConfigError  # noqa: F401  (re-exported: its old home)


def config_keys(cfg: Any, prefix: str = "") -> list[str]:
  """All dotted leaf keys of a nested dataclass config."""
  keys = []
  for f in dataclasses.fields(cfg):
    value = getattr(cfg, f.name)
    if dataclasses.is_dataclass(value):
      keys += config_keys(value, f"{prefix}{f.name}.")
    else:
      keys.append(f"{prefix}{f.name}")
  return keys


def parse_value(text: str) -> Any:
  """``ast.literal_eval`` of an override's value; a bare word stays a string."""
  return _parse(text)


def coerce(key: str, current: Any, value: Any) -> Any:
  """``value`` checked against the type of the field's ``current`` value (module docstring)."""
  return _coerce(key, current, value)


def _parse(text: str) -> Any:
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text  # a bare word, e.g. reg_mask=true -> "true"


_BOOL_WORDS = {"true": True, "false": False}


def _coerce(key: str, current: Any, value: Any) -> Any:
  def fail(want):
    raise ConfigError(f"{key}: expected {want} (like the current value {current!r}), got "
                      f"{value!r} ({type(value).__name__})")

  if current is None:
    return value
  if isinstance(current, bool):
    if isinstance(value, str) and value.lower() in _BOOL_WORDS:
      return _BOOL_WORDS[value.lower()]  # --set tracker.class_aware=false, as JSON writes it
    if not isinstance(value, bool):
      fail("a bool (true/false)")
    return value
  if isinstance(current, int):
    if isinstance(value, bool) or not isinstance(value, int):
      fail("an int")
    return value
  if isinstance(current, float):
    if isinstance(value, str) and value.strip().lower() in ("inf", "+inf", "-inf"):
      return float(value)  # as `mot-jax config show` prints infinities (kalman.min_height)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      fail("a number")
    return float(value)
  if isinstance(current, str):
    if not isinstance(value, str):
      fail("a string")
    return value
  if isinstance(current, tuple):
    if not isinstance(value, (list, tuple)):
      fail("a list or tuple")
    if current:
      # Heterogeneous tuples (("mot17", 1.0)) are records: check position by position.
      # Homogeneous ones are sequences of any length, checked against their first element.
      record = len({type(c) for c in current}) > 1
      if record and len(value) != len(current):
        fail(f"a sequence of {len(current)} items")
      return tuple(_coerce(f"{key}[{i}]", current[i] if record else current[0], v)
                   for i, v in enumerate(value))
    return tuple(tuple(v) if isinstance(v, list) else v for v in value)
  if type(value) is not type(current):
    fail(type(current).__name__)
  return value


def _key_hint(full_key: str, root: Any) -> str:
  """The close matches of an unknown key and the keys of the deepest group it names that
  exists (not all the config's keys: a training config has ~60)."""
  keys = config_keys(root)
  close = difflib.get_close_matches(full_key, keys, n=3, cutoff=0.6)
  out = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
  parts = full_key.split(".")[:-1]
  while parts and not any(k.startswith(".".join(parts) + ".") for k in keys):
    parts.pop()
  if parts:
    group = ".".join(parts)
    return out + f"the keys of {group!r}: " + ", ".join(k for k in keys
                                                        if k.startswith(group + "."))
  groups = sorted({k.split(".")[0] for k in keys if "." in k})
  return out + (f"the groups: {', '.join(groups)}; the top-level keys: "
                f"{', '.join(k for k in keys if '.' not in k)}")


def _set(cfg: Any, path: list[str], value: Any, full_key: str, root: Any) -> Any:
  names = {f.name for f in dataclasses.fields(cfg)}
  if path[0] not in names:
    raise ConfigError(f"unknown config key {full_key!r}; {_key_hint(full_key, root)}")
  current = getattr(cfg, path[0])
  if len(path) > 1:
    if not dataclasses.is_dataclass(current):
      raise ConfigError(f"unknown config key {full_key!r}: {path[0]!r} is a value, not a group; "
                        f"{_key_hint(full_key, root)}")
    return dataclasses.replace(cfg, **{path[0]: _set(current, path[1:], value, full_key, root)})
  if dataclasses.is_dataclass(current):
    raise ConfigError(f"{full_key!r} is a config group; set one of its fields: "
                      f"{', '.join(config_keys(current, full_key + '.'))}")
  try:
    return dataclasses.replace(cfg, **{path[0]: _coerce(full_key, current, value)})
  except (TypeError, ValueError) as e:
    if isinstance(e, ConfigError):
      raise
    # The config's own range check names the key already ("tracker.max_age must be >= 0, got
    # -1"); name it only when it does not.
    text = str(e)
    raise ConfigError(text if full_key in text else f"{full_key}: {text}") from None


def apply_overrides(cfg: Any, overrides: Iterable[str]) -> Any:
  """Returns ``cfg`` with each ``"a.b=value"`` override applied, left to right.

  Raises:
    ConfigError: malformed override, unknown key (the message gives its close matches and its
      group), a value of the wrong type, or a value the config's own validation rejects.
  """
  for item in overrides:
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
      raise ConfigError(f"override {item!r} is not of the form key=value")
    cfg = _set(cfg, key.split("."), _parse(text.strip()), key, cfg)
  return cfg


def workdir_for(base: str, overrides: Iterable[str]) -> str:
  """A training run's default work folder: ``base`` without overrides, else ``base`` plus the
  overrides in a folder-name form (``runs/lstm_2d`` + ``loss.lambda_c=0.5`` ->
  ``runs/lstm_2d_loss.lambda_c-0.5``), so that an ablation never resumes (or refuses) another
  run's checkpoint. Long override lists end in a hash instead."""
  items = [o.strip() for o in overrides]
  if not items:
    return base
  slug = re.sub(r"[^A-Za-z0-9._-]+", "-", "_".join(items)).strip("-")
  if len(slug) > 60:
    slug = slug[:40] + "-" + hashlib.sha256("\n".join(items).encode()).hexdigest()[:12]
  return f"{base}_{slug}"


def check_num_steps(config: Any) -> None:
  """A training config's ``num_steps`` is at least 1 (checked before any data is read)."""
  steps = getattr(config, "num_steps", 1)
  if not isinstance(steps, int) or steps < 1:
    raise ConfigError(f"num_steps must be an int >= 1, got {steps!r}")


def to_dict(cfg: Any) -> dict:
  """A JSON-ready dict of a nested dataclass config (tuples become lists)."""
  return dataclasses.asdict(cfg)


def from_dict(cls: type, d: dict) -> Any:
  """Rebuilds a nested frozen-dataclass config of type ``cls`` from :func:`to_dict` output.

  Types come from the default instance ``cls()``: lists become tuples where the default is a
  tuple, nested groups recurse. Unknown keys raise ConfigError.
  """
  default = cls()
  return _from_dict(default, d, "")


def _from_dict(default: Any, d: dict, prefix: str) -> Any:
  names = {f.name for f in dataclasses.fields(default)}
  unknown = set(d) - names
  if unknown:
    raise ConfigError(f"unknown config keys {sorted(prefix + k for k in unknown)}")
  kw = {}
  for k, v in d.items():
    cur = getattr(default, k)
    if dataclasses.is_dataclass(cur):
      kw[k] = _from_dict(cur, v, f"{prefix}{k}.")
    elif isinstance(cur, tuple):
      kw[k] = _deep_tuple(v)
    else:
      kw[k] = v
  return dataclasses.replace(default, **kw)


def _deep_tuple(v):
  return tuple(_deep_tuple(x) for x in v) if isinstance(v, (list, tuple)) else v


def load_config_file(spec: str) -> Any:
  """Loads a config module and returns its ``get_config(...)``.

  Args:
    spec: ``path/to/config.py`` or ``path/to/config.py:variant``; the variant string is passed
      to ``get_config(variant)`` (big_vision's ``config.py:arg`` convention).
  """
  path, _, variant = spec.partition(":")
  file = Path(path)
  if not file.is_file():
    raise ConfigError(f"config file {path!r} not found" if not file.exists() else
                      f"config file {path!r} is not a file")
  module = exec_config_module(file)
  if not hasattr(module, "get_config"):
    raise ConfigError(f"{path}: a config file must define get_config()")
  try:
    cfg = module.get_config(variant) if variant else module.get_config()
  except Exception as e:  # noqa: BLE001  (a user's file: report it in one line)
    raise ConfigError(f"{path}: get_config() raised {type(e).__name__}: {e}") from e
  if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
    raise ConfigError(f"{path}: get_config() must return a config dataclass, got "
                      f"{type(cfg).__name__}")
  return cfg


def exec_config_module(file: str | os.PathLike):
  """Imports a ``.py`` config file as a module.

  Raises:
    DataFormatError: a syntax error (the file and line).
    ConfigError: the file raised while it was imported (a missing module, a bug in it): one
      line naming the file, the line in it and the exception.
  """
  import traceback
  from mot_jax.errors import DataFormatError
  file = Path(file)
  module_spec = importlib.util.spec_from_file_location(f"_config_{file.stem}", file)
  module = importlib.util.module_from_spec(module_spec)
  try:
    module_spec.loader.exec_module(module)
  except SyntaxError as e:
    raise DataFormatError(file, e.lineno, f"expected valid Python ({e.msg})") from None
  except Exception as e:  # noqa: BLE001  (a user's file: report it in one line, exit 2)
    frames = [f for f in traceback.extract_tb(e.__traceback__)
              if Path(f.filename).resolve() == file.resolve()]
    where = f"{file}:{frames[-1].lineno}" if frames else str(file)
    raise ConfigError(f"{where}: importing the config raised {type(e).__name__}: {e}") from e
  return module
