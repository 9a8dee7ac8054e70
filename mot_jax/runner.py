"""Library side of the command line: batch tracking, evaluation, rendering and the demo.

Each command checks everything it can before any work: the config (each field's range, see
``TrackerConfig``), every sequence folder and det file (:func:`load_sequences`, which also
rejects two folders of the same sequence name), and the output folder or file
(:func:`check_output_folder`, :func:`check_output_file`). Tracking writes this run's results
into a temporary folder beside OUT_DIR and moves them in only when every sequence is done, so
OUT_DIR never mixes a failed run's results with an earlier run's; on failure the temporary
folder is removed and the error says which earlier files remain (:class:`_Staging`).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing as mp
import os
import queue as queue_lib
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from mot_jax import errors
from mot_jax.cpu_affinity import single_core
from mot_jax.data import motchallenge as mc
from mot_jax.errors import InputError, RunError


@dataclasses.dataclass(frozen=True)
class TrackStats:
  """One sequence's timings (both runners, MOTChallenge and KITTI)."""
  name: str
  frames: int
  seconds: float  # tracker-only time (no file reading or writing, no compilation)
  warmup_seconds: float = 0.0  # compiling (or loading from the compile cache) the steps
  compiled: int = 0  # XLA compilations while warming up and tracking this sequence
  cache_hits: int = 0  # computations loaded from the persistent compilation cache instead


_COUNTER = []


def _compile_counts() -> dict:
  """This process's compilations and cache loads so far (a counter started on first use)."""
  if not _COUNTER:
    from mot_jax.cpu_affinity import CompileCounter
    _COUNTER.append(CompileCounter())
  return _COUNTER[0].counts()


def timed_run(tracker, name: str, frames, image_size, frame_index: np.ndarray,
              scores: np.ndarray, warmup: bool = True,
              frame_rate: float | None = None) -> tuple:
  """Warms the tracker up for the detection capacities these frames need
  (:func:`warm_up_counts`), then runs it; the one timing path of both runners.

  Args:
    frames: what ``tracker.run`` takes (an iterable of per-frame detections).
    frame_index, scores: ``[N]`` frame and score of every detection of the sequence.
    warmup: False: no warm-up (compilation then happens inside the timed run).
    frame_rate: the sequence's frames per second (``tracker.reference_fps`` scales the
      lifecycle's frame counts by it).

  Returns:
    (the tracker's results, :class:`TrackStats` with ``frames`` 0: the caller knows the length).
  """
  before = _compile_counts()
  t0 = time.perf_counter()
  if warmup:
    warm_up_counts(tracker, image_size, frame_index, scores)
  t1 = time.perf_counter()
  res = tracker.run(frames, image_size, frame_rate=frame_rate)
  t2 = time.perf_counter()
  after = _compile_counts()
  return res, TrackStats(name, 0, t2 - t1, t1 - t0,
                         after["compiled"] - before["compiled"],
                         after["cache_hits"] - before["cache_hits"])


def track_sequence(tracker, seq_dir, out_dir, warmup: bool = True, *,
                   sequence: mc.Sequence | None = None,
                   progress: Callable[[int], None] | None = None) -> TrackStats:
  """Tracks one sequence folder and writes OUT_DIR/<name>.txt atomically.

  Args:
    tracker: a :class:`~mot_jax.tracking.tracker.Tracker`.
    seq_dir: the MOTChallenge sequence folder.
    out_dir: where ``<name>.txt`` goes.
    warmup: compile first, so that the returned time is tracking only.
    sequence: the folder already loaded (:func:`mc.load_sequence`), to skip reading it again.
    progress: called with the number of frames tracked since its last call.

  Raises:
    RunError: the tracker produced a non-finite box (nothing is written).
  """
  seq = sequence if sequence is not None else mc.load_sequence(seq_dir)
  size = (seq.info.im_width, seq.info.im_height)
  frames = seq.iter_frames(images=tracker.needs_images)
  cmc_cfg = getattr(tracker, "cmc", None)  # (a stand-in tracker may have none)
  if cmc_cfg is not None and cmc_cfg.method == "frames":  # once per sequence (cached)
    from mot_jax.tracking import cmc
    frames = cmc.with_warps(frames, cmc.sequence_warps(seq, cmc_cfg)[0])
  if progress is not None:
    frames = _counted(frames, progress)
  res, stats = timed_run(tracker, seq.name, frames, size, seq.det.frame, seq.det.scores, warmup,
                         frame_rate=seq.info.frame_rate)
  bad = ~(np.isfinite(res.boxes).all(axis=1) & np.isfinite(res.scores))
  if bad.any():
    raise RunError(f"{seq.root}: the tracker produced {int(bad.sum())} non-finite boxes (first "
                   f"in frame {int(res.frame[bad][0])}); {seq.name}.txt was not written. Check "
                   f"the config's values (mot-jax config show NAME)")
  mc.write_results(Path(out_dir) / f"{seq.name}.txt", res.frame, res.ids, res.boxes, res.scores)
  warn_if_suspicious(tracker, seq, res)
  return dataclasses.replace(stats, frames=seq.info.seq_length)


