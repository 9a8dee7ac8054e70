"""Shared fixtures: the real data root and small synthetic scenes.

Tests that need the benchmark data (``../shared/data`` or ``$MOT_JAX_DATA``) take the ``data``
(alias ``data_root``) fixture or call :func:`require_data`. A plain local ``pytest`` skips them
with a message when the data is absent; under ``MOT_JAX_REQUIRE_DATA=1`` (what ``.ci/run`` sets)
a missing data folder FAILS them instead, and any test skipped for missing data fails the run.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REQUIRE = os.environ.get("MOT_JAX_REQUIRE_DATA") == "1"
_MISSING = "benchmark data not found"
_skipped_for_data: list[str] = []


def find_data_root() -> Path | None:
  """The data root (one resolver: ``mot_jax.data.resolve_data_root``), or None if absent."""
  from mot_jax.data import resolve_data_root
  try:
    return resolve_data_root()
  except FileNotFoundError:
    return None


def require_data(*parts: str) -> Path:
  """``data_root / parts``, or skip (fail under MOT_JAX_REQUIRE_DATA=1) when it is missing."""
  root = find_data_root()
  path = root.joinpath(*parts) if root is not None else None
  if path is None or not path.exists():
    msg = (f"{_MISSING}: {path or 'no data root'} (set MOT_JAX_DATA or place the data at "
           f"../shared/data)")
    if REQUIRE:
      pytest.fail(msg)
    pytest.skip(msg)
  return path


@pytest.fixture(scope="session")
def data():
  return require_data()


@pytest.fixture(scope="session")
def data_root(data):
  return data


@pytest.fixture(scope="session")
def synthetic_seq(tmp_path_factory):
  from mot_jax import synthetic
  out = tmp_path_factory.mktemp("synthetic")
  return synthetic.generate_sequence(out, synthetic.SceneConfig(seed=3, num_frames=60),
                                     name="synthetic-03")


_made_cache = [None]


def pytest_configure(config):
  """JAX's persistent compilation cache for the session: trackers rebuilt with the same compiled
  step (most config changes are host-side or parameter values) skip XLA's compilation, which
  is most of a small test's time (a Kalman tracker's rebuild: 2.1 s CPU -> 0.2 s)."""
  import tempfile
  import jax
  cache = os.environ.get("MOT_JAX_TEST_JAX_CACHE")
  if not cache:
    cache = _made_cache[0] = tempfile.mkdtemp(prefix="mot_jax_jit_")
  jax.config.update("jax_compilation_cache_dir", cache)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


def pytest_runtest_logreport(report):
  if report.skipped and isinstance(report.longrepr, tuple):
    reason = str(report.longrepr[2])
    if "data not found" in reason or "data" in reason.lower() and "not found" in reason.lower():
      _skipped_for_data.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
  if _made_cache[0]:
    import shutil
    shutil.rmtree(_made_cache[0], ignore_errors=True)
  if REQUIRE and _skipped_for_data:
    print(f"\nMOT_JAX_REQUIRE_DATA=1 but {len(_skipped_for_data)} test(s) skipped for missing "
          f"data:\n  " + "\n  ".join(_skipped_for_data))
    session.exitstatus = 1
