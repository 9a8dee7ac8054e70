"""External reference trackers run on our detections (optional dependency: ``trackers``).

``trackers`` (Roboflow, clean-room re-implementations) packages SORT, ByteTrack and OC-SORT.
We feed them exactly the detections our tracker sees (same score threshold) and write
MOTChallenge result files, so `mot-jax eval` scores both the same way.
"""

from __future__ import annotations

import time

import numpy as np

from mot_jax.data import motchallenge as mc
from mot_jax.errors import InputError

# SORT as in the paper (Bewley et al. 2016): max_age 1, min_hits 3, IoU threshold 0.3.
SORT_PAPER = dict(lost_track_buffer=1, minimum_consecutive_frames=3, minimum_iou_threshold=0.3)


def make(name: str, frame_rate: float, score_threshold: float, **kwargs):
  """Builds a ``trackers`` tracker: "sort" (paper settings), "sort_default", "bytetrack",
  "ocsort"."""
  try:
    import trackers
  except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("the external baselines need `pip install trackers` "
                      "(make bench installs it)") from e
  if name == "sort":
    return trackers.SORTTracker(frame_rate=frame_rate, track_activation_threshold=score_threshold,
                                **{**SORT_PAPER, **kwargs})
  if name == "sort_default":
    return trackers.SORTTracker(frame_rate=frame_rate, track_activation_threshold=score_threshold,
                                **kwargs)
  if name == "bytetrack":
    return trackers.ByteTrackTracker(frame_rate=frame_rate, **kwargs)
  if name == "ocsort":
    return trackers.OCSORTTracker(frame_rate=frame_rate, **kwargs)
  raise InputError(f"unknown external tracker {name!r}")


def run_external(name: str, frames, frame_rate: float, score_threshold: float, **kwargs):
  """Runs an external tracker over per-frame (boxes xywh, scores).

  ByteTrack and OC-SORT get every detection (they use low-score ones by design); SORT gets
  the detections above ``score_threshold``, like our tracker.

  Returns:
    (rows [R, 7] frame, id, x, y, w, h, score; tracker-only seconds).
  """
  import supervision as sv
  tracker = make(name, frame_rate, score_threshold, **kwargs)
  filt = name.startswith("sort")
  inputs = []
  for b, s in frames:
    keep = s >= score_threshold if filt else np.ones(len(s), bool)
    b, s = np.asarray(b)[keep], np.asarray(s)[keep]
    inputs.append(sv.Detections(xyxy=np.column_stack([b[:, :2], b[:, :2] + b[:, 2:]]).reshape(-1, 4),
                                confidence=s.astype(np.float32),
                                class_id=np.zeros(len(s), int)))
  rows = []
  t0 = time.perf_counter()
  outs = [tracker.update(d) for d in inputs]
  seconds = time.perf_counter() - t0
  for k, out in enumerate(outs, start=1):
    ok = out.tracker_id >= 0
    xyxy = out.xyxy[ok]
    conf = out.confidence[ok] if out.confidence is not None else np.ones(ok.sum())
    rows.append(np.column_stack([np.full(ok.sum(), k), out.tracker_id[ok] + 1, xyxy[:, :2],
                                 xyxy[:, 2:] - xyxy[:, :2], conf]))
  return (np.concatenate(rows) if rows else np.zeros((0, 7))), seconds


def track_sequence_external(name: str, seq_dir, out_dir, score_threshold: float = 0.5, **kwargs):
  """Runs an external tracker on one sequence folder; writes OUT_DIR/<name>.txt."""
  from pathlib import Path
  seq = mc.load_sequence(seq_dir)
  frames = seq.det.split_by_frame(seq.info.seq_length)
  rows, seconds = run_external(name, frames, seq.info.frame_rate, score_threshold, **kwargs)
  mc.write_results(Path(out_dir) / f"{seq.name}.txt", rows[:, 0], rows[:, 1], rows[:, 2:6],
                   rows[:, 6])
  return seq.info.seq_length, seconds
