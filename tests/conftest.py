"""Shared fixtures: the real data root (skip when truly absent) and small synthetic scenes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def data_root() -> Path | None:
  env = os.environ.get("MOT_JAX_DATA")
  root = Path(env) if env else REPO.parent / "shared" / "data"
  return root if root.is_dir() else None


@pytest.fixture(scope="session")
def data():
  root = data_root()
  if root is None:
    pytest.skip("benchmark data not found: set MOT_JAX_DATA or place it at ../shared/data")
  return root


@pytest.fixture(scope="session")
def synthetic_seq(tmp_path_factory):
  from mot_jax import synthetic
  out = tmp_path_factory.mktemp("synthetic")
  return synthetic.generate_sequence(out, synthetic.SceneConfig(seed=3, num_frames=60),
                                     name="synthetic-03")