def warn_if_suspicious(tracker, seq, res) -> None:
  """Warnings for a run that is legal but almost certainly not what was meant: detections
  that stop long before seqinfo.ini's seqLength, and no track at all from many detections."""
  n_det = len(seq.det.frame)
  if not n_det:
    return
  last = int(seq.det.frame.max())
  length = seq.info.seq_length
  if last < length - max(10, length // 10):
    errors.warn(f"{seq.root}: seqinfo.ini says seqLength={length}, but det.txt's last "
                f"detection is in frame {last}")
  confident = int(np.sum(seq.det.scores >= tracker.cfg.det_score_threshold))
  if len(res.ids) == 0 and confident >= 10:
    errors.warn(f"{seq.name}: no track was output from {confident} detections above "
                f"tracker.det_score_threshold; check the config's values (mot-jax config show "
                f"NAME)")


def _counted(frames: Iterable, progress: Callable[[int], None], every: int = 16):
  """Passes the frames through, calling ``progress(n)`` every ``every`` frames and at the end."""
  n = 0
  for f in frames:
    yield f
    n += 1
    if n == every:
      progress(n)
      n = 0
  if n:
    progress(n)


def warm_up(tracker, seq) -> None:
  """:func:`warm_up_counts` for a loaded MOTChallenge sequence."""
  warm_up_counts(tracker, (seq.info.im_width, seq.info.im_height), seq.det.frame,
                 seq.det.scores)


def warm_up_counts(tracker, image_size, frame_index: np.ndarray, scores: np.ndarray) -> None:
  """Compiles the step for every detection capacity a sequence will grow through, so that
  the tracker-only time measures tracking, not compilation (results do not depend on it).

  Args:
    frame_index, scores: ``[N]`` the frame and score of each of the sequence's detections
      (those the step sees count: ``Tracker.min_score``).
  """
  keep = frame_index[scores >= tracker.min_score]
  counts = np.bincount(keep) if len(keep) else np.zeros(1, int)
  d = tracker.cfg.min_det_bucket
  top = max(d, int(counts.max()))
  while True:
    tracker.warmup(image_size, det_capacity=d)
    if d >= top:
      break
    d *= 2


# ----------------------------------------------------------------------------- checks

def load_sequences(seq_dirs: Sequence[str | os.PathLike], *, need_det: bool = True,
                   need_gt: bool = False,
                   score_threshold: float | None = None) -> list[mc.Sequence]:
  """Loads and checks every sequence folder before any work.

  Args:
    seq_dirs: MOTChallenge sequence folders.
    need_det, need_gt: which files each folder must have (see :func:`mc.load_sequence`).
    score_threshold: warn about a det.txt with no detection at or above it.

  Raises:
    DataFormatError: a folder or file is missing or malformed.
    ValueError: no folders, or two folders of one sequence name (their results would
      overwrite each other).
  """
  if not seq_dirs:
    raise InputError("no sequence folders given")
  seqs, seen = [], {}
  for d in seq_dirs:
    seq = mc.load_sequence(d, need_det=need_det, need_gt=need_gt)
    if seq.name in seen:
      other = seen[seq.name]
      same = Path(other).resolve() == Path(d).resolve()
      raise InputError(f"{d}: given twice" if same else
                       f"{d} and {other} are both sequence {seq.name!r} (the name in their "
                       f"seqinfo.ini): their results would overwrite each other")
    seen[seq.name] = d
    if seq.det is not None and score_threshold is not None:
      if not len(seq.det.frame):
        errors.warn(f"{seq.det.path}: no detections; {seq.name}.txt will be empty")
      elif not np.any(seq.det.scores >= score_threshold):
        errors.warn(f"{seq.det.path}: no detection scores >= tracker.det_score_threshold="
                    f"{score_threshold:g} (max {seq.det.scores.max():g}); {seq.name}.txt will "
                    f"be empty")
    seqs.append(seq)
  return seqs


def _nearest_existing(path: Path) -> Path:
  p = path
  while not p.exists() and p != p.parent:
    p = p.parent
  return p


def _check_creatable(path: Path, what: str) -> None:
  """Checks that ``path`` (not existing yet) can be created: its nearest existing ancestor is a
  writable folder."""
  base = _nearest_existing(path.parent)
  if not base.is_dir():
    raise InputError(f"{path}: cannot create the {what}: {base} is a file, not a folder")
  if not os.access(base, os.W_OK | os.X_OK):
    raise InputError(f"{path}: cannot create the {what}: {base} is not writable")


def check_output_folder(path: str | os.PathLike) -> Path:
  """Checks that ``path`` is, or can be created as, a writable folder (nothing is created).

  Raises:
    ValueError: naming the folder and the reason (a file, under a file, not writable, which
      includes a read-only file system).
  """
  path = Path(path)
  if path.exists():
    if not path.is_dir():
      raise InputError(f"{path}: expected an output folder, got a file")
    if not os.access(path, os.W_OK | os.X_OK):
      raise InputError(f"{path}: the output folder is not writable")
  else:
    _check_creatable(path, "output folder")
  return path


def check_output_file(path: str | os.PathLike) -> Path:
  """Checks that ``path`` can be written as a file (nothing is created).

  Raises:
    ValueError: ``path`` is a folder, or its folder cannot be created or written.
  """
  path = Path(path)
  if path.is_dir():
    raise InputError(f"{path}: expected a file name, got a folder")
  if path.parent.exists():
    if not path.parent.is_dir():
      raise InputError(f"{path}: {path.parent} is a file, not a folder")
    if not os.access(path.parent, os.W_OK | os.X_OK):
      raise InputError(f"{path}: its folder {path.parent} is not writable")
  else:
    _check_creatable(path.parent, "folder")
  return path


class _Staging:
  """This run's result files: written into a temporary folder beside OUT_DIR (inside it when
  its parent is not writable), moved into OUT_DIR by :meth:`commit` once all are done.

  Used as a context manager: leaving it by an exception removes the temporary folder (and
  OUT_DIR when this run created it and it is empty) and adds a note to the error saying that
  nothing of this run was written and which earlier files for these sequences remain.
  """

  def __init__(self, out_dir: str | os.PathLike, names: Sequence[str]):
    self.out = check_output_folder(out_dir)
    self.names = [f"{n}.txt" for n in names]
    for n in self.names:
      if (self.out / n).is_dir():
        raise InputError(f"{self.out / n}: expected a result file, got a folder")
    self.created = []
    p = self.out
    while not p.exists():
      self.created.append(p)
      p = p.parent
    self.moved = []
    try:
      self.out.mkdir(parents=True, exist_ok=True)
      real = self.out.resolve()  # OUT_DIR "." has no name and is its own parent
      try:
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{real.name}.partial-", dir=real.parent))
      except OSError:
        self.tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=real))
    except OSError as e:
      self._remove_created()
      raise InputError(f"{self.out}: cannot write the output folder ({errors.message(e)})") from e

  def __enter__(self) -> _Staging:
    return self

  def commit(self) -> None:
    """Moves the finished files into OUT_DIR (each an atomic rename)."""
    for n in self.names:
      if (self.tmp / n).exists():
        os.replace(self.tmp / n, self.out / n)
        self.moved.append(n)
    shutil.rmtree(self.tmp, ignore_errors=True)

  def _remove_created(self) -> None:
    for p in self.created:  # innermost first
      try:
        p.rmdir()
      except OSError:
        break

  def __exit__(self, exc_type, exc, tb) -> None:
    if exc is None:
      return
    shutil.rmtree(self.tmp, ignore_errors=True)
    self._remove_created()
    if self.moved:  # failed while moving the files in (rare: a rename refused)
      note = (f"{len(self.moved)} of this run's {len(self.names)} result files were moved into "
              f"{self.out} before the failure ({', '.join(self.moved[:5])}"
              f"{', ...' if len(self.moved) > 5 else ''}); the others were not written")
    elif self.out.exists():
      earlier = [n for n in self.names if (self.out / n).exists()]
      note = f"no results of this run were written to {self.out}"
      if earlier:
        shown = ", ".join(earlier[:5]) + (f" and {len(earlier) - 5} more" if len(earlier) > 5
                                          else "")
        note += f"; it still holds earlier results for {len(earlier)} of its sequences ({shown})"
    else:
      note = f"{self.out} was not created"
    errors.add_note(exc, note)


