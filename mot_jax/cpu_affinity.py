"""Scoped single-core pinning of the whole process for latency-bound tracking on the CPU, and
inline CPU dispatch for processes that own their JAX runtime.

The tracker is one sequential loop of small kernels. Left to roam, XLA's CPU runtime hands each
small kernel between threads on different cores, which costs more than it saves on 2-core
machines (README, "Speed", measures it). :func:`single_core` pins EVERY thread of the process,
including the runtime's pool threads that already exist, to one core for the duration of a
block, and gives each thread its own previous affinity back afterwards, so a library user's
process is left as it was. It does nothing where affinity is unsupported or JAX's backend is
not the CPU (a GPU run has nothing to gain).

:func:`inline_cpu_dispatch` is the other half: by default JAX hands every CPU computation to a
runtime thread and the caller waits for it; on one core the two threads then take turns for
each of the loop's small calls. Inline dispatch runs the computation in the calling thread.
It is a setting of JAX's CPU client, so it is process-wide and must be chosen before JAX
starts: ``mot-jax`` (and its worker processes) and the benchmarks call it; a library user may
(README, "Online Python API").
"""

from __future__ import annotations

import contextlib
import os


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


@contextlib.contextmanager
def single_core(index: int = 0, enable: bool = True):
  """Pins all threads of this process to core ``allowed_cores()[index % n]`` within the block.

  Threads started inside the block inherit the pinning from their creator; they keep it after
  the block (their previous affinity is unknown), which only matters for threads that outlive
  it. Yields the core, or None when nothing was pinned.
  """
  cores = allowed_cores()
  if not enable or not cores or not _on_cpu():
    yield None
    return
  core = cores[index % len(cores)]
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


def inline_cpu_dispatch() -> bool:
  """Runs JAX's CPU computations inline in the calling thread (``jax_cpu_enable_async_dispatch
  = False``) for the rest of the process. Call it before the first JAX computation: the setting
  is read when JAX's CPU client starts. Returns False (and changes nothing) when JAX has
  already started, where the setting could no longer take effect."""
  import jax
  from jax._src import xla_bridge  # no public way to ask whether the backends started
  if xla_bridge.backends_are_initialized():
    return False
  jax.config.update("jax_cpu_enable_async_dispatch", False)
  return True
