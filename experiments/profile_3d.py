"""Where a 3D frame's time goes: per class on KITTI val, milliseconds per frame in each of the
tracker's calls (timers around them, one core, inline dispatch), the idle frames the step skips
and the slot capacities the frames run at.

Run: ``python experiments/profile_3d.py --data-root ../shared/data [--config kalman3d]``.
"""

from __future__ import annotations

import argparse
import collections
import time
from pathlib import Path

from mot_jax.cpu_affinity import inline_cpu_dispatch, single_core

inline_cpu_dispatch()

import numpy as np  # noqa: E402

from mot_jax import kitti_runner as kr  # noqa: E402
from mot_jax.config import load_config  # noqa: E402
from mot_jax.tracking import tracker as tracker_module  # noqa: E402

CALLS = (("detections", "_detections"), ("device step", "_step"), ("report", "_report"))


def _timed(acc, key, fn):
  def wrapped(*a, **k):
    t0 = time.perf_counter()
    out = fn(*a, **k)
    acc[key] += time.perf_counter() - t0
    return out
  return wrapped


def main():
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--data-root", default="../shared/data")
  ap.add_argument("--config", default="kalman3d")
  args = ap.parse_args()
  kroot = Path(args.data_root) / "KITTI"
  seqs = [kr.load_sequence(kroot, s) for s in kr.parse_seqs(kroot, "val")]
  trackers = kr.build_class_trackers(load_config(args.config))
  n = sum(s.num_frames for s in seqs)
  print(f"{args.config} on KITTI val ({n} frames), ms per frame\n")
  print("| class | total | detections | device step | fetch | association | lifecycle | report "
        "| idle frames | frames at 16 / 32 / 64+ slots |")
  print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
  total = 0.0
  with single_core():
    for c, tr in trackers.items():
      frames = [list(kr.pointrcnn_frames(kroot, s, (c,))) for s in seqs]
      for f, s in zip(frames, seqs):  # compile every capacity first
        tr.run(f, image_size=s.image_size, frame_rate=kr.FRAME_RATE)
      acc = collections.Counter()
      saved = [(tr, name, getattr(tr, name)) for _, name in CALLS]
      saved += [(p, "associate", p.associate) for p in tr._plans.values()]
      saved += [(tracker_module, "_fetch", tracker_module._fetch)]
      saved += [(tracker_module.lifecycle, f, getattr(tracker_module.lifecycle, f))
                for f in ("tick", "advance")]
      for obj, name, fn in saved:
        key = dict((b, a) for a, b in CALLS).get(name, {"associate": "association",
                                                         "_fetch": "fetch"}.get(name, "lifecycle"))
        setattr(obj, name, _timed(acc, key, fn))
      idle, caps = 0, collections.Counter()
      try:
        t0 = time.perf_counter()
        for f, s in zip(frames, seqs):
          state = tr.init(s.image_size, None, kr.FRAME_RATE)
          for boxes, scores, classes, _ in f:
            calls = acc["device step"]
            state, _ = tr.step(state, boxes, scores, classes)
            idle += acc["device step"] == calls
            caps[min(state.table.capacity, 64)] += 1
        seconds = time.perf_counter() - t0
      finally:
        for obj, name, fn in saved:
          setattr(obj, name, fn)
      total += seconds
      ms = {k: 1e3 * v / n for k, v in acc.items()}
      print(f"| {c} | {1e3 * seconds / n:.3f} | " + " | ".join(
          f"{ms.get(k, 0.0):.3f}" for k in ("detections", "device step", "fetch", "association",
                                            "lifecycle", "report"))
            + f" | {idle} | {caps[16]} / {caps[32]} / {caps[64]} |")
  print(f"\nall classes: {1e3 * total / n:.3f} ms per frame, {n / total:.0f} frames/s (with the "
        f"timers)")


if __name__ == "__main__":
  main()
