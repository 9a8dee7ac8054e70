"""Tracker-only speed: mot_jax trackers next to SORT (`trackers` package) on MOT17.

Run: ``make bench`` (= ``python experiments/bench.py --data-root ../shared/data``).
Prints, from one run, per tracker the median over ``--repeats`` interleaved runs of frames per
second over the five MOT17 FRCNN sequences (tracking only: detections are read and compilation
is warmed up before the clock starts), as a ratio to SORT measured in the same run:

* ``batch``: ``Tracker.run`` over the sequence (what ``mot-jax track`` times);
* ``online``: the documented per-frame API, ``state, tracks = tracker.step(state, boxes,
  scores)`` on the frame's NumPy arrays, against SORT's per-frame ``update()`` on the same
  detections;
* each named config (default: kalman and lstm) and each matching rule (deepsort, max_matches);

then the LSTM tracker's speed as a ratio to the Kalman tracker's, and the per-frame latency of
the fused jitted step against the number of live tracks. Every tracker runs inside
:func:`mot_jax.cpu_affinity.single_core` (``--no-pin`` leaves the affinity alone).
Expected: a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import external  # noqa: E402  (experiments/external.py)
from mot_jax import runner  # noqa: E402
from mot_jax.config import build_tracker, load_config  # noqa: E402
from mot_jax.cpu_affinity import single_core  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.data import motchallenge as mc  # noqa: E402


def _online(tracker, frames, size):
  state = tracker.init(image_size=size)
  for boxes, scores in frames:
    state, tracks = tracker.step(state, boxes, scores)
  return state


def main():
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--data-root", default=None)
  ap.add_argument("--repeats", type=int, default=5)
  ap.add_argument("--configs", nargs="+", default=["kalman", "lstm"])
  ap.add_argument("--rules", nargs="+", default=["deepsort", "max_matches"])
  ap.add_argument("--external", nargs="*", default=["sort"])
  ap.add_argument("--latency-tracks", nargs="*", type=int, default=[1, 16, 64, 256, 1024])
  ap.add_argument("--set", action="append", default=[], help="override for our configs")
  ap.add_argument("--no-pin", action="store_true", help="leave the process on all cores")
  args = ap.parse_args()
  root = resolve_data_root(args.data_root)
  seqs = [mc.load_sequence(d) for d in sorted((root / "MOT17" / "train").glob("MOT17-*"))]
  inputs = [(s.det.split_by_frame(s.info.seq_length), (s.info.im_width, s.info.im_height),
             s.info.frame_rate) for s in seqs]
  total = sum(len(f) for f, _, _ in inputs)

  runners = {}
  for name in args.configs:
    for rule in args.rules:
      tracker = build_tracker(load_config(name, args.set + [f"tracker.matching={rule}"]))
      for s in seqs:
        runner.warm_up(tracker, s)
      tag = f"mot_jax {name} ({rule})"
      runners[f"{tag} batch"] = (lambda t: lambda f, sz, fr: t.run(f, sz))(tracker)
      if rule == args.rules[0]:
        runners[f"{tag} online"] = (lambda t: lambda f, sz, fr: _online(t, f, sz))(tracker)
  for name in args.external:
    runners[f"trackers {name}"] = (lambda n: lambda f, sz, fr: external.run_external(
        n, f, fr, 0.5)[1])(name)

  times = {k: [] for k in runners}
  with single_core(enable=not args.no_pin):
    if args.latency_tracks:
      latency_table(args.configs, args.latency_tracks)
    for _ in range(args.repeats):  # interleaved, so machine noise hits every tracker alike
      for key, run in runners.items():
        seconds = 0.0
        for frames, size, rate in inputs:
          if key.startswith("trackers "):
            seconds += run(frames, size, rate)
          else:
            t0 = time.perf_counter()
            run(frames, size, rate)
            seconds += time.perf_counter() - t0
        times[key].append(seconds)
  base = f"trackers {args.external[0]}" if args.external else None
  print(f"MOT17 train, 5 FRCNN sequences, {total} frames; median of {args.repeats} interleaved "
        f"runs; {'pinned to one core' if not args.no_pin else 'not pinned'}\n")
  print("| tracker | frames/s (median) | min..max | ratio to " + (base or "-") + " |")
  print("|---|---:|---:|---:|")
  for key, ts in times.items():
    fps = total / np.array(ts)
    ratio = np.median(np.array(times[base]) / np.array(ts)) if base else float("nan")
    print(f"| {key} | {np.median(fps):.0f} | {fps.min():.0f}..{fps.max():.0f} | {ratio:.2f} |")
  kal = [k for k in times if k.startswith("mot_jax kalman") and k.endswith("batch")]
  for key in times:
    if key.startswith("mot_jax ") and not key.startswith("mot_jax kalman") and kal:
      other = [k for k in kal if k.split("(")[1] == key.split("(")[1]]
      if other:
        r = np.median(np.array(times[other[0]]) / np.array(times[key]))
        print(f"\n{key} / {other[0]}: {r:.2f}x the Kalman tracker's speed", end="")
  print()


def latency_table(config_names, track_counts, dets: int = 32, calls: int = 200):
  """Median latency of the fused jitted step (motion update + predict + pairwise matrices +
  one device_get) per live-track count: every slot matched every frame, ``dets`` detections."""
  import jax
  from mot_jax.tracking.state import empty_slots
  from mot_jax.tracking.types import Association, Detections
  print(f"Per-frame latency of the jitted step, {dets} detections, median of {calls} calls "
        f"(microseconds)\n")
  print("| live tracks | " + " | ".join(config_names) + " |")
  print("|---:|" + "---:|" * len(config_names))
  rows = {n: [] for n in track_counts}
  for name in config_names:
    tracker = build_tracker(load_config(name))
    size = jax.numpy.asarray([1920.0, 1080.0])
    for n in track_counts:
      slots = empty_slots(tracker.model, None, n, dets, tracker.geometry.dummy_box, size)
      det = Detections.empty(dets, tracker.geometry.dummy_box)
      det.boxes[:] = [500.0, 400.0, 40.0, 100.0]
      det.scores[:], det.valid[:], det.present[:] = 0.9, True, True
      packed = det.pack()
      born = Association(np.arange(n, dtype=np.int32) % dets, np.ones(n, bool)).pack()
      every = Association(np.arange(n, dtype=np.int32) % dets, np.zeros(n, bool)).pack()
      slots, out = tracker._step(tracker.params, slots, born, packed, None, size)
      ts = []
      for i in range(calls + 1):
        t0 = time.perf_counter()
        slots, out = tracker._step(tracker.params, slots, every, packed, None, size)
        jax.device_get(out)
        ts.append(time.perf_counter() - t0)
      rows[n].append(np.median(ts[1:]) * 1e6)
  for n in track_counts:
    print(f"| {n} | " + " | ".join(f"{v:.0f}" for v in rows[n]) + " |")
  print()


if __name__ == "__main__":
  main()
