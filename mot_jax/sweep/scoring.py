"""Scoring a sweep's cells with the project's evaluators, pooling cells, reading a metric.

* "mot": :mod:`mot_jax.eval.metrics` per sequence; pooled as TrackEval combines sequences
  (counts summed, metrics recomputed: :func:`mot_jax.eval.metrics.combine`).
* "kitti2d": :mod:`mot_jax.eval.kitti` per class; pooled the same way per class, ``all`` = the
  classes' counts summed.
* "kitti3d": :mod:`mot_jax.eval.kitti3d` (AB3DMOT's sAMOTA sweeps the score threshold over all
  sequences at once, so it does not pool from per-sequence numbers): pooled by evaluating the
  cells' result files together; ``all`` = the mean over the classes.
* "train": the training job's held-out evaluation (nested dict); pooling is not defined.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mot_jax.errors import ConfigError, InputError

#: Metrics where smaller is better (selection and tie-breaks flip their sign).
LOWER_IS_BETTER = ("IDsw", "FP", "FN", "Frag", "ML", "MLR", "center_err_1", "center_err_5",
                   "bev_center_err", "err_ry")


def evaluator_name(kind: str) -> str:
  if kind == "mot":
    from mot_jax.eval import metrics
    return metrics.EVALUATOR_NAME
  if kind == "kitti2d":
    from mot_jax.eval import kitti
    return kitti.EVALUATOR_NAME
  if kind == "kitti3d":
    from mot_jax.eval import kitti3d
    return kitti3d.EVALUATOR_NAME
  return "the trainer's held-out evaluation"


def _plain(x):
  if isinstance(x, Mapping):
    return {k: _plain(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_plain(v) for v in x]
  if isinstance(x, np.ndarray):
    return x.tolist()
  if isinstance(x, np.generic):
    return x.item()
  return x


def score_cell(kind: str, name: str, path: str, results_dir: Path) -> dict:
  """One sequence's metrics from ``results_dir/<name>.txt`` (JSON types)."""
  if kind == "mot":
    from mot_jax.eval import metrics
    per_seq, _ = metrics.evaluate_folders([path], results_dir)
    return _plain(next(iter(per_seq.values())))
  if kind == "kitti2d":
    from mot_jax.eval import kitti
    per_seq, _ = kitti.evaluate_kitti_2d(path, [name], results_dir)
    return _plain({c: per_seq[c][name] for c in per_seq})
  from mot_jax.eval import kitti3d
  return _plain(kitti3d.evaluate_kitti_3d(path, [name], results_dir))


def pool(kind: str, cells: Sequence[Mapping]) -> dict:
  """The pooled metrics of several cells of one entry (each ``{"metrics", "dir", "seq"}``)."""
  if not cells:
    raise InputError("pool: no cells")
  if kind == "mot":
    from mot_jax.eval import metrics
    return metrics.combine([c["metrics"] for c in cells])
  if kind == "kitti2d":
    from mot_jax.eval import metrics
    classes = list(cells[0]["metrics"])
    out = {c: metrics.combine([x["metrics"][c] for x in cells]) for c in classes}
    out["all"] = metrics.combine([out[c] for c in classes])
    return out
  if kind == "kitti3d":
    return _pool_3d(cells)
  if len(cells) != 1:
    raise InputError("a training result does not pool")
  return cells[0]["metrics"]


def _pool_3d(cells: Sequence[Mapping]) -> dict:
  if len(cells) == 1:
    res = dict(cells[0]["metrics"])
  else:
    # A summary pools the same cells many times (selection, rows, intervals, wins): each set
    # is evaluated once (a cell folder is immutable once written).
    res = dict(_evaluate_3d(cells[0]["seq"]["path"],
                            tuple(sorted((c["dir"], c["seq"]["name"]) for c in cells))))
  classes = list(res)
  res["all"] = {k: float(np.mean([res[c][k] for c in classes]))
                for k in res[classes[0]] if isinstance(res[classes[0]][k], (int, float))}
  return res


@functools.lru_cache(maxsize=512)
def _evaluate_3d(root: str, cells: tuple[tuple[str, str], ...]) -> dict:
  from mot_jax.eval import kitti3d
  with tempfile.TemporaryDirectory(prefix="mot_jax-pool3d-") as tmp:
    for folder, name in cells:
      os.symlink(Path(folder) / f"{name}.txt", Path(tmp) / f"{name}.txt")
    return _plain(kitti3d.evaluate_kitti_3d(root, [name for _, name in cells], tmp))


def value(kind: str, metrics: Mapping, metric: str) -> float:
  """A metric of a cell's or a pool's metrics: "HOTA"; KITTI "car.HOTA" (bare: ``all``);
  "train": a dotted path into the evaluation ("kitti.lstm.avg_iou").

  Raises:
    ConfigError: no such metric (the message lists what there is).
  """
  parts = metric.split(".")
  if kind in ("kitti2d", "kitti3d") and len(parts) == 1:
    parts = ["all"] + parts
  node = metrics
  for p in parts:
    if not isinstance(node, Mapping) or p not in node:
      have = sorted(k for k in (node if isinstance(node, Mapping) else {})
                    if not isinstance(node[k], (list, dict)) or isinstance(node[k], dict))
      raise ConfigError(f"metric {metric!r}: no {p!r} (have {', '.join(have[:20])})")
    node = node[p]
  if isinstance(node, (list, dict)):
    raise ConfigError(f"metric {metric!r} is not a number")
  v = float(node)
  return v


def sort_key(kind: str, metrics: Mapping, metric: str, tiebreak: Sequence[str] = ()) -> tuple:
  """The ordering of selection: higher is better (metrics in :data:`LOWER_IS_BETTER` flipped),
  each rounded to 6 digits so that float noise does not break ties."""
  out = []
  for m in (metric, *tiebreak):
    v = value(kind, metrics, m)
    v = -v if m.split(".")[-1] in LOWER_IS_BETTER else v
    out.append(round(v, 6) if math.isfinite(v) else v)
  return tuple(out)
