"""Tracker-only speed: mot_jax trackers next to SORT (`trackers` package) on MOT17.

Run: ``make bench`` (= ``python experiments/bench.py --data-root ../shared/data``).
Prints, per tracker, the median over ``--repeats`` runs of frames per second over the five
MOT17 FRCNN sequences (tracking only: detections are read and compilation is warmed up before
the clock starts), and each tracker's speed as a ratio to SORT measured in the same run.
Expected: a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import external  # noqa: E402
from mot_jax.config import build_tracker, load_config  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.data import motchallenge as mc  # noqa: E402


def main():
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--data-root", default=None)
  ap.add_argument("--repeats", type=int, default=5)
  ap.add_argument("--configs", nargs="+", default=["kalman"])
  ap.add_argument("--external", nargs="*", default=["sort"])
  ap.add_argument("--latency-tracks", nargs="*", type=int, default=[1, 16, 64, 256, 1024])
  ap.add_argument("--set", action="append", default=[], help="override for our configs")
  ap.add_argument("--no-pin", action="store_true", help="leave the process on all cores")
  args = ap.parse_args()
  if not args.no_pin:  # every tracker below runs in this one pinned process (README, Speed)
    from mot_jax.runner import pin_to_one_core
    pin_to_one_core()
  if args.latency_tracks:
    latency_table(args.configs, args.latency_tracks)
  root = resolve_data_root(args.data_root)
  seqs = [mc.load_sequence(d) for d in sorted((root / "MOT17" / "train").glob("MOT17-*"))]
  inputs = [(s.det.split_by_frame(s.info.seq_length), (s.info.im_width, s.info.im_height),
             s.info.frame_rate) for s in seqs]
  total = sum(len(f) for f, _, _ in inputs)

  runners = {}
  for name in args.configs:
    tracker = build_tracker(load_config(name, args.set))
    for frames, size, _ in inputs:
      tracker.warmup(frames, size)
    runners[f"mot_jax:{name}"] = (lambda t: lambda f, sz, fr: t.run(f, sz))(tracker)
  for name in args.external:
    runners[f"trackers:{name}"] = (lambda n: lambda f, sz, fr: external.run_external(
        n, f, fr, 0.5)[1])(name)

  times = {k: [] for k in runners}
  for _ in range(args.repeats):  # interleaved, so machine noise hits every tracker alike
    for key, run in runners.items():
      seconds = 0.0
      for frames, size, rate in inputs:
        if key.startswith("trackers:"):
          seconds += run(frames, size, rate)
        else:
          t0 = time.perf_counter()
          run(frames, size, rate)
          seconds += time.perf_counter() - t0
      times[key].append(seconds)
  base = f"trackers:{args.external[0]}" if args.external else None
  print(f"MOT17 train, 5 FRCNN sequences, {total} frames; median of {args.repeats} runs\n")
  print("| tracker | frames/s (median) | min..max | ratio to " + (base or "-") + " |")
  print("|---|---:|---:|---:|")
  for key, ts in times.items():
    fps = total / np.array(ts)
    ratio = (np.median(np.array(times[base]) / np.array(ts))) if base else float("nan")
    print(f"| {key} | {np.median(fps):.0f} | {fps.min():.0f}..{fps.max():.0f} | {ratio:.2f} |")


def latency_table(config_names, track_counts, dets: int = 32, calls: int = 200):
  """Median latency of the fused jitted step (motion update + predict + IoU) per live-track
  count: every slot alive, ``dets`` detections; vmap should keep it nearly flat."""
  import jax
  from mot_jax.tracking.state import empty_state
  print(f"Per-frame latency of the jitted step, {dets} detections, median of {calls} calls "
        f"(microseconds)\n")
  print("| live tracks | " + " | ".join(config_names) + " |")
  print("|---:|" + "---:|" * len(config_names))
  rows = {n: [] for n in track_counts}
  for name in config_names:
    tracker = build_tracker(load_config(name))
    size = jax.numpy.asarray([1920.0, 1080.0])
    for n in track_counts:
      state = empty_state(tracker.model, n, size)
      slot_in = np.zeros((n, 8), np.float32)
      slot_in[:, :4] = [500.0, 400.0, 40.0, 100.0]
      slot_in[:, 4:7] = [0.9, 0.0, 1.0]  # every slot is born in the first call
      slot_in[:, 7] = np.arange(1, n + 1)
      det_in = np.zeros((dets, 5), np.float32)
      det_in[:] = [500.0, 400.0, 40.0, 100.0, 1.0]
      state, packed = tracker._step(tracker.model.params, state, slot_in, det_in, size)
      slot_in[:, 5:7] = [1.0, 0.0]  # then every slot is matched, every frame
      state, packed = tracker._step(tracker.model.params, state, slot_in, det_in, size)
      jax.device_get(packed)
      ts = []
      for _ in range(calls):
        t0 = time.perf_counter()
        state, packed = tracker._step(tracker.model.params, state, slot_in, det_in, size)
        jax.device_get(packed)
        ts.append(time.perf_counter() - t0)
      rows[n].append(np.median(ts) * 1e6)
  for n in track_counts:
    print(f"| {n} | " + " | ".join(f"{v:.0f}" for v in rows[n]) + " |")
  print()


if __name__ == "__main__":
  main()
