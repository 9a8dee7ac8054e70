"""Sweeps and batch evaluation: a grid of config overrides (and named configs, and training
jobs) crossed with sequences, optionally with selection inside folds, scored by the project's
evaluators, cached cell by cell and run on a local process pool or a Ray cluster.

``mot-jax sweep DEFINITION --out DIR`` (:mod:`mot_jax.cli`) calls :func:`run_sweep`; the
definitions are files (``experiments/sweeps/*.py``, :mod:`mot_jax.sweep.spec`).
"""

from mot_jax.sweep.spec import Entry, Fold, Sweep, Synthetic, Train, grid, load_sweep

__all__ = ["Entry", "Fold", "Sweep", "Synthetic", "Train", "grid", "load_sweep", "run_sweep"]


def run_sweep(*args, **kwargs):
  """See :func:`mot_jax.sweep.run.run_sweep`."""
  from mot_jax.sweep.run import run_sweep as _run
  return _run(*args, **kwargs)