# ----------------------------------------------------------------------------- progress

class _Bars:
  """One progress bar per sequence, advancing by frames (none when disabled)."""

  def __init__(self, seqs: Sequence[mc.Sequence], label: str, enabled: bool):
    self.seqs, self.label, self.enabled = seqs, label, enabled
    self.bars = {}

  def update(self, i: int, n: int) -> None:
    if not self.enabled:
      return
    bar = self.bars.get(i)
    if bar is None:
      from tqdm import tqdm
      seq = self.seqs[i]
      bar = self.bars[i] = tqdm(total=seq.info.seq_length, desc=f"{seq.name} [{self.label}]",
                                unit="frame", leave=True, dynamic_ncols=True)
    bar.update(n)

  def close(self, i: int | None = None) -> None:
    for k in ([i] if i is not None else list(self.bars)):
      bar = self.bars.pop(k, None)
      if bar is not None:
        bar.close()


# ----------------------------------------------------------------------------- tracking

_WORKER = {}


def _worker_init(config_name, overrides, pin, progress_queue, compile_cache):
  from mot_jax.cpu_affinity import claim_core, setup_process
  setup_process(compile_cache)  # as in the parent (mot-jax): a spawned worker starts its own JAX
  # Held for the worker's life: each worker on a core no other run of ours holds.
  _WORKER.update(config=config_name, overrides=overrides, queue=progress_queue, tracker=None,
                 claim=claim_core() if pin else None)


