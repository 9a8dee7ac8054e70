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
  if not cache:  # made by the main process; pytest-xdist's workers inherit it and share it
    cache = _made_cache[0] = tempfile.mkdtemp(prefix="mot_jax_jit_")
    os.environ["MOT_JAX_TEST_JAX_CACHE"] = cache
  jax.config.update("jax_compilation_cache_dir", cache)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
  # The suite compiles hundreds of small programs and runs most for milliseconds: with XLA's
  # expensive optimisations off (LLVM -O0, JAX's jax_disable_most_optimizations) it takes about
  # a quarter less CPU (1400 -> 1040 s over the full suite). Results can differ in the last
  # bit, so modules that compare with values recorded from users' runs (the pinned tracking
  # scores, tests/data/frame_rate_golden.npz) are marked ``optimized`` and compile as those
  # runs did, as are the MobileNetV2 ones (long convolutions run faster optimised). The
  # subprocesses tests start (the command line) inherit the setting;
  # JAX_DISABLE_MOST_OPTIMIZATIONS=0 runs everything optimised.
  os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")
  jax.config.update("jax_disable_most_optimizations",
                    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] not in ("0", "false", ""))
  config.addinivalue_line("markers", "optimized: compile this module with XLA's full "
                          "optimisations (as users' runs do), not the suite's -O0")


# The slowest files, slowest first (their test times on a clean clone, `make test`'s
# --durations): `make test` hands whole files to its two workers in collection order
# (--dist loadfile --no-loadscope-reorder), so these start at once and the many short files
# fill in behind them; both workers then finish together instead of one running a long file
# alone at the end.
SLOW_FILES = ("test_every_key_mobilenet.py", "test_every_key_3d_b.py", "test_every_key_3d.py",
              "test_train_motion.py", "test_every_key.py", "test_bev_model.py", "test_boxes3d.py",
              "test_bev_loss.py", "test_cv.py", "test_regression.py", "test_multihost.py")


def pytest_collection_modifyitems(session, config, items):
  rank = {name: i for i, name in enumerate(SLOW_FILES)}
  items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files keep order


@pytest.fixture(autouse=True, scope="module")
def _xla_optimisation(request):
  """A module marked ``optimized`` compiles with XLA's optimisations on (autouse module
  fixtures come before the module's own, so its module fixtures compile that way too)."""
  import jax
  if request.node.get_closest_marker("optimized") is None:
    yield
    return
  before = jax.config.read("jax_disable_most_optimizations")
  jax.config.update("jax_disable_most_optimizations", False)
  try:
    yield
  finally:
    jax.config.update("jax_disable_most_optimizations", before)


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
  if _cov["on"]:
    missing = _uncovered(session)
    total = len(_module_files())
    if missing:
      print(f"\n--module-coverage: {len(missing)} of {total} mot_jax modules had no function "
            f"called by the selected tests:\n  " + "\n  ".join(missing))
      session.exitstatus = 1
    else:
      print(f"\n--module-coverage: every one of the {total} mot_jax modules had a function "
            f"called by the selected tests")


# ----------------------------------------------------------------------------- module coverage
# `make test-fast` runs `pytest -m "not slow" --module-coverage`: the session fails when a
# mot_jax module had none of its functions called by a selected test (setup, call or teardown;
# collection-time imports do not count). A module that defines no function counts once
# imported. Functions run only inside worker processes are not seen.

PKG = REPO / "mot_jax"
_cov = {"on": False, "seen": set()}


def pytest_addoption(parser):
  parser.addoption("--module-coverage", action="store_true",
                   help="fail unless every mot_jax module has a function called by a selected "
                        "test (the fast tier's check)")


def _module_files() -> dict[str, Path]:
  return {".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__"): p
          for p in sorted(PKG.rglob("*.py"))}


def _defines_functions(path: Path) -> bool:
  import ast
  return any(isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(ast.parse(path.read_text())))


def _tracer(frame, event, arg):
  # A global trace function sees one 'call' per new Python frame; returning None turns off line
  # tracing inside it, which keeps the cost to a path test per call.
  name = frame.f_code.co_filename
  if name.startswith(_PKG_PREFIX) and frame.f_code.co_name != "<module>":
    _cov["seen"].add(name)
  return None


_PKG_PREFIX = str(PKG) + os.sep


def pytest_collection_finish(session):
  if session.config.getoption("--module-coverage") and session.items:
    import sys
    import threading
    _cov["on"] = True
    threading.settrace(_tracer)
    sys.settrace(_tracer)


def _uncovered(session) -> list[str]:
  import sys
  sys.settrace(None)
  missing = []
  for name, path in _module_files().items():
    if str(path) in _cov["seen"]:
      continue
    if not _defines_functions(path) and name in sys.modules:
      continue
    missing.append(name)
  return missing
