"""The tracker's configuration: parts chosen by name, a declared list of stages, overrides that
take effect or are refused.

A :class:`Config` names its parts (``geometry``, ``motion``, ``output``, and through its
stages' ``cost`` and ``gates`` the cost terms and through ``matcher`` the matchers), holds the
frame loop's own settings (``tracker.*``), its association stages (``stages.NAME.*``), and the
settings of each part it uses (``PART.*``, owned by that part: :mod:`mot_jax.registry`). A
config may also hold per-class overrides (``per_class.CLASS.KEY``), one tracker per class as
AB3DMOT runs them: KITTI tracking honours them (``mot-jax track3d``, and ``mot-jax track
--kitti-root`` for Car and Pedestrian); a single tracker (MOTChallenge tracking, the online
API) refuses them (:func:`build_tracker`).

``--config`` takes a name (a module ``mot_jax/configs/<name>.py`` with ``get_config()``) or a
file: a ``.py`` file with ``get_config()`` or a ``.json`` file of nested overrides applied to
the default config. ``--set key=value`` overrides any key that the chosen parts read; a key that
no chosen part reads is refused with the part that would read it (an ablation row equal to
its baseline because a key did nothing is a wrong result). ``mot-jax config show NAME`` lists
exactly the keys the config reads, each with its value.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import json
from pathlib import Path
from typing import Any

from mot_jax import registry
from mot_jax.config_utils import coerce, load_config_file, parse_value
from mot_jax.errors import ConfigError, DataFormatError
from mot_jax.tracking import cmc
from mot_jax.tracking.stages import Stage, deepsort_stages, parse_cost
from mot_jax.tracking.tracker import Tracker, TrackerConfig

NAMED_CONFIGS = ("kalman", "lstm", "kalman_appearance", "lstm_appearance", "kalman3d",
                 "bev_lstm", "ab3dmot", "kalman_mobilenet", "lstm_mobilenet", "kalman_deepsort",
                 "kitti2d")
SELECTIONS = ("geometry", "motion", "output")
# The classes a config may override (KITTI's PointRCNN classes for mot-jax track3d; 2D KITTI
# tracking has Car and Pedestrian only, kitti_runner.CLASSES_2D).
PER_CLASS_NAMES = ("car", "pedestrian", "cyclist")
# The matchers that read tracker.matching (and with "max_matches" tracker.gating_constant).
_OPTIMAL = ("hungarian", "cascade")


@dataclasses.dataclass(frozen=True)
class Config:
  """Everything `mot-jax track` / `track3d` needs to build a tracker.

  Attributes:
    name: the config's name (a label; not a key).
    geometry, motion, output: the parts chosen by name (``box2d`` / ``box3d``; ``kalman``,
      ``lstm``, ``kalman3d``, ``bev_lstm``; ``posterior``, ``detection``, ``fused``).
    tracker: the frame loop's own settings (capacities, score thresholds, lifecycle).
    stages: the association stages, in order (:class:`~mot_jax.tracking.stages.Stage`).
    parts: part name -> its settings, for the parts this config uses that have settings
      (filled with defaults by :func:`resolve`).
    per_class: ((class, ("key=value", ...)), ...) applied to the shared settings to make each
      class's tracker (:func:`class_config`); KITTI tracking only (one tracker per class).
    cmc: camera-motion compensation (``cmc.*``, :mod:`mot_jax.tracking.cmc`): read with a 2D
      motion model that has a warp.
  """
  name: str = "kalman"
  geometry: str = "box2d"
  motion: str = "kalman"
  output: str = "posterior"
  tracker: TrackerConfig = TrackerConfig()
  stages: tuple[Stage, ...] = deepsort_stages()
  parts: dict = dataclasses.field(default_factory=dict)
  per_class: tuple[tuple[str, tuple[str, ...]], ...] = ()
  cmc: cmc.CMCConfig = cmc.CMCConfig()

  def settings(self, part: str):
    """The settings of ``part`` (its defaults where the config holds none)."""
    if part in self.parts:
      return self.parts[part]
    return _spec_of(part).default_settings()


# ------------------------------------------------------------------------------ parts used

def _spec_of(part: str) -> registry.PartSpec:
  spec = registry.owner(part)
  if spec is None:
    raise ConfigError(f"no part named {part!r} has settings")
  return spec


def _used_specs(cfg: Config) -> list[registry.PartSpec]:
  """The registered parts a config uses: geometry, motion, output, then the cost terms and
  matchers of every stage that can match (enabled, and with tracks to take; first use
  first)."""
  specs = [registry.get("geometry", cfg.geometry), registry.get("motion", cfg.motion),
           registry.get("output", cfg.output)]
  for st in cfg.stages:
    if st.enabled and "cost" not in _stage_unread(cfg, st):  # a stage that can match
      specs += [registry.get("cost", t) for t in st.terms]
      specs.append(registry.get("matcher", st.matcher))
  return list(dict.fromkeys(specs))


def _with_reads(cfg: Config, specs) -> list[registry.PartSpec]:
  """``specs``, each followed by the parts whose settings it also reads (the LSTM's filter:
  kalman)."""
  out = []
  for spec in specs:
    out.append(spec)
    if spec.reads is not None:
      out += [_spec_of(name) for name in spec.reads(cfg.settings(spec.name))]
  return list(dict.fromkeys(out))


def _check_parts(cfg: Config, specs) -> None:
  names = [s.name for s in cfg.stages]
  if len(set(names)) != len(names):
    raise ConfigError(f"stages: two stages share a name in {names}")
  if not any(s.enabled for s in cfg.stages):
    raise ConfigError(f"stages: every stage is disabled ({', '.join(names)}: "
                      f"stages.NAME.enabled=false); the association needs one")
  for spec in specs:
    if spec.geometries and cfg.geometry not in spec.geometries:
      raise ConfigError(f"the {spec.kind} part {spec.name!r} works with geometry "
                        f"{' or '.join(spec.geometries)}, not {cfg.geometry!r}")


def resolve(cfg: Config, *, strict: bool = True) -> Config:
  """The config with exactly the settings of the parts it uses, filled in.

  Settings of a part the config does not use are dropped when they are the part's defaults;
  otherwise (``strict``) they are an error naming the part, since they would be ignored.

  Raises:
    ConfigError: an unknown part, a part that does not fit the geometry, settings that no
      chosen part reads, a stage list without an enabled stage.
  """
  specs = _with_reads(cfg, _used_specs(cfg))
  _check_parts(cfg, specs)
  used = [s for s in specs if s.settings is not None]
  names = {s.name for s in used}
  for name, settings in cfg.parts.items():
    if name not in names and strict and settings != _spec_of(name).default_settings():
      spec = _spec_of(name)
      raise ConfigError(f"{name}.* is set but no part config {cfg.name!r} uses reads it (it "
                        f"belongs to the {spec.kind} part {name!r})")
  parts = {}
  for spec in used:
    settings = cfg.settings(spec.name)
    parts[spec.name] = spec.resolve(settings) if spec.resolve is not None else settings
  return dataclasses.replace(cfg, parts=parts)


# ------------------------------------------------------------------------------ keys

def _tracker_unread(cfg: Config) -> dict[str, str]:
  """tracker.* keys this config's parts do not read, with why."""
  enabled = [s for s in cfg.stages if s.enabled]
  out = {}
  if not any(s.matcher in _OPTIMAL for s in enabled):
    out["matching"] = "read only by the hungarian and cascade matchers"
  if "matching" in out or cfg.tracker.matching != "max_matches":
    out["gating_constant"] = "read only with tracker.matching='max_matches'"
  if all(s.detections == "high" for s in enabled):
    out["low_score_threshold"] = "read only by stages with detections 'low' or 'all'"
  if cfg.geometry == "box3d":
    out["class_aware"] = "not read in 3D: mot-jax track3d runs one tracker per class"
    out["interpolate_max_gap"] = ("not read in 3D: the offline interpolation fills 2D boxes' "
                                  "gaps (a 3D box's heading does not interpolate linearly)")
  if cfg.tracker.output_max_misses == 0:
    out["coast_score_decay"] = ("not read: tracker.output_max_misses=0 reports no track while "
                                "it is missed")
  if cfg.tracker.n_init == 1:
    for key in ("delete_tentative_on_miss", "report_tentative_at_start", "confirm_score"):
      out[key] = "not read: tracker.n_init=1 confirms every track at birth, so none is tentative"
  return out