def _worker_track(index, seq_dir, out_dir):
  from mot_jax.cpu_affinity import pinned_to
  # Built on the first task, not in the initializer: a failure then comes back as this task's
  # exception (the same one-line error as in one process) instead of breaking the pool.
  if _WORKER["tracker"] is None:
    from mot_jax.config import build_tracker, load_config
    _WORKER["tracker"] = build_tracker(load_config(_WORKER["config"], _WORKER["overrides"]))
  q, claim = _WORKER["queue"], _WORKER["claim"]
  with pinned_to(claim.core if claim is not None else None):
    return track_sequence(_WORKER["tracker"], seq_dir, out_dir,
                          progress=lambda n: q.put((index, n)))


def split_by_frames(lengths: Sequence[int], parts: int) -> list[list[int]]:
  """Indices of ``lengths`` in ``parts`` bins of about equal total length (longest first, each
  to the lightest bin); the first bin is the lightest when they differ."""
  bins = [[] for _ in range(parts)]
  load = [0] * parts
  for i in sorted(range(len(lengths)), key=lambda i: -lengths[i]):
    k = min(range(parts), key=lambda k: (load[k], k))
    bins[k].append(i)
    load[k] += lengths[i]
  order = sorted(range(parts), key=lambda k: load[k])
  return [sorted(bins[k]) for k in order]


