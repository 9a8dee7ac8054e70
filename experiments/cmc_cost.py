"""What camera-motion compensation costs per frame, apart from tracking (mot_jax/tracking/cmc.py).

    python experiments/cmc_cost.py --data-root ../shared/data [--repeats 3]
        [--seqs MOT17/train/MOT17-05-FRCNN,...] [--frame-seqs MOT15/train/PETS09-S2L1,...]

Three tables:

* the detection estimator alone (``cmc.estimate_from_boxes``) on each sequence, replayed on
  the tracks a ``cmc.method=detections`` run reported in frame k-1 and frame k's confident
  detections: median and mean microseconds per frame, and the share of frames it returned a
  warp (not the identity);
* tracking with it against tracking without it (``kalman`` vs ``kalman`` +
  ``cmc.method=detections``), tracker-only time (``mot_jax.runner.timed_run``: compiled first),
  the two interleaved ``--repeats`` times: the median frames/s of each and their ratio;
* the frame estimator (``cmc.sequence_warps``: decode, downscale, corners, optical flow, RANSAC)
  on the sequences with every frame, into a fresh cache: milliseconds per frame in all and
  for decoding alone (the same frames read again), so the flow's own cost is the difference.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mot_jax import runner  # noqa: E402
from mot_jax.config import build_tracker, load_config  # noqa: E402
from mot_jax.data import motchallenge as mc  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.errors import run_reported  # noqa: E402
from mot_jax.tracking import cmc  # noqa: E402

SEQS = ("MOT17/train/MOT17-02-FRCNN", "MOT17/train/MOT17-04-FRCNN",
        "MOT17/train/MOT17-05-FRCNN", "MOT17/train/MOT17-10-FRCNN",
        "MOT17/train/MOT17-13-FRCNN", "MOT15/train/ETH-Bahnhof", "MOT15/train/KITTI-13",
        "MOT15/train/Venice-2")
FRAME_SEQS = ("MOT15/train/TUD-Campus", "MOT15/train/PETS09-S2L1")


def _track(tracker, seq):
  size = (seq.info.im_width, seq.info.im_height)
  res, stats = runner.timed_run(tracker, seq.name, seq.iter_frames(), size, seq.det.frame,
                                seq.det.scores)
  return res, stats.seconds


def detection_cost(seq, plain, on, repeats: int):
  """(estimator microseconds per frame: median, mean; share of frames with a warp;
  frames/s without, with) of trackers ``plain`` and ``on`` (``cmc.method=detections``)."""
  fps = {"plain": [], "on": []}
  res = None
  for _ in range(repeats):
    for name, tracker in (("plain", plain), ("on", on)):
      r, seconds = _track(tracker, seq)
      fps[name].append(seq.info.seq_length / seconds)
      if name == "on":
        res = r
  n = seq.info.seq_length
  t_bounds = np.searchsorted(res.frame, np.arange(1, n + 2))
  d_bounds = np.searchsorted(seq.det.frame, np.arange(1, n + 2))
  width = seq.info.im_width
  times, moved = [], 0
  for k in range(2, n + 1):
    prev = res.boxes[t_bounds[k - 2]:t_bounds[k - 1]]
    lo, hi = d_bounds[k - 1], d_bounds[k]
    # the detections the compensator reads: those that can start a track
    cur = seq.det.boxes[lo:hi][seq.det.scores[lo:hi] >= on.cfg.det_score_threshold]
    t0 = time.perf_counter()
    m, _ = cmc.estimate_from_boxes(prev, cur, width, on.cmc)
    times.append(time.perf_counter() - t0)
    moved += not np.array_equal(m, cmc.IDENTITY)
  us = np.asarray(times) * 1e6
  return (float(np.median(us)), float(us.mean()), moved / max(1, n - 1),
          float(np.median(fps["plain"])), float(np.median(fps["on"])))


def frame_cost(seq, cfg):
  """(ms per frame: estimation in all, decoding alone)."""
  with tempfile.TemporaryDirectory() as tmp:
    _, info = cmc.sequence_warps(seq, cfg, cache=Path(tmp))
  source = seq.frames()
  t0 = time.perf_counter()
  try:
    for k in range(1, seq.info.seq_length + 1):
      source.read(k)
  finally:
    source.close()
  decode = time.perf_counter() - t0
  n = seq.info.seq_length
  return 1e3 * info["seconds"] / n, 1e3 * decode / n


def run(args) -> int:
  root = Path(args.data_root) if args.data_root else resolve_data_root()
  # built once (each compiles): the same trackers for every sequence
  plain = build_tracker(load_config("kalman"))
  on = build_tracker(load_config("kalman", ["cmc.method=detections"]))
  print("Detection estimator (cmc.method=detections, defaults), per frame; tracking "
        f"frames/s median of {args.repeats} interleaved runs\n")
  print("| sequence | frames | estimator median us | mean us | frames with a warp | "
        "kalman fps | + cmc fps | ratio |")
  print("|---|---:|---:|---:|---:|---:|---:|---:|")
  for name in args.seqs.split(","):
    seq = mc.load_sequence(root / name)
    med, mean, share, f0, f1 = detection_cost(seq, plain, on, args.repeats)
    print(f"| {seq.name} | {seq.info.seq_length} | {med:.0f} | {mean:.0f} | {100 * share:.0f} % "
          f"| {f0:.0f} | {f1:.0f} | {f1 / f0:.2f} |", flush=True)
  frame_cfg = load_config("kalman", ["cmc.method=frames"]).cmc
  print("\nFrame estimator (cmc.method=frames, defaults: downscale 2, 1000 corners), per frame, "
        "computed once into a fresh cache\n")
  print("| sequence | frames | size | all ms | decoding ms | flow + fit ms |")
  print("|---|---:|---|---:|---:|---:|")
  for name in args.frame_seqs.split(","):
    seq = mc.load_sequence(root / name)
    total, decode = frame_cost(seq, frame_cfg)
    print(f"| {seq.name} | {seq.info.seq_length} | {seq.info.im_width}x{seq.info.im_height} | "
          f"{total:.2f} | {decode:.2f} | {total - decode:.2f} |", flush=True)
  return 0


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--data-root", default=None)
  p.add_argument("--repeats", type=int, default=3)
  p.add_argument("--seqs", default=",".join(SEQS))
  p.add_argument("--frame-seqs", default=",".join(FRAME_SEQS))
  p.add_argument("--debug", action="store_true")
  args = p.parse_args(argv)
  return run_reported(Path(__file__).name, lambda: run(args), debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