def _cmc_unread(cfg: Config) -> dict[str, str]:
  """cmc.* keys this config does not read, with why."""
  if cfg.geometry != "box2d" or not registry.get("motion", cfg.motion).warps:
    return dict.fromkeys(_fields(cfg.cmc), f"not read: camera-motion compensation warps a 2D "
                                           f"motion state, and motion model {cfg.motion!r} "
                                           f"({cfg.geometry}) has no warp")
  return cmc.unread(cfg.cmc)


def _stage_unread(cfg: Config, st: Stage) -> dict[str, str]:
  """A stage's fields that nothing reads, with why."""
  every = [f for f in _fields(st)[1:] if f != "enabled"]
  if not st.enabled:
    return dict.fromkeys(every, f"not read: stage {st.name!r} is disabled "
                                f"(stages.{st.name}.enabled=false)")
  if st.tracks == "tentative" and cfg.tracker.n_init == 1:
    return dict.fromkeys([f for f in _fields(st)[1:] if f != "tracks"],
                         f"not read: stage {st.name!r} takes tentative tracks only and "
                         f"tracker.n_init=1 confirms every track at birth")
  if st.tracks == "all" and cfg.tracker.n_init == 1:
    return {"tracks": f"not read as 'all': tracker.n_init=1 confirms every track at birth, so "
                      f"stage {st.name!r} takes the confirmed tracks ('all' is 'confirmed')"}
  if st.tracks == "tentative":
    out = {"max_since_update": f"not read: stage {st.name!r} takes tentative tracks only "
                               f"(max_since_update limits confirmed ones)"}
    if st.matcher == "cascade" and cfg.tracker.delete_tentative_on_miss:
      out["matcher"] = (f"not read as 'cascade': the cascade orders tracks by frames since "
                        f"their last match, and the tentative tracks of stage {st.name!r} are "
                        f"all one frame old (tracker.delete_tentative_on_miss=True); it is "
                        f"'hungarian' there")
    return out
  return {}