def track_many(seq_dirs, out_dir, config_name="kalman", overrides=(), workers=1,
               progress=True, pin=False) -> list[TrackStats]:
  """Tracks sequences (in ``workers`` processes when > 1) and returns their timings.

  Everything is checked first (config, every folder and det file, duplicate names, the output
  folder); results appear in ``out_dir`` only when every sequence is done (module docstring).
  With ``workers`` > 1 this process tracks its share of the frames too, beside ``workers - 1``
  spawned processes, so the run pays one process start-up fewer. With ``pin``, each process
  tracks on a core of its own that no other run of ours holds
  (:func:`mot_jax.cpu_affinity.claim_core`), scoped to the tracking calls.

  Raises:
    ValueError, DataFormatError: bad config, input or output folder (before any work).
    RunError: a worker process died.
  """
  from mot_jax.config import build_tracker, describe, load_config
  if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
    raise InputError(f"workers (--workers) must be an integer >= 1, got {workers!r}")
  cfg = load_config(config_name, overrides)
  tracker = build_tracker(cfg)  # loads the weights: a bad file fails here, before any work
  seqs = load_sequences(seq_dirs, score_threshold=cfg.tracker.det_score_threshold)
  if cfg.cmc.method == "frames":
    from mot_jax.tracking import cmc
    for s in seqs:
      cmc.check_frames(s)
  bars = _Bars(seqs, describe(cfg), progress)
  stats = [None] * len(seqs)
  workers = min(workers, len(seqs))
  shares = split_by_frames([s.info.seq_length for s in seqs], workers)
  with _Staging(out_dir, [s.name for s in seqs]) as staging:
    try:
      if workers == 1:
        _track_here(tracker, seqs, shares[0], staging.tmp, pin, bars, stats)
      else:
        _track_parallel(tracker, seqs, shares, staging.tmp, config_name, overrides, pin, bars,
                        stats)
    finally:
      bars.close()
    staging.commit()
  return stats


def _track_here(tracker, seqs, indices, tmp, pin, bars, stats, poll=lambda: None):
  
  def report(i, n):
    bars.update(i, n)
    poll()

  with single_core(enable=pin):
    for i in indices:
      bars.update(i, 0)
      stats[i] = track_sequence(tracker, seqs[i].root, tmp, sequence=seqs[i],
                                progress=lambda n, i=i: report(i, n))
      bars.close(i)


def _track_parallel(tracker, seqs, shares, tmp, config_name, overrides, pin, bars, stats):
  from mot_jax.cpu_affinity import compile_cache_dir
  # spawn, not fork: XLA's thread pools do not survive a fork.
  ctx = mp.get_context("spawn")
  progress_queue = ctx.Queue()
  futures = {}

  def poll():
    while True:
      try:
        i, n = progress_queue.get_nowait()
      except queue_lib.Empty:
        break
      bars.update(i, n)
    for f in [f for f in futures if f.done()]:
      stats[futures.pop(f)] = f.result()

  try:
    with cf.ProcessPoolExecutor(len(shares) - 1, mp_context=ctx, initializer=_worker_init,
                                initargs=(config_name, list(overrides), pin, progress_queue,
                                          compile_cache_dir())) as pool:
      # Longest first: the spawned workers start later than this process.
      rest = sorted((i for share in shares[1:] for i in share),
                    key=lambda i: -seqs[i].info.seq_length)
      futures.update({pool.submit(_worker_track, i, str(seqs[i].root), str(tmp)): i
                      for i in rest})
      try:
        _track_here(tracker, seqs, shares[0], tmp, pin, bars, stats, poll)
        while futures:
          cf.wait(list(futures), timeout=0.2, return_when=cf.FIRST_COMPLETED)
          poll()
      except BaseException:
        # Let running sequences end before the caller removes their folder.
        pool.shutdown(wait=True, cancel_futures=True)
        raise
  except cf.process.BrokenProcessPool as e:
    raise RunError(f"a worker process died ({e}); rerun with --workers 1 to see why") from e
  finally:
    progress_queue.close()


def format_speed(stats: list[TrackStats]) -> str:
  """Per sequence and in all: tracking frames/s (compilation excluded), then the warm-up's
  compile time and what the persistent compilation cache supplied."""
  lines = [f"  {s.name}: {s.frames} frames, {s.frames / max(s.seconds, 1e-9):.0f} frames/s"
           for s in stats]
  frames = sum(s.frames for s in stats)
  seconds = sum(s.seconds for s in stats)
  lines.append(f"tracker-only speed: {frames / max(seconds, 1e-9):.0f} frames/s "
               f"({frames} frames in {seconds:.2f} s)")
  lines.append(format_compile(stats))
  return "\n".join(lines)


