"""External reference trackers run on our detections (optional dependency: ``trackers``).

``trackers`` (Roboflow, clean-room re-implementations) packages SORT, ByteTrack, OC-SORT and
BoT-SORT. We feed them exactly the detections our tracker sees (same score threshold) and write
MOTChallenge result files (MOT folders) or KITTI tracking result files (KITTI 2D on the RRC
detections), so `mot-jax eval` scores theirs and ours the same way.

Every one of these trackers reports, for a matched track, the matched *detection* box (its
``update`` returns the input detections with ids), never its filter's state.
"""

from __future__ import annotations

import time

import numpy as np

from mot_jax.data import motchallenge as mc
from mot_jax.errors import InputError
from mot_jax.tracking import interpolate

# KITTI tracking's frames are 10 Hz (Geiger et al. 2012); the `trackers` packages scale their
# lost-track buffers (given in 30 fps frames) by frame_rate / 30.
KITTI_FRAME_RATE = 10.0

# SORT as in the paper (Bewley et al. 2016): max_age 1, min_hits 3, IoU threshold 0.3.
SORT_PAPER = dict(lost_track_buffer=1, minimum_consecutive_frames=3, minimum_iou_threshold=0.3)


def make(name: str, frame_rate: float, score_threshold: float, **kwargs):
  """Builds a ``trackers`` tracker: "sort" (paper settings), "sort_default", "bytetrack",
  "ocsort", "botsort" (its camera-motion compensation off: it needs the frames, and we feed
  detections only)."""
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
  if name == "botsort":
    return trackers.BoTSORTTracker(frame_rate=frame_rate, **{"enable_cmc": False, **kwargs})
  raise InputError(f"unknown external tracker {name!r}")


def run_external(name: str, frames, frame_rate: float, score_threshold: float, **kwargs):
  """Runs an external tracker over per-frame (boxes xywh, scores).

  ByteTrack, OC-SORT and BoT-SORT get every detection (they use low-score ones); SORT gets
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


def track_sequence_external(name: str, seq_dir, out_dir, score_threshold: float = 0.5, *,
                            interpolate_max_gap: int = 0, **kwargs):
  """Runs an external tracker on one sequence folder; writes OUT_DIR/<name>.txt.
  ``interpolate_max_gap``: its tracks' gaps of at most this many frames filled, offline, by
  our function (:mod:`mot_jax.tracking.interpolate`; 0: none)."""
  from pathlib import Path
  seq = mc.load_sequence(seq_dir)
  frames = seq.det.split_by_frame(seq.info.seq_length)
  rows, seconds = run_external(name, frames, seq.info.frame_rate, score_threshold, **kwargs)
  rows = interpolate.fill_rows(rows, interpolate_max_gap)
  mc.write_results(Path(out_dir) / f"{seq.name}.txt", rows[:, 0], rows[:, 1], rows[:, 2:6],
                   rows[:, 6])
  return seq.info.seq_length, seconds


def track_kitti_sequence_external(name: str, root, seq_name: str, out_dir,
                                  score_floor: float, classes=None, *,
                                  interpolate_max_gap: int = 0, **kwargs):
  """Runs an external tracker on one KITTI sequence's RRC 2D detections; writes
  OUT_DIR/NNNN.txt in KITTI tracking result format (what ``mot-jax eval --kitti-root`` reads).

  Class by class, as ``mot-jax track --kitti-root`` is class-aware: one fresh tracker per class
  on that class's detections, ids kept unique across classes. Every tracker (SORT, ByteTrack,
  OC-SORT and BoT-SORT alike) sees only the detections with score >= ``score_floor``, the same
  ones our tracker's ``tracker.det_score_threshold`` lets through; the detections are read and
  the results written by the KITTI runner's own code (:mod:`mot_jax.kitti_runner`,
  :func:`mot_jax.data.kitti.format_results`). ``interpolate_max_gap``: as for
  :func:`track_sequence_external`, class by class.

  Returns:
    (frames, tracker-only seconds).
  """
  from pathlib import Path
  from mot_jax import kitti_runner
  from mot_jax.data import kitti
  from mot_jax.data.motchallenge import write_atomic
  seq = kitti_runner.load_sequence(root, seq_name)
  parts, offset, seconds = [], 0, 0.0
  for cls in tuple(classes or kitti_runner.CLASSES_2D):
    frames = []
    for boxes, scores, _, _ in kitti_runner.rrc_frames(root, seq, (cls,)):
      keep = scores >= score_floor
      frames.append((boxes[keep], scores[keep]))
    rows, secs = run_external(name, frames, KITTI_FRAME_RATE, score_floor, **kwargs)
    rows = interpolate.fill_rows(rows, interpolate_max_gap)
    seconds += secs
    ids = rows[:, 1].astype(np.int64) + offset
    offset = int(ids.max()) + 1 if len(ids) else offset
    parts.append((rows, ids, np.full(len(rows), cls)))
  rows = np.concatenate([p[0] for p in parts])
  ids = np.concatenate([p[1] for p in parts])
  types = np.concatenate([p[2] for p in parts])
  xyxy = np.column_stack([rows[:, 2:4], rows[:, 2:4] + rows[:, 4:6]])
  # run_external counts frames from 1 (MOTChallenge); KITTI files count from 0.
  text = kitti.format_results(rows[:, 0].astype(np.int64) - 1, ids, types, xyxy,
                              scores=rows[:, 6])
  write_atomic(Path(out_dir) / f"{seq.name}.txt", text)
  return seq.num_frames, seconds
