"""Where a sweep's cells run: this process (``--workers 1``), a local process pool (reused
across cells), or an existing Ray cluster (``--ray auto|ADDRESS``, the optional extra
``pip install .[ray]``). Every backend runs :func:`mot_jax.sweep.cells.execute` and yields
``(task id, result or exception)`` as tasks finish; scheduling is the pool's or Ray's.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
from collections.abc import Iterator, Sequence

from mot_jax.errors import ConfigError, RunError
from mot_jax.sweep import cells

RAY_EXTRA = "pip install 'mot_jax[ray]'"  # the optional extra that brings Ray


class InProcess:
  """Runs the tasks one after another in this process (no start-up to pay)."""

  name = "this process"

  def __init__(self, compile_cache, pin: bool):
    self.compile_cache, self.pin = compile_cache, pin

  def run(self, tasks: Sequence[tuple]) -> Iterator[tuple]:
    for tid, fn, args in tasks:
      try:
        yield tid, cells.execute(fn, args, self.compile_cache, self.pin)
      except Exception as e:  # noqa: BLE001  (a failed cell is reported, the others go on)
        yield tid, e

  def close(self) -> None:
    pass


class LocalPool:
  """``workers`` spawned processes, each set up once and reused for every task."""

  def __init__(self, workers: int, compile_cache, pin: bool):
    self.name = f"a local pool of {workers} processes"
    self.compile_cache, self.pin = compile_cache, pin
    # spawn, not fork: XLA's thread pools do not survive a fork.
    self.pool = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))

  def run(self, tasks: Sequence[tuple]) -> Iterator[tuple]:
    futures = {self.pool.submit(cells.execute, fn, args, self.compile_cache, self.pin): tid
               for tid, fn, args in tasks}
    try:
      for f in cf.as_completed(futures):
        try:
          yield futures[f], f.result()
        except cf.process.BrokenProcessPool as e:
          raise RunError(f"a sweep worker process died ({e}); rerun with --workers 1 to see "
                         f"why") from e
        except Exception as e:  # noqa: BLE001
          yield futures[f], e
    except BaseException:
      for f in futures:
        f.cancel()
      raise

  def close(self) -> None:
    self.pool.shutdown(wait=True, cancel_futures=True)


class RayCluster:
  """Tasks on an existing Ray cluster (one CPU each); Ray reuses its worker processes, so a
  worker's built trackers and compiled steps serve its later cells. The workdir and the data
  must be at the same paths on every node (a shared file system)."""

  def __init__(self, address: str, compile_cache, pin: bool):
    ray = import_ray()
    self.ray = ray
    if not ray.is_initialized():
      ray.init(address=address, log_to_driver=False, include_dashboard=False)
    self.name = f"the Ray cluster at {address}"
    self.compile_cache, self.pin = compile_cache, pin
    self.remote = ray.remote(num_cpus=1, max_retries=0)(cells.execute)

  def run(self, tasks: Sequence[tuple]) -> Iterator[tuple]:
    refs = {self.remote.remote(fn, args, self.compile_cache, self.pin): tid
            for tid, fn, args in tasks}
    pending = list(refs)
    try:
      while pending:
        done, pending = self.ray.wait(pending, num_returns=1)
        for ref in done:
          try:
            yield refs[ref], self.ray.get(ref)
          except self.ray.exceptions.RayTaskError as e:
            yield refs[ref], _task_error(e)
    except BaseException:
      for ref in pending:
        self.ray.cancel(ref)
      raise

  def close(self) -> None:
    pass  # the cluster is the user's; leave it (and this driver's connection) as it is


def _task_error(e) -> Exception:
  """The exception a Ray task raised (Ray wraps it), else the wrapper."""
  cause = getattr(e, "cause", None)
  return cause if isinstance(cause, Exception) else e


def import_ray():
  """Ray, or a one-line error naming the extra."""
  try:
    import ray
  except ImportError:
    raise ConfigError(f"--ray needs Ray, an optional extra: {RAY_EXTRA}") from None
  return ray


def make_backend(workers: int, ray: str | None, compile_cache, pin: bool):
  if ray:
    return RayCluster(ray, compile_cache, pin)
  if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
    raise ConfigError(f"--workers must be an integer >= 1, got {workers!r}")
  if workers == 1:
    return InProcess(compile_cache, pin)
  return LocalPool(workers, compile_cache, pin)
