"""A sweep's results as tables: pooled per set of sequences (with paired bootstrap intervals
against a reference entry), per fold (the entry selection chose and its held-out score), per
sequence; Markdown and JSON.

Pooling follows the evaluator (:func:`mot_jax.sweep.scoring.pool`): counts summed over the
sequences, metrics recomputed, as TrackEval combines sequences. The paired bootstrap resamples
units (folds, or sequences without folds) with replacement, the same resample for a row and
the reference, and recomputes the pooled difference; the interval is its 2.5 / 97.5
percentiles (``bootstrap`` resamples, seeded). KITTI 3D's metrics pool by evaluating the
result files together (sAMOTA sweeps its thresholds over all of them, MOTA is taken at its best
threshold), so a resample holding a unit twice cannot be pooled: there the difference reported
is the per-unit differences' mean weighted by the class's ground-truth count, with the
bootstrap interval of that same mean (the pooled difference is not that statistic, and an
interval of one around the other can miss it: the columns' difference is the pooled one).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from mot_jax.sweep import scoring


@dataclasses.dataclass(frozen=True)
class Unit:
  """A fold (or, without folds, one sequence): what the bootstrap resamples."""
  name: str
  test: tuple[str, ...]
  select: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Row:
  """A table row: an entry, or the entry selection chose per fold within a family."""
  name: str
  entry: str = ""  # the entry (plain rows)
  family: str = ""  # the family (selected rows)


def choose(kind: str, candidates: Sequence[str], pooled: Callable[[str], Mapping], metric: str,
           tiebreak: Sequence[str]) -> tuple[str, Mapping]:
  """The best candidate by ``metric`` (then the tie-breaks, then the earlier entry)."""
  best, best_key, best_metrics = None, None, None
  for name in candidates:
    m = pooled(name)
    key = scoring.sort_key(kind, m, metric, tiebreak)
    if best is None or key > best_key:
      best, best_key, best_metrics = name, key, m
  return best, best_metrics


def paired_bootstrap(kind: str, row_units: Sequence[Sequence], ref_units: Sequence[Sequence],
                     metrics: Sequence[str], num: int, seed: int) -> dict:
  """{metric: (difference, 2.5 %, 97.5 %)} of a row against the reference: the pooled
  difference, or for KITTI 3D the gt-weighted mean of the per-unit ones (module docstring).

  Args:
    row_units, ref_units: per unit, the cells (pool inputs) of the row and of the reference.
  """
  def pooled(units, idx):
    return scoring.pool(kind, [c for i in idx for c in units[i]])

  n = len(row_units)
  allidx = list(range(n))
  if kind == "kitti3d":
    return _per_unit_bootstrap(pooled, row_units, ref_units, metrics, num, seed)
  a, b = pooled(row_units, allidx), pooled(ref_units, allidx)
  point = {m: scoring.value(kind, a, m) - scoring.value(kind, b, m) for m in metrics}
  if num <= 0 or n < 2:
    return {m: (point[m], math.nan, math.nan) for m in metrics}
  rng = np.random.default_rng(seed)
  diffs = {m: np.empty(num) for m in metrics}
  for k in range(num):
    idx = rng.integers(0, n, n)
    pa, pb = pooled(row_units, idx), pooled(ref_units, idx)
    for m in metrics:
      diffs[m][k] = scoring.value(kind, pa, m) - scoring.value(kind, pb, m)
  return {m: (point[m], float(np.percentile(diffs[m], 2.5)),
              float(np.percentile(diffs[m], 97.5))) for m in metrics}


def _per_unit_bootstrap(pooled, row_units, ref_units, metrics, num: int, seed: int) -> dict:
  """KITTI 3D's :func:`paired_bootstrap`: sAMOTA sweeps its score thresholds over the pooled
  result files, so a resample with a unit twice cannot be pooled; the difference and its
  interval are of the per-unit differences' mean weighted by the class's ground-truth count in
  the unit (a unit with few objects of a class weighs little). Not the pooled difference even
  for MOTA: each unit's MOTA is at that unit's best score threshold, the pool's at one
  threshold for all."""
  n = len(row_units)
  kind = "kitti3d"
  per_unit = {m: np.empty(n) for m in metrics}
  weight = {m: np.ones(n) for m in metrics}
  for i in range(n):
    pa, pb = pooled(row_units, [i]), pooled(ref_units, [i])
    for m in metrics:
      per_unit[m][i] = scoring.value(kind, pa, m) - scoring.value(kind, pb, m)
      cls = m.split(".")[0] if "." in m else "all"
      if isinstance(pb.get(cls), Mapping) and "num_gt" in pb[cls]:
        weight[m][i] = float(pb[cls]["num_gt"])

  def mean(d, w):  # over the last axis
    d = np.nan_to_num(d, posinf=0.0, neginf=0.0)
    return (d * w).sum(axis=-1) / np.maximum(w.sum(axis=-1), 1e-12)
  if num <= 0 or n < 2:
    return {m: (float(mean(per_unit[m], weight[m])), math.nan, math.nan) for m in metrics}
  idx = np.random.default_rng(seed).integers(0, n, (num, n))
  out = {}
  for m in metrics:
    boot = mean(per_unit[m][idx], weight[m][idx])
    out[m] = (float(mean(per_unit[m], weight[m])), float(np.percentile(boot, 2.5)),
              float(np.percentile(boot, 97.5)))
  return out


_COUNTS = ("IDsw", "FP", "FN", "Frag", "MT", "ML", "PT", "TP", "IDTP", "IDFP", "IDFN")
_ONE_DECIMAL = ("MOTA", "MOTP", "IDF1", "HOTA", "DetA", "AssA", "LocA", "MTR", "MLR", "IDP",
                "IDR")


def wins(kind: str, row_units: Sequence[Sequence], ref_units: Sequence[Sequence],
         metric: str) -> int:
  """The units where the row is better than the reference on ``metric``."""
  better = 0
  for a, b in zip(row_units, ref_units):
    ka = scoring.sort_key(kind, scoring.pool(kind, a), metric)
    kb = scoring.sort_key(kind, scoring.pool(kind, b), metric)
    better += ka > kb
  return better


def _fmt(v: float, metric: str) -> str:
  if isinstance(v, float) and not math.isfinite(v):
    return "-"
  last = metric.split(".")[-1]
  if last in _COUNTS:
    return f"{v:.0f}"
  if last in _ONE_DECIMAL:
    return f"{v:.1f}"
  return f"{v:.2f}" if abs(v) >= 10 else f"{v:.3f}"


def _fmt_diff(d: tuple, metric: str) -> str:
  point, lo, hi = d
  f = lambda v: ("+" if v >= 0 else "") + _fmt(v, metric)  # noqa: E731
  return f(point) if not math.isfinite(lo) else f"{f(point)} [{f(lo)}, {f(hi)}]"


def markdown(summary: Mapping) -> str:
  """The Markdown tables of :func:`mot_jax.sweep.run.summarize`'s summary."""
  s = summary
  report = s["report"]
  lines = [f"# Sweep {s['sweep']}", "",
           f"{s['entries_count']} entries x {s['sequences_count']} sequences "
           f"({s['kind']}); folds: {s['folds_desc']}; selection by {s['metric']}"
           + (f" (ties: {', '.join(s['tiebreak'])})" if s["tiebreak"] else "")
           + f". Evaluator: {s['evaluator']}. Code version {s['code_version']}.", ""]
  ref = s["reference"]
  if ref:
    lines += [f"d = row - `{ref}`, with a paired bootstrap 95 % interval over "
              f"{s['unit_kind']} ({s['bootstrap']} resamples, seed {s['seed']})"
              + ("; for KITTI 3D, d is the per-fold differences' mean weighted by the "
                 "class's ground-truth count and the interval that mean's (the 3D metrics pool "
                 "by evaluating the result files together, so the columns' difference, the "
                 "pooled one, cannot be resampled)" if s["kind"] == "kitti3d" else "")
              + ".", ""]
  head = "| set | row | units | " + " | ".join(report)
  head += (" | " + " | ".join(f"d {m}" for m in report)
           + f" | units with better {s['metric']}") if ref else ""
  lines += ["## Pooled", "", head + " |",
            "|---|---|---:|" + "---:|" * (len(report) * (2 if ref else 1) + bool(ref))]
  for p in s["pooled"]:
    cells = [_fmt(p["metrics"][m], m) for m in report]
    if ref:
      cells += [_fmt_diff(p["diff"][m], m) if p.get("diff") else "" for m in report]
      cells.append(f"{p['wins']} / {p['units']}" if "wins" in p else "")
    lines.append(f"| {p['set']} | {p['row']} | {p['units']} | " + " | ".join(cells) + " |")
  if s["folds"]:
    lines += ["", "## Per fold", "",
              "| fold | family | chosen | on its selection | " + " | ".join(report) + " |",
              "|---|---|---|---:|" + "---:|" * len(report)]
    for f in s["folds"]:
      m = f.get("metric", s["metric"])
      sel = "-" if f["select_score"] is None else f"{m} {_fmt(f['select_score'], m)}"
      lines.append(f"| {f['fold']} | {f['family']} | {f['chosen']} | {sel} | "
                   + " | ".join(_fmt(f["test"][m], m) for m in report) + " |")
  if s["sequences"]:
    lines += ["", "## Per sequence", "", "| sequence | entry | " + " | ".join(report) + " |",
              "|---|---|" + "---:|" * len(report)]
    for r in s["sequences"]:
      lines.append(f"| {r['sequence']} | {r['entry']} | "
                   + " | ".join(_fmt(r["metrics"][m], m) for m in report) + " |")
  return "\n".join(lines) + "\n"