def _fields(obj) -> list[str]:
  return [f.name for f in dataclasses.fields(obj)]


def active_keys(cfg: Config) -> dict[str, Any]:
  """Every key a (resolved) config reads, in display order, with its value."""
  keys = {k: getattr(cfg, k) for k in SELECTIONS}
  skip = _tracker_unread(cfg)
  keys.update({f"tracker.{f}": getattr(cfg.tracker, f) for f in _fields(cfg.tracker)
               if f not in skip})
  skip = _cmc_unread(cfg)
  keys.update({f"cmc.{f}": getattr(cfg.cmc, f) for f in _fields(cfg.cmc) if f not in skip})
  for st in cfg.stages:
    unread = _stage_unread(cfg, st)
    keys.update({f"stages.{st.name}.{f}": getattr(st, f) for f in _fields(st)[1:]
                 if f not in unread})
  for name, settings in cfg.parts.items():
    spec = _spec_of(name)
    unread = spec.unread(settings) if spec.unread is not None else {}
    keys.update({f"{name}.{f}": getattr(settings, f) for f in _fields(settings)
                 if f not in unread})
  if cfg.per_class:
    # Shared keys that only some class's tracker reads (the tentative stage where the shared
    # tracker confirms at birth) are keys of the config too, unless every reader overrides them.
    resolved = {cls: active_keys(class_config(cfg, cls)) for cls in PER_CLASS_NAMES}
    for cls in PER_CLASS_NAMES:
      mine = {o.partition("=")[0] for o in dict(cfg.per_class).get(cls, ())}
      for key, value in resolved[cls].items():
        if key not in keys and key not in mine:
          keys[key] = value
    for cls, overrides in cfg.per_class:
      for item in overrides:
        key, _, text = item.partition("=")
        # the class's resolved value (typed: "false" is False), the text where unread
        keys[f"per_class.{cls}.{key}"] = resolved[cls].get(key, parse_value(text))
  return keys


def config_lines(cfg: Config) -> list[str]:
  """Every key a config reads with its value, as ``--set`` takes them (``tracker.max_age=30``)."""
  return [f"{k}={v!r}" for k, v in active_keys(cfg).items()]


