"""The sweep's cache: content keys and atomic, all-or-nothing cell folders.

A cell's key is a hash of everything its numbers depend on: the resolved config (the active
``key=value`` lines of :func:`mot_jax.config.config_lines`, plus the fingerprint of any file a
value names), the code version (:func:`code_version`, a hash of the ``mot_jax`` package's
files, not git) and the input files (path, size and mtime of each). A cell folder
``cells/<key>`` appears by one rename of a finished temporary folder, so a folder that exists
is complete; a killed run leaves only ``tmp/`` debris, which the next run ignores (and clears).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import mot_jax

#: Package files that schedule, display or tabulate but compute no cell's numbers; leaving them
#: out of the code version lets the sweep's own tables or progress bar change without
#: rerunning finished cells. Everything else in the package (trackers, evaluators, runners,
#: the cell functions in ``sweep/cells.py``) is in it.
NOT_IN_CODE_VERSION = ("cli.py", "visualize.py", "sweep/__init__.py", "sweep/backends.py",
                       "sweep/spec.py", "sweep/tables.py", "sweep/plot.py", "sweep/run.py")
DONE = "result.json"


def digest(obj) -> str:
  """A stable hash (hex, 16 characters) of a JSON-able object."""
  text = json.dumps(obj, sort_keys=True, default=str)
  return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
  """A hash of the ``mot_jax`` package's source and weight files (names and contents), except
  :data:`NOT_IN_CODE_VERSION`; the same checkout gives the same value whatever git says."""
  root = Path(mot_jax.__file__).resolve().parent
  h = hashlib.sha256()
  for path in sorted(root.rglob("*")):
    rel = path.relative_to(root).as_posix()
    if (not path.is_file() or "__pycache__" in path.parts or rel in NOT_IN_CODE_VERSION
        or path.suffix not in (".py", ".json", ".msgpack")):
      continue
    h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
  return h.hexdigest()[:16]


def file_fingerprint(path: str | os.PathLike) -> list:
  """(resolved path, size, mtime in ns) of a file, or of every file in a folder (sorted); a
  missing path is ``[path, None]`` (so creating it later changes the key)."""
  path = Path(path).resolve()
  if path.is_dir():
    return [str(path), [[p.name, s.st_size, s.st_mtime_ns] for p in sorted(path.iterdir())
                        if p.is_file() for s in [p.stat()]]]
  if path.is_file():
    s = path.stat()
    return [str(path), s.st_size, s.st_mtime_ns]
  return [str(path), None]


def inputs_fingerprint(paths: Iterable[str | os.PathLike]) -> list:
  return [file_fingerprint(p) for p in paths]


def config_fingerprint(lines: Iterable[str]) -> list:
  """The config's ``key=value`` lines, each followed by the fingerprint of the files its value
  names (a weights path ``P`` stands for ``P.msgpack`` and ``P.json``), so that retraining
  into the same path changes the key."""
  out = []
  for line in lines:
    out.append(line)
    _, _, value = line.partition("=")
    value = value.strip("'\"")
    if not value or "/" not in value:
      continue
    base = Path(value)
    files = [base] if base.is_file() else [p for p in (base.with_suffix(".msgpack"),
                                                       base.with_suffix(".json"))
                                          if p.is_file()]
    out += [file_fingerprint(p) for p in files]
  return out


class CellStore:
  """``WORKDIR/cells/<key>/`` folders, each complete or absent.

  A cell folder holds :data:`DONE` (the metrics and what produced them) and the files the cell
  wrote (its tracker's result file). :meth:`write` builds it in ``WORKDIR/tmp`` and renames it
  into place; two runs finishing the same cell keep the first.
  """

  def __init__(self, workdir: str | os.PathLike):
    self.root = Path(workdir)
    self.cells = self.root / "cells"
    self.tmp = self.root / "tmp"

  def path(self, key: str) -> Path:
    return self.cells / key[:2] / key

  def done(self, key: str) -> bool:
    return (self.path(key) / DONE).is_file()

  def read(self, key: str) -> dict:
    return json.loads((self.path(key) / DONE).read_text())

  def write(self, key: str, result: Mapping, files: Mapping[str, str] = {}) -> None:
    """Writes a finished cell: ``files`` (name -> text) then :data:`DONE`, then one rename."""
    final = self.path(key)
    if final.is_dir() and self.done(key):
      return
    self.tmp.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"{key}-", dir=self.tmp))
    try:
      for name, text in files.items():
        (work / name).write_text(text)
      (work / DONE).write_text(json.dumps(result, indent=1, default=_plain) + "\n")
      final.parent.mkdir(parents=True, exist_ok=True)
      if final.exists():  # an incomplete folder of an older layout: not a finished cell
        shutil.rmtree(final)
      try:
        os.rename(work, final)
      except OSError:
        if not self.done(key):  # not a concurrent finisher of the same cell: a real failure
          raise
    finally:
      shutil.rmtree(work, ignore_errors=True)

  def clear_tmp(self) -> None:
    """Removes what killed runs left in ``tmp/`` (call when no other run uses this workdir)."""
    shutil.rmtree(self.tmp, ignore_errors=True)


def _plain(x):
  import numpy as np
  if isinstance(x, np.ndarray):
    return x.tolist()
  if isinstance(x, np.generic):
    return x.item()
  return str(x)


def write_json_atomic(path: str | os.PathLike, obj) -> None:
  from mot_jax.data.motchallenge import write_atomic
  write_atomic(path, json.dumps(obj, indent=1, default=_plain) + "\n")
