"""Library side of the command line: batch tracking, evaluation and the demo."""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from mot_jax.cpu_affinity import single_core
from mot_jax.data import motchallenge as mc


@dataclasses.dataclass(frozen=True)
class TrackStats:
  name: str
  frames: int
  seconds: float  # tracker-only time (no file reading or writing)


def track_sequence(tracker, seq_dir, out_dir, warmup: bool = True) -> TrackStats:
  """Tracks one sequence folder and writes OUT_DIR/<name>.txt atomically."""
  seq = mc.load_sequence(seq_dir)
  size = (seq.info.im_width, seq.info.im_height)
  if warmup:
    warm_up(tracker, seq)
  t0 = time.perf_counter()
  res = tracker.run(seq.iter_frames(images=tracker.needs_images), size)
  seconds = time.perf_counter() - t0
  mc.write_results(Path(out_dir) / f"{seq.name}.txt", res.frame, res.ids, res.boxes, res.scores)
  return TrackStats(seq.name, seq.info.seq_length, seconds)


def warm_up(tracker, seq) -> None:
  """Compiles the step for every detection capacity this sequence will grow through, so that
  the tracker-only time measures tracking, not compilation (results do not depend on it)."""
  size = (seq.info.im_width, seq.info.im_height)
  frame = seq.det.frame if tracker.needs_occluders else seq.det.frame[
      seq.det.scores >= tracker.cfg.det_score_threshold]
  counts = np.bincount(frame) if len(frame) else np.zeros(1, int)
  d = tracker.cfg.min_det_bucket
  top = max(d, int(counts.max()))
  while True:
    tracker.warmup(size, det_capacity=d)
    if d >= top:
      break
    d *= 2


_WORKER_TRACKER = None


def _worker_init(config_name, overrides, counter, pin):
  global _WORKER_TRACKER, _WORKER_CORE
  with counter.get_lock():
    _WORKER_CORE = counter.value if pin else None
    counter.value += 1
  from mot_jax.config import build_tracker, load_config
  _WORKER_TRACKER = build_tracker(load_config(config_name, overrides))


_WORKER_CORE = None


def _worker_track(seq_dir, out_dir):
  # Each worker on its own core, spread over the allowed ones (cpu_affinity.single_core).
  with single_core(_WORKER_CORE or 0, enable=_WORKER_CORE is not None):
    return track_sequence(_WORKER_TRACKER, seq_dir, out_dir)


def track_many(seq_dirs, out_dir, config_name="kalman", overrides=(), workers=1,
               progress=True, pin=False) -> list[TrackStats]:
  """Tracks sequences (in ``workers`` processes when > 1) and returns their timings.

  With ``pin``, tracking runs on one core (each worker process on its own), scoped to the
  tracking calls (:func:`mot_jax.cpu_affinity.single_core`).
  """
  from tqdm import tqdm
  from mot_jax.config import build_tracker, load_config
  cfg = load_config(config_name, overrides)  # fail fast on a bad config, before any work
  for d in seq_dirs:  # and on a bad sequence folder
    mc.read_seqinfo(d)
  Path(out_dir).mkdir(parents=True, exist_ok=True)
  bar = tqdm(total=len(seq_dirs), desc=f"track [{cfg.name}]", unit="seq", disable=not progress)
  stats = []
  if min(workers, len(seq_dirs)) <= 1:
    tracker = build_tracker(cfg)
    with single_core(0, enable=pin):
      for d in seq_dirs:
        stats.append(track_sequence(tracker, d, out_dir))
        bar.update()
  else:
    # spawn, not fork: XLA's thread pools do not survive a fork.
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(min(workers, len(seq_dirs)), mp_context=ctx,
                                initializer=_worker_init,
                                initargs=(config_name, list(overrides), ctx.Value("i", 0),
                                          pin)) as pool:
      futures = [pool.submit(_worker_track, str(d), str(out_dir)) for d in seq_dirs]
      for f in cf.as_completed(futures):
        stats.append(f.result())
        bar.update()
  bar.close()
  order = {Path(d).name: i for i, d in enumerate(seq_dirs)}
  return sorted(stats, key=lambda s: order.get(s.name, 0))


def format_speed(stats: list[TrackStats]) -> str:
  lines = [f"  {s.name}: {s.frames} frames, {s.frames / max(s.seconds, 1e-9):.0f} frames/s"
           for s in stats]
  frames = sum(s.frames for s in stats)
  seconds = sum(s.seconds for s in stats)
  lines.append(f"tracker-only speed: {frames / max(seconds, 1e-9):.0f} frames/s "
               f"({frames} frames in {seconds:.2f} s)")
  return "\n".join(lines)


def track_command(seq_dirs, out_dir, config_name, overrides, workers, pin=True):
  stats = track_many(seq_dirs, out_dir, config_name, overrides, workers, pin=pin)
  print(format_speed(stats))


def eval_command(gt_dirs, results_dir, json_path=None, print_table=True):
  from mot_jax.eval import metrics
  if not Path(results_dir).is_dir():
    raise FileNotFoundError(f"{results_dir}: no such results folder")
  per_seq, combined = metrics.evaluate_folders(gt_dirs, results_dir)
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


def demo_command(out_dir, seed=0, config_name="kalman", overrides=()):
  """Synthetic scene -> track -> evaluate -> contact sheet and video."""
  from mot_jax import synthetic, visualize
  out = Path(out_dir)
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