def _why_unread(cfg: Config, key: str) -> str:
  """Why a resolved config does not read ``key`` (the part that would read it)."""
  head, _, rest = key.partition(".")
  if head == "tracker":
    why = _tracker_unread(cfg).get(rest)
    return f"{key} is {why}" if why else f"{key} is not read"
  if head == "cmc":
    why = _cmc_unread(cfg).get(rest)
    return f"{key} is {why}" if why else f"{key} is not read"
  if head == "stages":
    stage, _, field = rest.partition(".")
    for st in cfg.stages:
      if st.name == stage and field in _stage_unread(cfg, st):
        return f"{key} is {_stage_unread(cfg, st)[field]}"
    return f"{key} is not read"
  if head == "per_class":
    return f"{key} is not read"
  own = [f"per_class.{c}.{key}" for c, over in cfg.per_class
         if any(o.partition("=")[0] == key for o in over)]
  if own:
    return (f"{key} is not read: every class tracker that reads it sets its own "
            f"({', '.join(own)})")
  spec = registry.owner(head)
  field = rest.partition(".")[0]
  if spec is not None and head in cfg.parts and spec.unread is not None:
    why = spec.unread(cfg.parts[head]).get(field)
    if why:
      return f"{key} is {why}"
  use = {"motion": f"motion={head}", "geometry": f"geometry={head}", "output": f"output={head}",
         "cost": f"a stage's cost or gates naming {head}"}.get(spec.kind if spec else "", "")
  return (f"{key} is read by the {spec.kind} part {head!r}, which config {cfg.name!r} does not "
          f"use" + (f" ({use})" if use else ""))


def _all_keys(cfg: Config) -> list[str]:
  """Every key that could be set (for 'did you mean'): this config's and every part's."""
  keys = list(active_keys(cfg))
  for spec in registry.all_parts():
    if spec.settings is not None:
      keys += [f"{spec.name}.{f.name}" for f in dataclasses.fields(spec.settings)]
  keys += [f"tracker.{f}" for f in _fields(cfg.tracker)]
  keys += [f"cmc.{f}" for f in _fields(cfg.cmc)]
  return list(dict.fromkeys(keys))


def _unknown(cfg: Config, key: str) -> ConfigError:
  close = difflib.get_close_matches(key, _all_keys(cfg), n=3, cutoff=0.6)
  hint = f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""
  groups = sorted({k.split(".")[0] for k in active_keys(cfg)})
  return ConfigError(f"unknown config key {key!r}; {hint}config {cfg.name!r} reads keys of "
                     f"{', '.join(groups)} (`mot-jax config show {cfg.name}` lists them)")


# ------------------------------------------------------------------------------ overrides

def _set_field(obj, field: str, text_value, key: str):
  """``obj`` (a frozen dataclass) with ``field`` set from a parsed value (type-checked against
  its current value; a range check in ``__post_init__`` names the key)."""
  current = getattr(obj, field)
  if isinstance(current, tuple) and isinstance(text_value, str):
    text_value = tuple(v.strip() for v in text_value.split(",") if v.strip())
  value = coerce(key, current, text_value)
  try:
    return dataclasses.replace(obj, **{field: value})
  except (TypeError, ValueError) as e:
    if isinstance(e, ConfigError):
      raise
    text = str(e)
    raise ConfigError(text if key in text else f"{key}: {text}") from None


def _set(cfg: Config, key: str, text: str) -> Config:
  """``cfg`` with one override applied (not resolved)."""
  value = parse_value(text)
  parts = key.split(".")
  head = parts[0]
  if head in SELECTIONS and len(parts) == 1:
    if not isinstance(value, str):
      raise ConfigError(f"{key}: expected a part name, got {value!r}")
    registry.get(head, value)  # an unknown part name fails here, listing the known ones
    return dataclasses.replace(cfg, **{head: value})
  if head == "tracker" and len(parts) == 2:
    if parts[1] not in _fields(cfg.tracker):
      raise _unknown(cfg, key)
    return dataclasses.replace(cfg, tracker=_set_field(cfg.tracker, parts[1], value, key))
  if head == "cmc" and len(parts) == 2:
    if parts[1] not in _fields(cfg.cmc):
      raise _unknown(cfg, key)
    return dataclasses.replace(cfg, cmc=_set_field(cfg.cmc, parts[1], value, key))
  if head == "stages" and len(parts) == 3:
    names = [s.name for s in cfg.stages]
    if parts[1] not in names:
      raise ConfigError(f"{key}: config {cfg.name!r} has no stage {parts[1]!r}; its stages: "
                        f"{', '.join(names)}")
    if parts[2] not in _fields(Stage) or parts[2] == "name":
      raise _unknown(cfg, key)
    stages = tuple(_set_field(s, parts[2], value, key) if s.name == parts[1] else s
                   for s in cfg.stages)
    return dataclasses.replace(cfg, stages=stages)
  if head == "per_class" and len(parts) >= 3:
    cls, sub = parts[1], ".".join(parts[2:])
    if cls not in PER_CLASS_NAMES:
      raise ConfigError(f"{key}: per_class takes the classes {', '.join(PER_CLASS_NAMES)}, got "
                        f"{cls!r}")
    table = dict(cfg.per_class)
    mine = [o for o in table.get(cls, ()) if o.partition("=")[0] != sub]
    table[cls] = tuple(mine) + (f"{sub}={text}",)
    return dataclasses.replace(cfg, per_class=tuple((c, table[c]) for c in PER_CLASS_NAMES
                                                    if c in table))
  if len(parts) == 2:
    spec = registry.owner(head)
    if spec is not None:
      settings = cfg.settings(head)
      if parts[1] not in _fields(settings):
        raise _unknown(cfg, key)
      return dataclasses.replace(cfg, parts={**cfg.parts,
                                             head: _set_field(settings, parts[1], value, key)})
  raise _unknown(cfg, key)