def format_compile(stats: list[TrackStats]) -> str:
  from mot_jax.cpu_affinity import compile_cache_dir
  warm = sum(s.warmup_seconds for s in stats)
  compiled, hits = sum(s.compiled for s in stats), sum(s.cache_hits for s in stats)
  folder = compile_cache_dir()
  where = (f"{hits} loaded from the compile cache {folder}" if folder is not None
           else "compile cache off")
  return f"compile (warm-up, not in frames/s): {warm:.2f} s, {compiled} compiled, {where}"


def track_command(seq_dirs, out_dir, config_name, overrides, workers, pin=True, progress=True):
  stats = track_many(seq_dirs, out_dir, config_name, overrides, workers, pin=pin,
                     progress=progress)
  print(format_speed(stats))


# ----------------------------------------------------------------------------- evaluation

def eval_command(gt_dirs, results_dir, json_path=None, print_table=True, *,
                 allow_missing: bool = False):
  """Scores ``results_dir/<seq>.txt`` against each sequence's gt; prints the table.

  Args:
    allow_missing: score a sequence without a result file as empty (a warning) instead of
      failing.
  """
  from mot_jax.eval import metrics
  results = Path(results_dir)
  if not results.is_dir():
    raise InputError(f"{results}: expected a results folder, got a file" if results.exists()
                     else f"{results}: no such results folder")
  if json_path:
    check_output_file(json_path)
  per_seq, combined = metrics.evaluate_folders(gt_dirs, results, allow_missing=allow_missing)
  table = metrics.format_table(per_seq, combined)
  if print_table:
    print(f"Evaluator: {metrics.EVALUATOR_NAME}\n")
    print(table)
  if json_path:
    data = {"evaluator": metrics.EVALUATOR_NAME, "sequences": per_seq, "combined": combined}
    mc.write_atomic(json_path, json.dumps(to_jsonable(data), indent=1))
  return per_seq, combined


