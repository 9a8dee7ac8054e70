"""Process-level runtime settings for latency-bound tracking on the CPU: single-core pinning on a
core no other run of ours holds, inline CPU dispatch, and JAX's persistent compilation cache.

The tracker is one sequential loop of small kernels. Left to roam, XLA's CPU runtime hands each
small kernel between threads on different cores, which costs more than it saves on 2-core
machines (README, "Speed", measures it). :func:`single_core` pins EVERY thread of the process,
including the runtime's pool threads that already exist, to one core for the duration of a
block, and gives each thread its own previous affinity back afterwards, so a library user's
process is left as it was. It does nothing where affinity is unsupported or JAX's backend is
not the CPU (a GPU run has nothing to gain).

Which core: :func:`claim_core` takes the first allowed core that no other process of ours holds,
by an exclusive ``flock`` on ``<runtime dir>/core-N.lock`` (released by the kernel when the
holder exits, even when killed), so two ``mot-jax track`` runs started side by side, or the
workers of one pool, land on different cores. When every allowed core is held, nothing is
pinned (sharing a pinned core halves both runs; the scheduler does better).

:func:`inline_cpu_dispatch`: by default JAX hands every CPU computation to a runtime thread and
the caller waits for it; on one core the two threads then take turns for each of the loop's
small calls. Inline dispatch runs the computation in the calling thread. It is a setting of
JAX's CPU client, so it is process-wide and must be chosen before JAX starts: ``mot-jax`` (and
its worker processes) and the benchmarks call it; a library user may (README, "Online Python
API").

:func:`enable_compile_cache`: JAX's persistent compilation cache in a user cache folder, so that
the tracker's steps compiled by one process are loaded, not compiled, by the next one (a
second ``mot-jax track``, every worker of a sweep). :class:`CompileCounter` counts, through
``jax.monitoring``, what was compiled and what came from that cache.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from pathlib import Path

#: ``MOT_JAX_NO_COMPILE_CACHE=1`` turns the persistent compilation cache off (as
#: ``--no-compile-cache`` does); ``MOT_JAX_COMPILE_CACHE=DIR`` moves it.
NO_CACHE_ENV = "MOT_JAX_NO_COMPILE_CACHE"
CACHE_DIR_ENV = "MOT_JAX_COMPILE_CACHE"


def _threads() -> list[int]:
  try:
    return [int(t) for t in os.listdir("/proc/self/task")]
  except OSError:
    return [0]


def _on_cpu() -> bool:
  import jax
  return jax.default_backend() == "cpu"


def allowed_cores() -> list[int]:
  return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


def _lock_dir() -> Path:
  base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
  path = Path(base) / f"mot_jax-cores-{os.getuid()}"
  path.mkdir(mode=0o700, parents=True, exist_ok=True)
  return path


class CoreClaim:
  """A core this process holds (an exclusive lock on its lock file) until :meth:`release` or
  the process's exit. ``core`` is None when no core could be claimed."""

  def __init__(self, core: int | None, fd: int | None):
    self.core, self._fd = core, fd

  def release(self) -> None:
    if self._fd is not None:
      os.close(self._fd)  # closing the descriptor drops the flock
      self._fd = None


def claim_core() -> CoreClaim:
  """Claims the first allowed core that no other process of ours holds (module docstring)."""
  cores = allowed_cores()
  try:
    folder = _lock_dir()
  except OSError:
    return CoreClaim(cores[0] if cores else None, None)  # nowhere to lock: the old behaviour
  for core in cores:
    fd = os.open(folder / f"core-{core}.lock", os.O_RDWR | os.O_CREAT, 0o600)
    try:
      fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
      os.close(fd)
      continue
    return CoreClaim(core, fd)
  return CoreClaim(None, None)


@contextlib.contextmanager
def pinned_to(core: int | None):
  """Pins all threads of this process to ``core`` within the block (nothing when None, where
  affinity is unsupported, or off the CPU backend). Yields the core, or None.

  Threads started inside the block inherit the pinning from their creator; they keep it after
  the block (their previous affinity is unknown), which only matters for threads that outlive
  it.
  """
  if core is None or not allowed_cores() or not _on_cpu():
    yield None
    return
  saved = {}
  for tid in _threads():
    try:
      saved[tid] = os.sched_getaffinity(tid)
      os.sched_setaffinity(tid, {core})
    except OSError:  # the thread ended meanwhile
      pass
  try:
    yield core
  finally:
    for tid, mask in saved.items():
      try:
        os.sched_setaffinity(tid, mask)
      except OSError:
        pass


