"""Model weights on disk: ``<path>.msgpack`` (flax.serialization) beside ``<path>.json``.

One implementation for every network (the 2D LSTM, the BEV LSTM, the Siamese embedding): the
JSON holds the model's config (and optionally where the weights came from), the params are
restored into the shapes the config's ``init_params`` gives, and a mismatch names the parameter.
Both files are written atomically.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.errors import InputError


def save(path: str | os.PathLike, params, doc: dict) -> None:
  """Writes ``<path>.msgpack`` (the params) and ``<path>.json`` (``doc``, JSON-ready)."""
  from mot_jax.data.motchallenge import write_atomic
  path = Path(path).with_suffix("")
  path.parent.mkdir(parents=True, exist_ok=True)
  write_atomic(path.with_suffix(".msgpack"),
               flax.serialization.to_bytes(jax.device_get(params)))
  write_atomic(path.with_suffix(".json"), json.dumps(doc, indent=2) + "\n")


def read_doc(path: str | os.PathLike) -> dict:
  """The JSON document saved beside the weights."""
  path = Path(path).with_suffix(".json")
  try:
    return json.loads(path.read_text())
  except FileNotFoundError:
    raise FileNotFoundError(f"{path}: no such weights file (expected PATH.json beside "
                            f"PATH.msgpack)") from None
  except json.JSONDecodeError as e:
    raise InputError(f"{path}:{e.lineno}: expected JSON ({e.msg})") from None


def load_params(path: str | os.PathLike, init_params: Callable[[jax.Array], Any]) -> Any:
  """Restores ``<path>.msgpack`` into the shapes ``init_params(key)`` gives; checks them."""
  path = Path(path).with_suffix("")
  template = jax.eval_shape(init_params, jax.random.key(0))
  template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), template)
  file = path.with_suffix(".msgpack")
  try:
    params = flax.serialization.from_bytes(template, file.read_bytes())
  except (ValueError, TypeError, KeyError) as e:  # msgpack's decode errors are ValueErrors
    raise InputError(f"{file}: not a weights file of this model (it does not decode: "
                     f"{type(e).__name__}: {e})") from None
  for (kp, a), b in zip(jax.tree_util.tree_leaves_with_path(params), jax.tree.leaves(template)):
    if a.shape != b.shape:
      raise InputError(f"{path}: parameter {jax.tree_util.keystr(kp)} has shape {a.shape}, "
                       f"the config expects {b.shape}")
  return jax.tree.map(jnp.asarray, params)


def load(path: str | os.PathLike, parse_config: Callable[[dict], Any],
         init_params: Callable[[Any, jax.Array], Any]) -> tuple[Any, Any]:
  """(params, config) from ``<path>.{msgpack,json}``; ``parse_config(doc) -> config``."""
  config = parse_config(read_doc(path))
  return load_params(path, functools.partial(init_params, config)), config


def weights_files(path: str | os.PathLike, key: str) -> Path:
  """``path`` without its suffix, after checking that PATH.msgpack and PATH.json exist.

  Raises:
    ConfigError: naming the config ``key`` that gave the path and the missing files.
  """
  from mot_jax.errors import ConfigError
  base = Path(path).with_suffix("")
  missing = [str(p) for p in (base.with_suffix(".msgpack"), base.with_suffix(".json"))
             if not p.is_file()]
  if missing:
    raise ConfigError(f"{key}={str(path)!r}: expected the weights files PATH.msgpack and "
                      f"PATH.json, missing {', '.join(missing)}")
  return base
