"""Library side of ``mot-jax track --kitti-root`` (2D, RRC detections) and ``mot-jax track3d``
(3D, PointRCNN detections): KITTI sequences streamed through the same tracker loop.

The KITTI layout is that of ``../shared/data/KITTI`` (see its README): labels and calibration in
``tracking/training/{label_02,calib}``, detections in ``detections/{rrc,pointrcnn}/training/
<Class>/NNNN.txt``, frames counted from 0. Results go to ``OUT_DIR/NNNN.txt`` in KITTI tracking
result format, all classes in one file (:func:`mot_jax.data.kitti.format_results`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mot_jax.data import kitti
from mot_jax.data.motchallenge import write_atomic
from mot_jax.errors import ConfigError, DataFormatError, InputError
from mot_jax.runner import TrackStats

CLASSES_2D = ("Car", "Pedestrian")  # RRC detects these two
CLASSES_3D = ("Car", "Pedestrian", "Cyclist")  # PointRCNN's classes
FRAME_RATE = 10.0  # KITTI tracking is recorded at 10 frames/s (tracker.reference_fps reads it)


@dataclasses.dataclass(frozen=True)
class KittiSequence:
  name: str  # "0001"
  num_frames: int
  image_size: tuple[float, float]  # (W, H)
  P2: np.ndarray  # [3, 4] left colour camera projection


def load_sequence(root: str | os.PathLike, seq: str) -> KittiSequence:
  """Length (seqmap, else labels), image size and camera of one KITTI training sequence."""
  from mot_jax.eval.kitti import sequence_length
  root = Path(root)
  seq = str(seq).zfill(4)
  calib = root / "tracking" / "training" / "calib" / f"{seq}.txt"
  if not calib.is_file():
    raise DataFormatError(calib, None, f"a KITTI calib file for sequence {seq} (is --kitti-root "
                          f"{root} a KITTI folder with tracking/training/calib?)")
  size = kitti.image_size(root / "tracking" / "training" / "image_02" / seq)
  return KittiSequence(name=seq, num_frames=sequence_length(root, seq), image_size=size,
                       P2=kitti.read_calib(calib).P[2])


def _detection_file(root, detector, cls, seq) -> Path:
  path = Path(root) / "detections" / detector / "training" / cls / f"{seq}.txt"
  if not path.is_file():
    raise DataFormatError(path, None, f"{detector} detections of class {cls} for sequence {seq}")
  return path


def _frames(frame, per_class, num_frames):
  """Yields, for frames 0..num_frames-1, (boxes, scores, classes) of that frame."""
  bounds = np.searchsorted(frame, np.arange(num_frames + 1))
  boxes, scores, classes = per_class
  for k in range(num_frames):
    lo, hi = bounds[k], bounds[k + 1]
    yield boxes[lo:hi], scores[lo:hi], classes[lo:hi], None


def rrc_frames(root, seq: KittiSequence, classes=CLASSES_2D):
  """RRC 2D detections streamed per frame: boxes (x, y, w, h), scores, class index."""
  parts = []
  for c, name in enumerate(classes):
    d = kitti.read_rrc(_detection_file(root, "rrc", name, seq.name), seq.num_frames)
    xywh = np.column_stack([d.box2d[:, :2], d.box2d[:, 2:] - d.box2d[:, :2]])
    parts.append((d.frame, xywh, d.score, np.full(len(d.frame), c)))
  return _merge(parts, seq.num_frames)


def pointrcnn_frames(root, seq: KittiSequence, classes=CLASSES_3D):
  """PointRCNN 3D detections streamed per frame: boxes (x, y, z, h, w, l, ry) in camera
  coordinates, scores (the detector's logit through a sigmoid, so thresholds live in [0, 1];
  the 3D evaluation sweeps them and is unaffected by a monotone map), class index."""
  parts = []
  for c, name in enumerate(classes):
    d = kitti.read_pointrcnn(_detection_file(root, "pointrcnn", name, seq.name), seq.num_frames)
    box7 = np.column_stack([d.loc, d.dims, d.rot_y])
    parts.append((d.frame, box7, 1.0 / (1.0 + np.exp(-d.score)), np.full(len(d.frame), c)))
  return _merge(parts, seq.num_frames)


def _merge(parts, num_frames):
  frame = np.concatenate([p[0] for p in parts])
  order = np.argsort(frame, kind="stable")
  cat = [np.concatenate([p[i] for p in parts])[order] for i in (1, 2, 3)]
  return _frames(frame[order], cat, num_frames)


def _clip_to_image(box2d, size):
  w, h = size
  out = np.asarray(box2d, np.float64).copy()
  out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0, w - 1)
  out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0, h - 1)
  return out


def _run_classes(tracker, frames, seq: KittiSequence):
  """Warms the tracker up for every detection capacity the frames need, then tracks them
  (:func:`mot_jax.runner.timed_run`, the MOTChallenge runner's timing path).

  The detection files are read whole anyway; listing the frames lets the warm-up compile every
  detection capacity the sequence grows through, so the timing measures tracking.
  """
  from mot_jax.runner import timed_run
  counts = [len(f[1]) for f in frames]
  frame_index = np.repeat(np.arange(len(frames)), counts)
  scores = np.concatenate([f[1] for f in frames]) if frames else np.zeros(0)
  return timed_run(tracker, seq.name, frames, seq.image_size, frame_index, scores,
                   frame_rate=FRAME_RATE)


def track_sequence(tracker, root, seq_name: str, out_dir, three_d: bool,
                   classes=None) -> TrackStats:
  """Tracks one KITTI sequence (2D on RRC or 3D on PointRCNN); writes OUT_DIR/NNNN.txt.

  Args:
    tracker: one class-aware :class:`~mot_jax.tracking.tracker.Tracker` for all classes, or a
      mapping class name -> tracker (one tracker per class on that class's detections, as
      AB3DMOT runs; :func:`build_class_trackers`). Track ids stay unique across classes.
    classes: the class names to track (default: the detector's classes); with a mapping, each
      must be one of its keys.
  """
  seq = load_sequence(root, seq_name)
  classes = tuple(classes or (CLASSES_3D if three_d else CLASSES_2D))
  groups = ([((c,), tracker[c]) for c in classes] if isinstance(tracker, Mapping)
            else [(classes, tracker)])
  stream = pointrcnn_frames if three_d else rrc_frames
  parts, timings, offset = [], [], 0
  for names, trk in groups:
    res, stats = _run_classes(trk, list(stream(root, seq, names)), seq)
    timings.append(stats)
    ids = res.ids + offset
    offset = int(ids.max()) + 1 if len(ids) else offset
    types = np.array(names)[res.classes] if len(res.classes) else np.zeros(0, str)
    parts.append((res, ids, types))
  order = np.argsort(np.concatenate([p[0].frame for p in parts]), kind="stable")

  def cat(values):
    return np.concatenate(values)[order]

  frame, ids, types = cat([p[0].frame for p in parts]), cat([p[1] for p in parts]), cat(
      [p[2] for p in parts])
  boxes, scores = cat([p[0].boxes for p in parts]), cat([p[0].scores for p in parts])
  if three_d:
    from mot_jax.boxes3d import project_to_image
    box2d = _clip_to_image(project_to_image(boxes, seq.P2), seq.image_size)
    text = kitti.format_results(frame - 1, ids, types, box2d, dims=boxes[:, 3:6],
                                loc=boxes[:, :3], rot_y=boxes[:, 6], scores=scores)
  else:
    xyxy = np.column_stack([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]])
    text = kitti.format_results(frame - 1, ids, types, xyxy, scores=scores)
  write_atomic(Path(out_dir) / f"{seq.name}.txt", text)
  return TrackStats(seq.name, seq.num_frames, *(sum(getattr(t, f) for t in timings) for f in (
      "seconds", "warmup_seconds", "compiled", "cache_hits")))


def build_class_trackers(cfg, classes=CLASSES_3D, *, pregate: bool = True,
                         clipper: str = "edges") -> dict:
  """One tracker per class (``track3d``; ``track --kitti-root`` with ``per_class`` settings,
  ``classes=CLASSES_2D``): class name -> tracker of
  :func:`mot_jax.config.class_config` (the shared settings with that class's ``per_class``
  overrides). ``pregate=False`` gives the 3D overlap terms their full matrices, ``clipper=
  "sutherland_hodgman"`` eq. 9's clipper in place of the clipped-edge intersection
  (:func:`mot_jax.costs.overlaps3d.variant_term`): the same results, slower; benchmarks
  compare."""
  from mot_jax.config import build_tracker, class_config
  out = {}
  for c in classes:
    one = class_config(cfg, c)
    costs = None
    if not pregate or clipper != "edges":
      from mot_jax.costs import overlaps3d
      stages = tuple(s for s in one.stages if s.enabled)
      names = {t for s in stages for t in s.terms} & set(overlaps3d.MAX_DISTANCE)
      costs = {n: overlaps3d.variant_term(n, one.parts[n], stages, pregate=pregate,
                                          clipper=clipper) for n in names}
    out[c] = build_tracker(one, costs=costs)
  return out


def parse_seqs(root, seqs: str | list[str]) -> list[str]:
  """``"0001,0006"``, a list, or a seqmap name (``val``, ``train``) -> sequence names."""
  if isinstance(seqs, str):
    if seqs in ("val", "train"):
      return kitti.read_seqmap(Path(root) / "tracking" / "splits" / f"{seqs}.seqmap")
    seqs = [s for s in seqs.split(",") if s.strip()]
  names = [str(s).strip() for s in seqs]
  if not names:
    raise InputError("--seqs: no sequence given (val, train, or names such as 0001,0006)")
  labels = Path(root) / "tracking" / "training" / "label_02"
  have = sorted(p.stem for p in labels.glob("*.txt"))
  for s in names:
    if not s.isdigit() or (have and s.zfill(4) not in have):
      known = f" (it has {have[0]} .. {have[-1]})" if have else ""
      raise InputError(f"--seqs: no KITTI sequence {s!r} in {labels}{known}; give val, train "
                       f"or sequence numbers such as 0001,0006")
  return [s.zfill(4) for s in names]


def track_kitti(root, seqs, out_dir, tracker, three_d: bool) -> list[TrackStats]:
  Path(out_dir).mkdir(parents=True, exist_ok=True)
  return [track_sequence(tracker, root, s, out_dir, three_d) for s in parse_seqs(root, seqs)]


def check_root(root) -> Path:
  root = Path(root)
  need = root / "tracking" / "training" / "label_02"
  if not need.is_dir():
    raise InputError(f"--kitti-root {root}: expected a KITTI folder with tracking/training/"
                     f"label_02 (the layout of ../shared/data/KITTI)")
  return root


def kitti_config(config_name: str, overrides=(), *, three_d: bool):
  """The config KITTI tracking runs: 2D is class-aware (Car and Pedestrian tracks never
  exchange detections); the config's geometry must match the command.

  Raises:
    ConfigError: a 2D config with ``per_class`` settings for a class the RRC detections do not
      have (``cyclist``), or with ``tracker.class_aware=False``, which one tracker per class
      cannot honour.
  """
  from mot_jax.config import load_config
  cfg = load_config(config_name, overrides)
  if (cfg.geometry == "box3d") != three_d:
    want = "a 3D config (kalman3d, bev_lstm)" if three_d else "a 2D config (kalman, lstm)"
    raise InputError(f"--config {config_name}: expected {want} for this command")
  if three_d:
    return cfg
  out = load_config(config_name, ["tracker.class_aware=True"] + list(overrides))
  have = {c.lower() for c in CLASSES_2D}
  for cls, over in out.per_class:
    if cls not in have:
      keys = ", ".join(f"per_class.{cls}.{o.partition('=')[0]}" for o in over)
      raise ConfigError(f"{keys}: 2D KITTI tracking runs the RRC detections' classes "
                        f"({', '.join(sorted(have))}), and RRC has no {cls} detections")
  if out.per_class and not out.tracker.class_aware:
    raise ConfigError("tracker.class_aware=False: with per_class settings, 2D KITTI tracking "
                      "runs one tracker per class, so classes never share tracks; drop one "
                      "of the two")
  return out


def kitti_tracker(cfg, three_d: bool):
  """One tracker per class with its per_class settings (AB3DMOT's way): always in 3D; in 2D
  when the config has per_class settings. Otherwise (2D) one class-aware tracker: the tracks
  are those of per-class trackers with the same settings, up to the track ids (on the 19
  training sequences, and tests/test_per_class2d.py); with ``cmc.method=detections`` a
  per-class tracker estimates the camera's motion from its own class's detections only."""
  from mot_jax.config import build_tracker
  if three_d:
    return build_class_trackers(cfg, CLASSES_3D)
  return build_class_trackers(cfg, CLASSES_2D) if cfg.per_class else build_tracker(cfg)


def check_inputs(root, names, three_d: bool) -> None:
  """Every sequence's calibration, images and detection files, before any work."""
  for s in names:
    load_sequence(root, s)
    for c in (CLASSES_3D if three_d else CLASSES_2D):
      _detection_file(root, "pointrcnn" if three_d else "rrc", c, s)


def input_files(root, name: str, three_d: bool) -> list[Path]:
  """The files a sequence's tracking reads (for a cache key): calibration, image folder (its
  size), labels (the length) and the detector's files."""
  root = Path(root)
  t = root / "tracking" / "training"
  det = "pointrcnn" if three_d else "rrc"
  return ([t / "calib" / f"{name}.txt", t / "label_02" / f"{name}.txt",
           t / "image_02" / name]
          + [root / "detections" / det / "training" / c / f"{name}.txt"
             for c in (CLASSES_3D if three_d else CLASSES_2D)])


def track_command(root, seqs, out_dir, config_name: str, overrides=(), *, three_d: bool,
                  pin: bool = True) -> list[TrackStats]:
  """``mot-jax track --kitti-root`` (2D on RRC) / ``mot-jax track3d`` (3D on PointRCNN).

  Everything is checked before the first sequence is tracked (config, sequences, detection
  files, output folder); each result file is written atomically.
  """
  from mot_jax.cpu_affinity import single_core
  from mot_jax.runner import check_output_folder, format_speed
  root = check_root(root)
  names = parse_seqs(root, seqs)
  if len(set(names)) != len(names):
    raise InputError(f"--seqs: a sequence is given twice in {names}")
  cfg = kitti_config(config_name, overrides, three_d=three_d)
  check_inputs(root, names, three_d)
  if not three_d and cfg.cmc.method == "frames":
    raise ConfigError(f"--config {config_name}: cmc.method='frames' reads every frame, and KITTI "
                      f"tracking here reads detections only (most sequences come without "
                      f"frames); use cmc.method=detections")
  out = check_output_folder(out_dir)
  tracker = kitti_tracker(cfg, three_d)
  if any(t.needs_images for t in (tracker.values() if isinstance(tracker, Mapping)
                                  else [tracker])):
    raise InputError(f"--config {config_name}: its appearance cost reads the frames' pixels, "
                     f"and KITTI tracking here reads detections only (most sequences come "
                     f"without frames); use a config without appearance (kalman, lstm)")
  out.mkdir(parents=True, exist_ok=True)
  with single_core(enable=pin):
    stats = [track_sequence(tracker, root, s, out, three_d) for s in names]
  print(format_speed(stats))
  return stats


def eval_command(root, seqs, results_dir, json_path=None, *, three_d: bool,
                 allow_missing: bool = False):
  """``mot-jax eval --kitti-root`` (KITTI 2D, TrackEval's rules) / ``mot-jax eval3d``
  (AB3DMOT's 3D evaluation); prints the table with the evaluator's name."""
  import json
  from mot_jax.runner import check_output_file, to_jsonable
  root = check_root(root)
  names = parse_seqs(root, seqs)
  results = Path(results_dir)
  if not results.is_dir():
    raise InputError(f"{results}: no such results folder")
  missing = [s for s in names if not (results / f"{s}.txt").is_file()]
  if missing and not allow_missing:
    raise InputError(f"{results}: no result file for sequence(s) {', '.join(missing)} "
                     f"(--allow-missing scores them as empty)")
  if json_path:
    check_output_file(json_path)
  if three_d:
    from mot_jax.eval import kitti3d as ev
    res = ev.evaluate_kitti_3d(root, names, results)
    table, data = ev.format_kitti3d_table(res), {"classes": res}
  else:
    from mot_jax.eval import kitti as ev
    per_seq, combined = ev.evaluate_kitti_2d(root, names, results)
    table = ev.format_kitti_table(per_seq, combined)
    data = {"sequences": per_seq, "combined": combined}
  print(f"Evaluator: {ev.EVALUATOR_NAME}\n")
  print(table)
  if json_path:
    data["evaluator"] = ev.EVALUATOR_NAME
    write_atomic(json_path, json.dumps(to_jsonable(data), indent=1, default=str))
  return data
