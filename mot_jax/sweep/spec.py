"""What a sweep is: entries (a tracker config with overrides, optionally a training job) crossed
with sequences, folds for selection, and how to score.

A sweep definition is a file: ``.py`` with ``get_sweep()`` returning a :class:`Sweep`, or
``.json`` with the same fields (entries as objects, :func:`grid` blocks as ``{"grid": {...}}``).
Config keys appear only in definitions, never in this package's code: an entry's ``overrides``
are ``--set`` strings applied with :func:`mot_jax.config.load_config`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mot_jax.errors import ConfigError

KINDS = ("mot", "kitti2d", "kitti3d", "train")
TRAINERS = ("motion2d", "bev")


@dataclasses.dataclass(frozen=True)
class Train:
  """A training job in front of an entry's evaluation.

  Attributes:
    trainer: "motion2d" (the 2D LSTM, ``experiments/train_2d.py``'s trainer) or "bev"
      (``experiments/train_bev.py``'s).
    config: the training config file (``path.py[:variant]``, relative to the working folder).
    overrides: its ``key=value`` overrides.
    per_fold: train one model per fold on that fold's selection sequences (for a 2D motion
      model: the fold's MOT training sequences, the held-out ones and their KITTI twins out;
      :func:`mot_jax.sweep.train.fold_config`), instead of one model on the config's own split.
    weights_key: the tracker config key that takes the trained weights' path.
    model_overrides: the model's own config keys changed after training (tracking-time keys,
      written into a copy of the weights' JSON; the weights are reused).
  """
  trainer: str = "motion2d"
  config: str = "experiments/configs/lstm_2d.py"
  overrides: tuple[str, ...] = ()
  per_fold: bool = False
  weights_key: str = ""
  model_overrides: tuple[str, ...] = ()

  def __post_init__(self):
    if self.trainer not in TRAINERS:
      raise ConfigError(f"train.trainer must be one of {TRAINERS}, got {self.trainer!r}")
    _tuple_fields(self, ("overrides", "model_overrides"))


@dataclasses.dataclass(frozen=True)
class Entry:
  """One grid entry: a tracker config with overrides (and optionally a training job).

  Attributes:
    name: the entry's row label (unique in the sweep).
    config: a named tracker config or a config file.
    overrides: ``key=value`` strings.
    family: selection inside folds picks the best entry of each family (default: one family
      per config name).
    train: a training job whose weights the entry tracks with (or, in a "train" sweep, whose
      evaluation is the entry's result).
    values: the swept ``(key, value)`` pairs, for the plot (:func:`grid` fills them).
    metric: the selection metric of this entry's family (default: the sweep's).
  """
  name: str
  config: str = "kalman"
  overrides: tuple[str, ...] = ()
  family: str = ""
  train: Train | None = None
  values: tuple[tuple[str, Any], ...] = ()
  metric: str = ""

  def __post_init__(self):
    _tuple_fields(self, ("overrides",))
    object.__setattr__(self, "values", tuple(tuple(v) for v in self.values))
    if not self.family:
      object.__setattr__(self, "family", self.config)


@dataclasses.dataclass(frozen=True)
class Synthetic:
  """A synthetic MOTChallenge sequence generated into the sweep's workdir
  (:class:`mot_jax.synthetic.SceneConfig` fields)."""
  name: str
  scene: tuple[tuple[str, Any], ...] = ()

  def __post_init__(self):
    scene = self.scene.items() if isinstance(self.scene, Mapping) else self.scene
    object.__setattr__(self, "scene", tuple(tuple(v) for v in scene))


@dataclasses.dataclass(frozen=True)
class Fold:
  """A fold: the sequences it reports (``test``) and those it selects on (``select``; empty:
  every other sequence of the sweep)."""
  name: str
  test: tuple[str, ...]
  select: tuple[str, ...] = ()

  def __post_init__(self):
    _tuple_fields(self, ("test", "select"))


@dataclasses.dataclass(frozen=True)
class Sweep:
  """A grid of entries crossed with sequences, scored by one evaluator.

  Attributes:
    name: the sweep's name (tables, plot title).
    entries: the grid (:func:`grid` builds products of overrides).
    kind: "mot" (MOTChallenge folders, mot_jax.eval.metrics), "kitti2d" / "kitti3d" (KITTI
      tracking sequences with RRC / PointRCNN detections, mot_jax.eval.kitti / kitti3d) or
      "train" (no tracking: each entry's training evaluation is its result).
    sequences: "mot": folders relative to the data root (globs allowed) or absolute;
      "kitti*": sequence names or a seqmap name ("train", "val").
    synthetic: generated "mot" sequences, added to ``sequences``.
    kitti_root: the KITTI folder, relative to the data root or absolute.
    folds: "none" (every entry scored on every sequence), "loso" (leave one sequence out), an
      int K (K folds by sequence, seeded), or explicit :class:`Fold` records.
    metric: the selection metric ("HOTA"; KITTI: "car.HOTA", 3D "car.sAMOTA"; a bare name is
      the sum over classes in 2D, the mean in 3D; "train": e.g. "kitti.lstm.avg_iou").
    tiebreak: further metrics for ties (rounded to 6 digits), e.g. ("IDsw",).
    report: the metrics the tables show.
    pools: named sets of sequences ``(name, (sequence, ...))`` pooled in the tables besides
      "all" (default: one per sequence group, the benchmark, when there are several).
    reference: the entry that differences (and their paired bootstrap intervals) are taken
      against; "" = none.
    bootstrap: resamples of the paired bootstrap over folds (sequences without folds).
    seed: the bootstrap's and the K-fold shuffle's seed.
  """
  name: str
  entries: tuple[Entry, ...]
  kind: str = "mot"
  sequences: tuple[str, ...] = ()
  synthetic: tuple[Synthetic, ...] = ()
  kitti_root: str = "KITTI"
  folds: Any = "none"
  metric: str = "HOTA"
  tiebreak: tuple[str, ...] = ()
  report: tuple[str, ...] = ("HOTA", "IDF1", "MOTA", "IDsw")
  pools: tuple[tuple[str, tuple[str, ...]], ...] = ()
  reference: str = ""
  bootstrap: int = 2000
  seed: int = 0

  def __post_init__(self):
    _tuple_fields(self, ("entries", "sequences", "synthetic", "tiebreak", "report"))
    pools = self.pools.items() if isinstance(self.pools, Mapping) else self.pools
    object.__setattr__(self, "pools", tuple((n, tuple(seqs)) for n, seqs in pools))
    if self.kind not in KINDS:
      raise ConfigError(f"sweep {self.name!r}: kind must be one of {KINDS}, got {self.kind!r}")
    if not self.entries:
      raise ConfigError(f"sweep {self.name!r}: no entries")
    names = [e.name for e in self.entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
      raise ConfigError(f"sweep {self.name!r}: entry name {dup[0]!r} is used twice")
    if self.reference and self.reference not in names:
      raise ConfigError(f"sweep {self.name!r}: reference {self.reference!r} is not an entry "
                        f"(entries: {', '.join(names[:8])}{', ...' if len(names) > 8 else ''})")
    folds = self.folds
    if isinstance(folds, (list, tuple)):
      object.__setattr__(self, "folds", tuple(f if isinstance(f, Fold) else Fold(**f)
                                              for f in folds))
    elif not (folds in ("none", "loso") or (isinstance(folds, int) and not
                                             isinstance(folds, bool) and folds >= 2)):
      raise ConfigError(f"sweep {self.name!r}: folds must be 'none', 'loso', an int >= 2 or a "
                        f"list of folds, got {folds!r}")
    if self.kind == "train" and any(e.train is None for e in self.entries):
      raise ConfigError(f"sweep {self.name!r}: a 'train' sweep needs a train job in every entry")
    if self.bootstrap < 0:
      raise ConfigError(f"sweep {self.name!r}: bootstrap must be >= 0, got {self.bootstrap}")


def _tuple_fields(obj, names: Iterable[str]) -> None:
  for n in names:
    v = getattr(obj, n)
    if isinstance(v, str):
      raise ConfigError(f"{type(obj).__name__}.{n}: expected a list, got the string {v!r}")
    object.__setattr__(obj, n, tuple(v))


def _label(value) -> str:
  return value if isinstance(value, str) else json.dumps(value)


def grid(config: str, axes: Mapping[str, Sequence], *, fixed: Sequence[str] = (),
         family: str = "", train: Train | None = None, on: str = "tracker",
         prefix: str = "", metric: str = "") -> list[Entry]:
  """Entries for every combination of ``axes`` (key -> values), the first key varying slowest.

  Args:
    config: the tracker config of every entry.
    axes: the swept keys and their values.
    fixed: overrides every entry carries (before the swept ones).
    family: the entries' family (default: the config name).
    train: the entries' training job; ``on="train"`` sweeps its ``overrides`` and
      ``on="model"`` its ``model_overrides`` instead of the tracker's.
    prefix: the start of every entry name (default: the config name).
    metric: the family's selection metric (default: the sweep's).
  """
  if on not in ("tracker", "train", "model"):
    raise ConfigError(f"grid: on must be 'tracker', 'train' or 'model', got {on!r}")
  if on != "tracker" and train is None:
    raise ConfigError(f"grid: on={on!r} needs a train job")
  keys = list(axes)
  out = []
  for combo in itertools.product(*(axes[k] for k in keys)):
    swept = [f"{k}={_label(v)}" for k, v in zip(keys, combo)]
    t = train
    over = list(fixed)
    if on == "tracker":
      over += swept
    elif on == "train":
      t = dataclasses.replace(train, overrides=tuple(train.overrides) + tuple(swept))
    else:
      t = dataclasses.replace(train, model_overrides=tuple(train.model_overrides) + tuple(swept))
    name = ", ".join([prefix or config] + swept)
    out.append(Entry(name=name, config=config, overrides=tuple(over), family=family, train=t,
                     values=tuple(zip(keys, combo)), metric=metric))
  return out


def _entry_from_json(d: Mapping, where: str) -> list[Entry]:
  d = dict(d)
  if "grid" in d:
    axes = d.pop("grid")
    if d.get("train") is not None:
      d["train"] = Train(**d["train"])
    return grid(d.pop("config", "kalman"), axes, **d)
  if d.get("train") is not None:
    d["train"] = Train(**d["train"])
  return [Entry(**d)]


def sweep_from_dict(data: Mapping, where: str = "sweep") -> Sweep:
  """A :class:`Sweep` from a JSON-like dict (``entries``: objects or ``{"grid": ...}`` blocks)."""
  data = dict(data)
  try:
    entries = [e for d in data.pop("entries", ()) for e in _entry_from_json(d, where)]
    data["synthetic"] = [Synthetic(**s) for s in data.get("synthetic", ())]
    return Sweep(entries=tuple(entries), **data)
  except TypeError as e:  # an unknown or missing field
    raise ConfigError(f"{where}: {e}") from None


def load_sweep(path: str | os.PathLike) -> Sweep:
  """Loads a sweep definition file (``.py`` with ``get_sweep()`` or ``.json``).

  Raises:
    ConfigError: not such a file, or a malformed definition (naming the file).
    DataFormatError: a JSON file that does not parse.
  """
  from mot_jax.config_utils import exec_config_module
  from mot_jax.errors import DataFormatError, MotJaxError
  path = Path(path)
  if not path.is_file():
    raise ConfigError(f"{path}: no such sweep definition (a .py file with get_sweep() or a "
                      f".json file)")
  if path.suffix == ".py":
    module = exec_config_module(path)
    if not hasattr(module, "get_sweep"):
      raise ConfigError(f"{path}: a sweep definition must define get_sweep()")
    try:
      sweep = module.get_sweep()
    except MotJaxError:
      raise  # a field the definition got wrong: the message names it
    except Exception as e:  # noqa: BLE001  (a user's file: report it in one line)
      raise ConfigError(f"{path}: get_sweep() raised {type(e).__name__}: {e}") from e
    if not isinstance(sweep, Sweep):
      raise ConfigError(f"{path}: get_sweep() must return a mot_jax.sweep.Sweep, got "
                        f"{type(sweep).__name__}")
    return sweep
  if path.suffix == ".json":
    try:
      data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
      raise DataFormatError(path, e.lineno, f"expected JSON ({e.msg})") from None
    if not isinstance(data, dict):
      raise DataFormatError(path, None, "expected a JSON object with the Sweep fields")
    return sweep_from_dict(data, str(path))
  raise ConfigError(f"{path}: a sweep definition is a .py or .json file")



