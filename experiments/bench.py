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

then the LSTM tracker's speed as a ratio to the Kalman tracker's, the per-frame latency of the
fused jitted step against the number of live tracks, and where a Kalman frame's time goes (the
jitted step, the host around it, the host alone on replayed step outputs). Every tracker runs
inside :func:`mot_jax.cpu_affinity.single_core` (``--no-pin`` leaves the affinity alone), with
JAX's CPU computations dispatched inline as ``mot-jax`` runs them
(:func:`mot_jax.cpu_affinity.inline_cpu_dispatch`; ``--async-dispatch`` keeps JAX's default).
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
from mot_jax import errors, runner  # noqa: E402
from mot_jax.config import build_tracker, load_config  # noqa: E402
from mot_jax.cpu_affinity import inline_cpu_dispatch, single_core  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.data import motchallenge as mc  # noqa: E402


def _online(tracker, frames, size, frame_rate=None):
  state = tracker.init(image_size=size, frame_rate=frame_rate)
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
  ap.add_argument("--async-dispatch", action="store_true",
                  help="keep JAX's default asynchronous CPU dispatch (mot-jax runs inline)")
  ap.add_argument("--sections", nargs="+", default=["mot17", "appearance", "kitti3d", "penalty"],
                  help="mot17 (2D trackers vs SORT), appearance (PETS09 + a 30-person synthetic "
                       "scene), kitti3d (3D tracker on KITTI val Car), penalty (eq. 9 timing)")
  ap.add_argument("--debug", action="store_true", help="on an error, print the traceback")
  args = ap.parse_args()
  return errors.run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


def run(args) -> None:
  if not args.async_dispatch:
    inline_cpu_dispatch()  # as mot-jax does (mot_jax.cpu_affinity)
  root = resolve_data_root(args.data_root)
  with single_core(enable=not args.no_pin):
    if "appearance" in args.sections:
      appearance_table(root, args.repeats, overrides=args.set)
    if "kitti3d" in args.sections:
      kitti3d_table(root, args.repeats)
    if "penalty" in args.sections:
      penalty_table()
  if "mot17" not in args.sections:
    return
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
      runners[f"{tag} batch"] = (lambda t: lambda f, sz, fr: t.run(f, sz, frame_rate=fr))(tracker)
      if rule == args.rules[0]:
        runners[f"{tag} online"] = (lambda t: lambda f, sz, fr: _online(t, f, sz, fr))(tracker)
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
        f"runs; {'pinned to one core' if not args.no_pin else 'not pinned'}; JAX CPU dispatch "
        f"{'asynchronous' if args.async_dispatch else 'inline'}\n")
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
  if "kalman" in args.configs:
    with single_core(enable=not args.no_pin):
      host_device_split(build_tracker(load_config("kalman", args.set)), inputs, args.repeats)


def host_device_split(tracker, inputs, repeats: int) -> None:
  """Where a Kalman frame's time goes: the jitted step (dispatch + compute + copy, timed per
  call), the host around it (the rest of ``Tracker.run``), and the host alone, replaying the
  recorded step outputs through ``Tracker.run`` with no device call (the association, the
  lifecycle and the report of the same frames)."""
  from mot_jax.tracking import tracker as tracker_mod
  frames = sum(len(f) for f, _, _ in inputs)
  step = _Timer(tracker._step)
  tracker._step = step
  record = []
  run_all = lambda: [tracker.run(f, size, frame_rate=fr) for f, size, fr in inputs]
  split = []
  for _ in range(repeats):
    step.seconds = 0.0
    t0 = time.perf_counter()
    run_all()
    split.append((time.perf_counter() - t0, step.seconds))
  recorder = tracker._step

  def rec(*a):
    slots, out = recorder(*a)
    record.append((slots, tracker_mod._fetch(out)))
    return slots, out
  tracker._step = rec
  want = run_all()
  replay = []
  fetch = tracker_mod._fetch
  try:
    tracker_mod._fetch = lambda out: out
    for _ in range(repeats):
      it = iter(record)
      tracker._step = lambda *a: next(it)
      t0 = time.perf_counter()
      got = run_all()
      replay.append(time.perf_counter() - t0)
  finally:
    tracker_mod._fetch = fetch
  assert all(np.array_equal(a.rows(), b.rows()) for a, b in zip(want, got)), "replay differs"
  total, dev = np.median([t for t, _ in split]), np.median([d for _, d in split])
  us = lambda sec: f"{sec / frames * 1e6:.0f}"
  print(f"\nmot_jax kalman (batch), per frame (median of {repeats}): total {us(total)} us = "
        f"jitted step {us(dev)} us + host {us(total - dev)} us; host alone (recorded step "
        f"outputs replayed, no device call) {us(np.median(replay))} us")


class _Timer:
  """Wraps a callable; accumulates its wall time (blocking on JAX results)."""

  def __init__(self, fn):
    self.fn, self.seconds = fn, 0.0

  def __call__(self, *a, **k):
    import jax
    t0 = time.perf_counter()
    out = jax.block_until_ready(self.fn(*a, **k))
    self.seconds += time.perf_counter() - t0
    return out