def to_jsonable(x):
  """numpy scalars and arrays inside dicts/lists -> plain JSON types."""
  if isinstance(x, dict):
    return {k: to_jsonable(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [to_jsonable(v) for v in x]
  if isinstance(x, np.ndarray):
    return x.tolist()
  if isinstance(x, np.generic):
    return x.item()
  return x


# ----------------------------------------------------------------------------- rendering

def result_file(results: str | os.PathLike, seq_dir: str | os.PathLike,
                info: mc.SeqInfo) -> Path:
  """``results`` itself when it is a file, else ``results/<name>.txt`` (the seqinfo name, or
  the folder's name as ``mot-jax eval`` also accepts)."""
  results = Path(results)
  if results.is_file():
    return results
  if not results.is_dir():
    raise InputError(f"{results}: no such results folder or file")
  for name in (info.name, Path(seq_dir).name):
    if (results / f"{name}.txt").is_file():
      return results / f"{name}.txt"
  raise errors.DataFormatError(results / f"{info.name}.txt", None,
                               f"file not found (the result file of sequence {info.name})")


def render_command(seq_dir, results, out_path, *, max_frames: int | None = None,
                   first_frame: int = 1, progress: bool = True) -> Path:
  """Draws a result file's tracks on a sequence's frames: an H.264 .mp4 or a contact sheet."""
  from mot_jax import visualize
  if max_frames is not None and max_frames < 1:
    raise InputError(f"--max-frames must be >= 1, got {max_frames}")
  visualize.check_render_path(out_path)
  check_output_file(out_path)
  info = mc.read_seqinfo(seq_dir)
  path = result_file(results, seq_dir, info)
  rows = mc.read_results(path, info.seq_length)
  tracks = np.column_stack([rows.frame, rows.ids, rows.boxes])
  bar = None
  if progress:
    from tqdm import tqdm
    bar = tqdm(desc=f"{info.name} [render]", unit="frame", leave=True, dynamic_ncols=True)
  try:
    out = visualize.render_tracks(seq_dir, tracks, out_path, max_frames=max_frames,
                                  first_frame=first_frame, progress=_bar_progress(bar))
  finally:
    if bar is not None:
      bar.close()
  print(f"wrote {out}")
  return out


def _bar_progress(bar):
  if bar is None:
    return None

  def progress(done: int, total: int) -> None:
    bar.total = total
    bar.update(done - bar.n)

  return progress


# ----------------------------------------------------------------------------- demo

def demo_command(out_dir, seed=0, config_name="kalman", overrides=()):
  """Synthetic scene -> track -> evaluate -> contact sheet and video."""
  from mot_jax import synthetic, visualize
  from mot_jax.config import load_config
  out = Path(out_dir)
  load_config(config_name, overrides)  # a bad config fails before the scene is generated
  check_output_folder(out)
  t0 = time.perf_counter()
  seq_dir = synthetic.generate_sequence(out / "data", synthetic.SceneConfig(seed=seed),
                                        name=f"synthetic-{seed:02d}")
  print(f"generated {seq_dir} in {time.perf_counter() - t0:.1f} s")
  results = out / "results"
  stats = track_many([seq_dir], results, config_name, overrides, progress=False, pin=True)
  print(format_speed(stats))
  eval_command([seq_dir], results, out / "metrics.json")
  rows = mc.read_results(results / f"{seq_dir.name}.txt")
  tracks = np.column_stack([rows.frame, rows.ids, rows.boxes])
  sheet = visualize.render_tracks(seq_dir, tracks, out / "tracks.jpg")
  video = visualize.render_tracks(seq_dir, tracks, out / "tracks.mp4")
  print(f"wrote {sheet} and {video} (total {time.perf_counter() - t0:.1f} s)")


# ----------------------------------------------------------------------------- own videos

def detect_track_command(sources, out_dir, detector=None, detector_overrides=(),
                         config_name="kalman", overrides=(), *, render=None, workers=1,
                         pin=True, progress=True) -> list[Path]:
  """``mot-jax track SOURCE... --detector NAME [--render FILE]``: detect, track, draw.

  With a detector, each source (a video file or a sequence folder) is first turned into the
  sequence folder ``OUT_DIR/<name>/`` holding the detections (:func:`mot_jax.detectors.
  detect_sequence`), which is then tracked like any sequence into ``OUT_DIR/<name>.txt``.
  ``render`` (one source only) draws the tracks: an H.264 .mp4 or a contact sheet.

  Returns:
    The tracked sequence folders.

  Raises:
    ValueError, ConfigError, DataFormatError: bad options, config, input or output (checked
      before any detection where they can be).
  """
  from mot_jax import detectors, visualize
  from mot_jax.config import load_config
  load_config(config_name, overrides)  # a bad config fails before any detection
  out = check_output_folder(out_dir)
  if render is not None:
    if len(sources) != 1:
      raise InputError(f"--render draws one sequence, got {len(sources)}")
    check_output_file(visualize.check_render_path(render))
  seq_dirs = [Path(s) for s in sources]
  if detector is None:
    for s in seq_dirs:
      if s.is_file() and s.suffix.lower() in mc.VIDEO_EXTS:
        raise InputError(f"{s}: a video file needs a detector (--detector hog), or make it a "
                         f"sequence folder with your own det/det.txt (README, Your own data)")
  else:
    detect = detectors.make_detector(detector, detector_overrides)
    names = [detectors.source_name(s) for s in seq_dirs]
    if len(set(names)) < len(names):
      raise InputError(f"two sources have the same sequence name ({', '.join(names)}): their "
                       f"results would overwrite each other")
    dests = [detectors.check_destination(s, out / n) for s, n in zip(seq_dirs, names)]
    for s, d in zip(seq_dirs, dests):
      bar = None
      if progress:
        from tqdm import tqdm
        bar = tqdm(desc=f"{d.name} [{detector}]", unit="frame", leave=True, dynamic_ncols=True)
      try:
        detectors.detect_sequence(s, d, detect, progress=bar.update if bar else None)
      finally:
        if bar is not None:
          bar.close()
      print(f"wrote {d / 'det' / 'det.txt'}")
    seq_dirs = dests
  track_command(seq_dirs, out, config_name, overrides, workers, pin=pin, progress=progress)
  if render is not None:
    render_command(seq_dirs[0], out, render, progress=progress)
  return seq_dirs
