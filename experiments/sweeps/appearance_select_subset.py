"""The documented 16-entry subset of experiments/sweeps/appearance_select.py: the Siamese grid
(``kalman_appearance``) at stage 2 age 1 and lambda 0 / 0.5, which holds the full grid's three
Siamese choices (so its choices, and the rows they give, equal the full grid's). About 10 min
with 2 workers on 2 cores: ``mot-jax sweep experiments/sweeps/appearance_select_subset.py
--workdir runs/appearance/select_cache --out runs/appearance/select_subset --workers 2``."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import appearance_select  # noqa: E402


def get_sweep():
  return appearance_select.get_sweep(subset=True)
