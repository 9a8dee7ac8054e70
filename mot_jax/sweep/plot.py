"""The sweep's plot: the selection metric (pooled over all sequences) against each swept value,
one panel per swept key; each entry a point, the best entry at each value joined by a line."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path


def plot_sweep(summary: Mapping, sweep, path: Path) -> Path | None:
  """Writes ``path`` (PNG); None when no entry has swept values."""
  keys = list(dict.fromkeys(k for e in sweep.entries for k, _ in e.values))
  if not keys:
    return None
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  metric = summary["metric"] if summary["metric"] in summary["report"] else summary["report"][0]
  score = {p["row"]: p["metrics"][metric] for p in summary["pooled"] if p["set"] in ("all", "-")}
  fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.2), squeeze=False)
  for ax, key in zip(axes[0], keys):
    points = [(dict(e.values)[key], score[e.name]) for e in sweep.entries
              if key in dict(e.values) and e.name in score]
    labels = list(dict.fromkeys(str(v) for v, _ in points))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v, _ in points)
    x = [v if numeric else labels.index(str(v)) for v, _ in points]
    ax.scatter(x, [y for _, y in points], s=14, alpha=0.6)
    best = {}
    for xi, (_, y) in zip(x, points):
      best[xi] = max(best.get(xi, y), y)
    xs = sorted(best)
    ax.plot(xs, [best[v] for v in xs], "-", lw=1)
    if not numeric:
      ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
    ax.set_xlabel(key, fontsize=8)
    ax.set_ylabel(f"{metric} (pooled)", fontsize=8)
    ax.grid(alpha=0.3)
  fig.suptitle(f"sweep {summary['sweep']}", fontsize=9)
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path