def _timed_appearance_run(config, frames, size, overrides=()):
  """Runs an appearance config over decoded frames; returns (seconds per part, total)."""
  import dataclasses
  tracker = build_tracker(load_config(config, list(overrides)))
  (name, ex), = tracker.extras.items()  # one appearance term
  crop = _Timer(ex.prepare)
  tracker.extras[name] = dataclasses.replace(ex, prepare=crop)
  (embed_fn, traces), step = tracker._embed[name], _Timer(tracker._step)
  embed = _Timer(embed_fn)
  tracker._embed[name], tracker._step = (embed, traces), step
  tracker.run(frames[:3], size)  # compile the buckets the first frames need
  for t in (crop, embed, step):
    t.seconds = 0.0
  t0 = time.perf_counter()
  tracker.run(frames, size)
  total = time.perf_counter() - t0
  return {"crop": crop.seconds, "embed": embed.seconds, "step": step.seconds,
          "host": total - crop.seconds - embed.seconds - step.seconds}, total


def appearance_table(root, repeats: int, configs=("kalman_appearance", "lstm_appearance"),
                     overrides=()):
  """Frames per second of the appearance trackers on PETS09-S2L1 (795 frames, video) and on a
  synthetic scene with about 30 detected people per frame (1280x720, 75 people); split into crop (host, OpenCV), embed (stage 1,
  jitted), step (motion + eq. 4 correlation of all pairs + IoU, jitted) and host (association,
  lifecycle); video decoding timed separately (frames decoded before the clock starts)."""
  from mot_jax import synthetic
  from mot_jax.tracking.types import Frame
  import tempfile
  seqs = [root / "MOT15" / "train" / "PETS09-S2L1"]
  tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
  seqs.append(synthetic.generate_sequence(
      tmp, synthetic.SceneConfig(seed=7, num_frames=150, num_objects=75, width=1280,
                                 height=720), name="synthetic-crowd"))
  print("Appearance trackers, median of", repeats, "runs (seconds per frame split, ms)\n")
  print("| sequence | tracker | people/frame | decode ms | crop ms | embed ms | step ms | "
        "host ms | frames/s (tracking) |")
  print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
  for seq_dir in seqs:
    seq = mc.load_sequence(seq_dir)
    t0 = time.perf_counter()
    src = seq.frames()
    images = [src.read(k) for k in range(1, seq.info.seq_length + 1)]
    src.close()
    decode = (time.perf_counter() - t0) / len(images)
    dets = seq.det.split_by_frame(seq.info.seq_length)
    frames = [Frame(b, s, None, img) for (b, s), img in zip(dets, images)]
    size = (seq.info.im_width, seq.info.im_height)
    per_frame = np.mean([np.sum(s >= 0.5) for _, s in dets])
    for config in configs:
      runs = [_timed_appearance_run(config, frames, size, overrides) for _ in range(repeats)]
      totals = np.array([r[1] for r in runs])
      k = int(np.argsort(totals)[len(totals) // 2])
      parts, total = runs[k]
      n = len(frames)
      ms = {p: 1e3 * v / n for p, v in parts.items()}
      print(f"| {seq.name} | {config} | {per_frame:.1f} | {1e3 * decode:.2f} | {ms['crop']:.2f} "
            f"| {ms['embed']:.2f} | {ms['step']:.2f} | {ms['host']:.2f} | {n / total:.1f} |")
  print()


def kitti3d_table(root, repeats: int, configs=("kalman3d", "bev_lstm")):
  """Frames per second of the 3D trackers on KITTI val, Car only and all three classes (one
  tracker per class with its ``per_class`` settings, as ``mot-jax track3d`` runs them): the 3D
  overlaps as they run (pre-gated, the clipped-edge intersection) beside eq. 9's
  Sutherland-Hodgman clipper, pre-gated too (the code before the clipped edges; the same
  tracks), repeats interleaved, the ratio of the medians."""
  from mot_jax import kitti_runner as kr
  kroot = root / "KITTI"
  seqs = [kr.load_sequence(kroot, s) for s in kr.parse_seqs(kroot, "val")]
  print("3D trackers on KITTI val (PointRCNN detections), tracking only, median of", repeats,
        "interleaved runs\n")
  print("| tracker | classes | frames | frames/s Sutherland-Hodgman | frames/s clipped edges "
        "| ratio |")
  print("|---|---|---:|---:|---:|---:|")
  for config in configs:
    try:
      variants = [kr.build_class_trackers(load_config(config), clipper=c)
                  for c in ("sutherland_hodgman", "edges")]
    except (ImportError, OSError, ValueError) as e:
      print(f"| {config} | - | - | not available: {e} | | |")
      continue
    for classes in (("Car",), kr.CLASSES_3D):
      # Each class through its own tracker, as track3d does; a frame counts once.
      frames = {c: [list(kr.pointrcnn_frames(kroot, s, (c,))) for s in seqs] for c in classes}
      works = [[(trackers[c], frames[c]) for c in classes] for trackers in variants]
      for work in works:
        for tracker, fr in work:
          for f, s in zip(fr, seqs):
            tracker.warmup(image_size=s.image_size)
            tracker.run(f, image_size=s.image_size, frame_rate=kr.FRAME_RATE)
      ts = [[], []]
      for _ in range(repeats):
        for k, work in enumerate(works):
          t0 = time.perf_counter()
          for tracker, fr in work:
            for f, s in zip(fr, seqs):
              tracker.run(f, image_size=s.image_size, frame_rate=kr.FRAME_RATE)
          ts[k].append(time.perf_counter() - t0)
      n = sum(s.num_frames for s in seqs)
      old, new = (n / np.median(t) for t in ts)
      print(f"| {config} | {'+'.join(classes)} | {n} | {old:.0f} | {new:.0f} | {new / old:.2f} |",
            flush=True)
  print()


def penalty_table(counts=(8, 64, 256), calls: int = 10):
  """Time of the batched eq. 9 BEV-overlap penalty (value and gradient) per frame."""
  import jax
  import jax.numpy as jnp
  try:
    from mot_jax.losses import bev as bev_loss
  except ImportError as e:
    print(f"eq. 9 penalty: not available ({e})\n")
    return
  print(f"Eq. 9 BEV-overlap penalty (losses.bev.overlap_penalty, all n(n-1)/2 pairs of one "
        f"frame), median of {calls} calls (ms)\n")
  print("| boxes | value ms | value + grad ms |")
  print("|---:|---:|---:|")
  rng = np.random.default_rng(0)
  for n in counts:
    box = np.column_stack([rng.uniform(-20, 20, n), np.full(n, 1.6), rng.uniform(5, 60, n),
                           np.full(n, 1.5), rng.uniform(1.5, 2, n), rng.uniform(3.5, 4.5, n),
                           rng.uniform(-np.pi, np.pi, n)]).astype(np.float32)
    box = jnp.asarray(box)[None]  # one frame of n boxes
    cfg = bev_loss.BEVLossConfig(num_classes=3, pair_budget=0)  # every pair of the frame
    cls = jnp.asarray(rng.integers(0, 3, (1, n)))
    mask = jnp.ones((1, n), bool)
    xi = jnp.ones((3, 3))

    def pen(b):
      return bev_loss.overlap_penalty(cfg, xi, b, cls, mask)[0]

    val, grad = jax.jit(pen), jax.jit(jax.grad(pen))
    res = []
    for fn in (val, grad):
      jax.block_until_ready(fn(box))
      ts = []
      for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(box))
        ts.append(time.perf_counter() - t0)
      res.append(1e3 * np.median(ts))
    print(f"| {n} | {res[0]:.3f} | {res[1]:.3f} |")
  print()


def latency_table(config_names, track_counts, dets: int = 32, calls: int = 200):
  """Median latency of the fused jitted step (motion update + predict + pairwise matrices +
  one device_get) per live-track count: every slot matched every frame, ``dets`` detections."""
  import jax
  from mot_jax.tracking.state import empty_slots
  from mot_jax.tracking.types import Detections
  print(f"Per-frame latency of the jitted step, {dets} detections, median of {calls} calls "
        f"(microseconds)\n")
  print("| live tracks | " + " | ".join(config_names) + " |")
  print("|---:|" + "---:|" * len(config_names))
  rows = {n: [] for n in track_counts}
  for name in config_names:
    tracker = build_tracker(load_config(name))
    size = jax.numpy.asarray([1920.0, 1080.0])
    for n in track_counts:
      slots = empty_slots(tracker.model, {}, n, dets, tracker.geometry.dummy_box, size)
      det = Detections.empty(dets, tracker.geometry.dummy_box)
      det.boxes[:] = [500.0, 400.0, 40.0, 100.0]
      det.scores[:], det.valid[:], det.present[:] = 0.9, True, True
      packed = det.pack()
      slot_det = np.arange(n, dtype=np.int32) % dets
      zero = np.zeros(n, np.int32)
      born = np.stack([slot_det, zero + 1, zero])  # Association.packed: every slot born
      every = np.stack([slot_det, zero, zero])  # then matched, every frame
      slots, out = tracker._step(tracker.step_params, slots, born, packed, None, size)
      ts = []
      for i in range(calls + 1):
        t0 = time.perf_counter()
        slots, out = tracker._step(tracker.step_params, slots, every, packed, None, size)
        jax.device_get(out)
        ts.append(time.perf_counter() - t0)
      rows[n].append(np.median(ts[1:]) * 1e6)
  for n in track_counts:
    print(f"| {n} | " + " | ".join(f"{v:.0f}" for v in rows[n]) + " |")
  print()


if __name__ == "__main__":
  sys.exit(main())