def split_override(item: str) -> tuple[str, str]:
  key, sep, text = item.partition("=")
  key = key.strip()
  if not sep or not key:
    raise ConfigError(f"override {item!r} is not of the form key=value")
  return key, text.strip()


def apply_overrides(cfg: Config, overrides) -> tuple[Config, list[str]]:
  """``cfg`` with every ``key=value`` applied left to right (not resolved), and the keys."""
  keys = []
  for item in overrides:
    key, text = split_override(item)
    cfg = _set(cfg, key, text)
    keys.append(key)
  return cfg, keys


def _check_read(cfg: Config, keys, where: str = "") -> None:
  """Every key in ``keys`` is read by the (resolved) config, or a ConfigError says who would."""
  active = active_keys(cfg)
  for key in keys:
    if key not in active and not key.startswith("per_class."):
      raise ConfigError(f"{where}{_why_unread(cfg, key)}")


# ------------------------------------------------------------------------------ loading

def _named(name: str) -> Config:
  module = importlib.import_module(f"mot_jax.configs.{name}")
  return module.get_config()


def _flatten(d: dict, prefix: str = "") -> list[str]:
  out = []
  for k, v in d.items():
    if isinstance(v, dict):
      out += _flatten(v, f"{prefix}{k}.")
    else:
      out.append(f"{prefix}{k}={v!r}")
  return out


def _base(name_or_file: str) -> Config:
  path = Path(name_or_file)
  if name_or_file in NAMED_CONFIGS:
    return _named(name_or_file)
  if path.suffix == ".py" and path.is_file():
    cfg = load_config_file(str(path))  # the one loader of config files (experiments' too)
    if not isinstance(cfg, Config):
      raise ConfigError(f"{path}: get_config() must return a mot_jax.config.Config, got "
                        f"{type(cfg).__name__} (a dict of overrides belongs in a .json file)")
    return cfg
  if path.suffix == ".json" and path.is_file():
    try:
      data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
      raise DataFormatError(path, e.lineno, f"expected JSON ({e.msg})") from None
    except UnicodeDecodeError:
      raise DataFormatError(path, None, "expected a UTF-8 JSON file") from None
    if not isinstance(data, dict):
      raise DataFormatError(path, None, "expected a JSON object of nested overrides, e.g. "
                            f'{{"tracker": {{"max_age": 50}}}}, got a {type(data).__name__}')
    try:
      return load_config("kalman", _flatten(data))
    except ConfigError as e:
      raise ConfigError(f"{path}: {e}") from None
  raise ConfigError(f"--config {name_or_file!r}: expected one of {', '.join(NAMED_CONFIGS)} or "
                    f"an existing .py/.json file")


def non_default_keys(cfg: Config) -> list[str]:
  """The part settings a config sets away from their defaults (``kalman.min_height``)."""
  keys = []
  for name, settings in cfg.parts.items():
    default = _spec_of(name).default_settings()
    keys += [f"{name}.{f}" for f in _fields(settings)
             if getattr(settings, f) != getattr(default, f)]
  return keys


def load_config(name_or_file: str = "kalman", overrides=()) -> Config:
  """A named or file config with ``key=value`` overrides applied, resolved and checked.

  Raises:
    ConfigError, DataFormatError: an unknown name or key, a value of the wrong type or out of
      its range (the message names the key and the range), a key that no chosen part reads
      (naming the part that would), a malformed config file.
  """
  cfg, keys = apply_overrides(_base(name_or_file), list(overrides))
  cfg = resolve(cfg, strict=False)
  # 3D: a shared key must be read by the shared tracker or by a class's (active_keys says
  # which); each class's own overrides by that class's config (class_config checks them).
  _check_read(cfg, keys)
  return cfg


