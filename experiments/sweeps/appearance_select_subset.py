"""The documented 3-entry subset of experiments/sweeps/appearance_select.py: the full grid's
three Siamese (``kalman_appearance``) choices, in grid order. Selection among them must make
the full grid's choice in each fold (each is the best of a superset), and the rows they give
must equal the README's. About 5 min with 2 workers on quiet 2 cores: ``mot-jax sweep experiments/sweeps/appearance_select_subset.py
--workdir runs/appearance/select_cache --out runs/appearance/select_subset --workers 2``."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import appearance_select  # noqa: E402


def get_sweep():
  return appearance_select.get_sweep(subset=True)