@contextlib.contextmanager
def single_core(enable: bool = True):
  """Within the block, pins this process to a core claimed with :func:`claim_core` (released at
  the end). Yields the core, or None when nothing was pinned (disabled, every core held by
  other runs of ours, no affinity support, not the CPU backend)."""
  if not enable:
    yield None
    return
  claim = claim_core()
  try:
    with pinned_to(claim.core) as core:
      yield core
  finally:
    claim.release()


def backends_started() -> bool:
  """Whether JAX's backends have started (after which client settings no longer apply).

  JAX has no public query; its config refuses to change a client setting once the backends
  exist, so we ask it to change one (``jax_cpu_get_local_topology_timeout_minutes``) and put it
  back.
  """
  import jax
  name = "jax_cpu_get_local_topology_timeout_minutes"
  value = jax.config.values[name]
  try:
    jax.config.update(name, value + 1)
  except RuntimeError:
    return True
  jax.config.update(name, value)
  return False


def inline_cpu_dispatch() -> bool:
  """Runs JAX's CPU computations inline in the calling thread (``jax_cpu_enable_async_dispatch
  = False``) for the rest of the process. Call it before the first JAX computation: the setting
  is read when JAX's CPU client starts. Returns False (and changes nothing) when JAX has
  already started, where the setting could no longer take effect."""
  import jax
  if backends_started():
    return False
  jax.config.update("jax_cpu_enable_async_dispatch", False)
  return True


def default_cache_dir() -> Path:
  """``$MOT_JAX_COMPILE_CACHE``, else ``$XDG_CACHE_HOME/mot_jax/jax_cache`` (``~/.cache``)."""
  if os.environ.get(CACHE_DIR_ENV):
    return Path(os.environ[CACHE_DIR_ENV])
  base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
  return Path(base) / "mot_jax" / "jax_cache"


_CACHE = []  # the folder enable_compile_cache turned on in this process


def compile_cache_dir() -> Path | None:
  """The persistent compilation cache folder this process uses, or None (off)."""
  return _CACHE[0] if _CACHE else None


def setup_process(compile_cache: bool | str | os.PathLike | None = True) -> Path | None:
  """What a process that owns its JAX runtime sets first (``mot-jax``, its workers, a sweep's
  workers): inline CPU dispatch and the persistent compilation cache (True: the default
  folder; a folder; False or None: off). Returns the cache folder or None."""
  inline_cpu_dispatch()
  if compile_cache is None or compile_cache is False:
    return None
  return enable_compile_cache(folder=None if compile_cache is True else compile_cache)


def enable_compile_cache(enable: bool = True, folder: str | os.PathLike | None = None
                         ) -> Path | None:
  """Turns on JAX's persistent compilation cache in ``folder`` (default
  :func:`default_cache_dir`) for the rest of the process; returns the folder, or None when off
  (``enable`` False or ``$MOT_JAX_NO_COMPILE_CACHE`` set).

  Every compiled computation is cached, however small or quick to compile: the tracker's steps
  compile in a fraction of a second each, under JAX's default thresholds (1 s), and there are
  several per detection capacity.
  """
  if not enable or os.environ.get(NO_CACHE_ENV, "") not in ("", "0"):
    return None
  import jax
  path = Path(folder) if folder is not None else default_cache_dir()
  try:
    path.mkdir(parents=True, exist_ok=True)
  except OSError:
    return None  # an unwritable home: run without the cache rather than fail
  jax.config.update("jax_compilation_cache_dir", str(path))
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
  _CACHE[:] = [path]
  return path


class CompileCounter:
  """Counts XLA compilations and persistent-cache loads of this process (``jax.monitoring``
  events), and the seconds spent compiling, from its creation on; :meth:`close` stops it."""

  _HIT = "/jax/compilation_cache/cache_hits"
  _MISS = "/jax/compilation_cache/cache_misses"
  _COMPILE = "/jax/core/compile/backend_compile_duration"

  def __init__(self):
    import jax.monitoring as monitoring
    self.hits = self.misses = self.compiles = 0
    self.compile_seconds = 0.0
    self._monitoring = monitoring
    monitoring.register_event_listener(self._event)
    monitoring.register_event_duration_secs_listener(self._duration)

  def _event(self, event: str, **_) -> None:
    if event == self._HIT:
      self.hits += 1
    elif event == self._MISS:
      self.misses += 1

  def _duration(self, event: str, seconds: float, **_) -> None:
    if event == self._COMPILE:
      self.compiles += 1
      self.compile_seconds += seconds

  def counts(self) -> dict:
    return {"compiled": self.misses if self.hits + self.misses else self.compiles,
            "cache_hits": self.hits}

  def close(self) -> None:
    with contextlib.suppress(Exception):
      self._monitoring.unregister_event_listener(self._event)
      self._monitoring.unregister_event_duration_listener(self._duration)