def class_config(cfg: Config, cls: str) -> Config:
  """The single-class config of class ``cls`` ("Car", "car", ...): the shared settings with
  that class's ``per_class`` overrides applied, resolved, without a per-class part."""
  cls = cls.lower()
  overrides = dict(cfg.per_class).get(cls, ())
  base = dataclasses.replace(cfg, per_class=())
  where = f"per_class.{cls}: "
  try:
    one, keys = apply_overrides(base, overrides)
    one = resolve(one, strict=False)  # shared settings another class reads are not an error
    _check_read(one, keys, where)
  except ConfigError as e:
    text = str(e)
    raise ConfigError(text if text.startswith(where) else where + text) from None
  return one


def describe(cfg: Config) -> str:
  """A short label for progress bars and logs: the config's name, and its motion model where
  an override changed it (``kalman, motion=lstm``)."""
  return cfg.name if cfg.motion == cfg.name else f"{cfg.name}, motion={cfg.motion}"


def stage_summary(cfg: Config) -> list[str]:
  """One line per enabled stage: ``NAME: TRACKS x DETECTIONS, cost C, gates G, <= M, MATCHER``
  (the stage list `mot-jax config show` prints and docs/design.md shows)."""
  lines = []
  for st in cfg.stages:
    if not st.enabled:
      lines.append(f"{st.name}: disabled")
      continue
    tracks = []
    if st.tracks != "tentative":
      tracks.append("confirmed" + (f" (matched <= {st.max_since_update} frames ago)"
                                   if st.max_since_update else ""))
    if st.tracks != "confirmed":
      tracks.append("tentative")
    bound = "its bound" if st.max_cost is None else f"{st.max_cost:g}"
    cost = " + ".join(n if w == 1 else f"{w:g} {n}" for n, w in parse_cost(st.cost))
    lines.append(f"{st.name}: {' + '.join(tracks)} tracks x {st.detections}-score "
                 f"detections, cost {cost}, gates {', '.join(st.gates) or 'none'}, accept <= "
                 f"{bound}, {st.matcher}")
  return lines


# ------------------------------------------------------------------------------ building

def build_tracker(cfg: Config, motion=None, costs=None) -> Tracker:
  """The tracker a config describes, its parts built by their registered builders.

  Args:
    cfg: a config (resolved here).
    motion: a :class:`~mot_jax.contracts.MotionModel` to use instead of the one ``cfg.motion``
      names (e.g. a model just trained, not saved).
    costs: {term name: :class:`~mot_jax.contracts.CostTerm`} to use instead of the terms the
      stages name (e.g. an appearance term on untrained weights, in tests).

  Raises:
    ConfigError: ``cfg`` has ``per_class`` settings, which one tracker cannot honour (build
      one per class: :func:`mot_jax.kitti_runner.build_class_trackers`).
  """
  cfg = resolve(cfg)
  if cfg.per_class:
    keys = [f"per_class.{c}.{o.partition('=')[0]}" for c, over in cfg.per_class for o in over]
    raise ConfigError(f"{', '.join(keys)}: per-class settings need one tracker per class, "
                      f"which KITTI tracking runs (mot-jax track --kitti-root, mot-jax track3d; "
                      f"mot_jax.kitti_runner.build_class_trackers); this builds one tracker for "
                      f"every class (MOTChallenge tracking, mot_jax.make_tracker), which would "
                      f"ignore them")
  enabled = [s for s in cfg.stages if s.enabled]
  ctx = registry.BuildContext(settings=dict(cfg.parts), tracker=cfg.tracker,
                              stages=tuple(enabled))

  def build(kind, name):
    spec = registry.get(kind, name)
    # A term of a stage that cannot match (tentative tracks only under tracker.n_init=1) is
    # built on its defaults: no key of it is read.
    settings = cfg.parts[name] if name in cfg.parts else spec.default_settings()
    return spec.build(settings, ctx)

  geometry = build("geometry", cfg.geometry)
  ctx = dataclasses.replace(ctx, geometry=geometry)
  motion = motion if motion is not None else build("motion", cfg.motion)
  ctx = dataclasses.replace(ctx, motion=motion)
  terms = dict.fromkeys(t for s in enabled for t in s.terms)
  matchers = dict.fromkeys(s.matcher for s in enabled)
  given = dict(costs or {})
  return Tracker(geometry, motion, build("output", cfg.output),
                 costs={t: given[t] if t in given else build("cost", t) for t in terms},
                 stages=cfg.stages,
                 matchers={m: build("matcher", m) for m in matchers}, cfg=cfg.tracker,
                 cmc_cfg=cfg.cmc)
