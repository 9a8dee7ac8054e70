"""Parts found by name: one registry of geometries, motion models, cost terms, matchers and
output boxes.

A part is registered once, by the module that defines it, as a :class:`PartSpec`: its kind, its
name, the frozen dataclass of its settings (the config subtree it owns, ``<name>.*``) and a
builder that turns the settings into the part's record (:mod:`mot_jax.contracts`). A config
names parts (``motion="lstm"``, a stage's ``cost="siamese"``); :mod:`mot_jax.config` resolves
them here, so a new part is one module plus its settings: no edit to the frame loop, the
builders or the command line (big_vision resolves ``config.model_name`` the same way).

Built-in parts are found by module name: motion model ``NAME`` lives in
``mot_jax/motion/NAME.py`` and cost term ``NAME`` in ``mot_jax/costs/NAME.py`` (or in another
module of that package, which is then imported too); geometries, matchers and output boxes are
core modules of :mod:`mot_jax.tracking`. A part defined anywhere
else (a user's module, a test) is registered by calling :func:`register` before the config is
loaded.
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from collections.abc import Callable
from typing import Any

from mot_jax.errors import ConfigError, InputError

KINDS = ("geometry", "motion", "cost", "matcher", "output")
# Packages whose module NAME registers the part NAME of that kind (imported on first use).
_PACKAGES = {"motion": "mot_jax.motion", "cost": "mot_jax.costs"}
# Core modules that register every part of their kind when imported.
_CORE = {"geometry": "mot_jax.tracking.geometry", "matcher": "mot_jax.tracking.association",
         "output": "mot_jax.tracking.outputs"}


@dataclasses.dataclass(frozen=True)
class BuildContext:
  """What a builder may read besides its own settings.

  Attributes:
    settings: ``subtree name -> settings`` of every part the config uses (its own included).
    tracker: the config's :class:`~mot_jax.tracking.tracker.TrackerConfig`.
    geometry: the built :class:`~mot_jax.contracts.Geometry` (None while building it).
    motion: the built :class:`~mot_jax.contracts.MotionModel` (None while building the
      geometry or the motion model itself).
    stages: the config's enabled association stages (a cost term may compute less where every
      stage that reads it also gates by it; empty: unknown).
  """
  settings: dict
  tracker: Any
  geometry: Any = None
  motion: Any = None
  stages: tuple = ()


@dataclasses.dataclass(frozen=True)
class PartSpec:
  """A registered part.

  Attributes:
    kind: one of :data:`KINDS`.
    name: the name configs use; also its settings' key prefix (``NAME.field``).
    build: ``(settings, ctx: BuildContext) -> record`` (a Geometry, MotionModel, CostTerm,
      Matcher or OutputBox); raises :class:`~mot_jax.errors.ConfigError` for settings it
      cannot honour.
    settings: the frozen dataclass of its settings (its ``__post_init__`` checks each field's
      range), or None for a part without settings.
    doc: one line for ``mot-jax config parts``.
    geometries: the geometries it works with (empty: any).
    reads: ``(settings) -> names`` of other parts whose settings its build also reads (the
      LSTM's own Kalman filter reads ``kalman.*``).
    unread: ``(settings) -> {field: why}``: its fields that these settings leave unread (eq. 6's
      ``fixed_gamma`` outside ``update_mode="fixed"``); setting one is refused.
    resolve: ``(settings) -> settings`` with values that come from files filled in (the values
      stored with a part's weights), so that ``mot-jax config show`` prints what runs.
    warps: a motion part whose model has a ``warp`` (camera-motion compensation reads
      ``cmc.*`` only with such a part).
  """
  kind: str
  name: str
  build: Callable[[Any, BuildContext], Any]
  settings: type | None = None
  doc: str = ""
  geometries: tuple[str, ...] = ()
  reads: Callable[[Any], tuple[str, ...]] | None = None
  unread: Callable[[Any], dict[str, str]] | None = None
  resolve: Callable[[Any], Any] | None = None
  warps: bool = False

  def default_settings(self):
    return None if self.settings is None else self.settings()


_REGISTRY: dict[tuple[str, str], PartSpec] = {}


def register(spec: PartSpec) -> PartSpec:
  """Registers (or replaces) a part; returns it. A part's name is its settings' key prefix, so
  two parts with settings cannot share a name across kinds."""
  if spec.kind not in KINDS:
    raise InputError(f"part kind must be one of {KINDS}, got {spec.kind!r}")
  for (kind, name), other in _REGISTRY.items():
    if name == spec.name and kind != spec.kind and (other.settings or spec.settings):
      raise InputError(f"part name {spec.name!r} is taken by the {kind} part: its settings "
                       f"would share the key prefix {spec.name}.*")
  _REGISTRY[(spec.kind, spec.name)] = spec
  return spec


def _import_builtin(kind: str, name: str | None = None) -> None:
  """Imports the built-in module(s) that register parts of ``kind`` (``name``'s only, when the
  kind is found by module name)."""
  if kind in _CORE:
    importlib.import_module(_CORE[kind])
    return
  package = _PACKAGES[kind]
  names = [name] if name is not None else [
      m.name for m in pkgutil.iter_modules(importlib.import_module(package).__path__)]
  for n in names:
    try:
      importlib.import_module(f"{package}.{n}")
    except ModuleNotFoundError as e:
      if e.name != f"{package}.{n}":  # the module exists but an import inside it failed
        raise


def get(kind: str, name: str) -> PartSpec:
  """The registered part ``name`` of ``kind``.

  Raises:
    ConfigError: no such part (the message lists the available ones).
  """
  spec = _REGISTRY.get((kind, name))
  if spec is None and isinstance(name, str) and name.isidentifier():
    _import_builtin(kind, name)
    spec = _REGISTRY.get((kind, name))
  if spec is None:  # a module that registers several parts (costs/overlaps3d.py)
    names = available(kind)
    spec = _REGISTRY.get((kind, name))
  if spec is None:
    raise ConfigError(f"no {kind} part named {name!r}; available: {', '.join(names)}")
  return spec


def available(kind: str) -> list[str]:
  """The names of every part of ``kind`` (built-in ones imported first)."""
  _import_builtin(kind)
  return sorted(n for k, n in _REGISTRY if k == kind)


def all_parts() -> list[PartSpec]:
  """Every part of every kind, built-ins imported (for error messages and listings)."""
  for kind in KINDS:
    _import_builtin(kind)
  return sorted(_REGISTRY.values(), key=lambda s: (KINDS.index(s.kind), s.name))


def owner(prefix: str) -> PartSpec | None:
  """The part whose settings are the ``prefix.*`` keys, or None (the registered parts first,
  then the built-in module of that name, then every built-in module)."""
  def find():
    for (_, name), spec in _REGISTRY.items():
      if name == prefix and spec.settings is not None:
        return spec
    return None

  spec = find()
  if spec is None and isinstance(prefix, str) and prefix.isidentifier():
    for kind in _PACKAGES:
      _import_builtin(kind, prefix)
    spec = find()
  if spec is None:
    all_parts()
    spec = find()
  return spec
