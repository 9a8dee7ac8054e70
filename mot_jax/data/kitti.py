"""KITTI tracking: label_02, calib, seqmaps, PointRCNN 3D and RRC 2D detections.

Frames count from 0 in every KITTI file. 2D boxes are (x1, y1, x2, y2) pixels; 3D boxes are in
camera coordinates: location (x, y, z) of the bottom centre, dimensions (h, w, l), rotation_y.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from mot_jax.data.table import (check_integer, check_positive, check_range, read_lines,
                                read_numeric_table, split_fields)
from mot_jax.errors import DataFormatError

# "Person" occurs in the tracking labels (sequence 0013) besides the object-benchmark types.
KITTI_TYPES = ("Car", "Van", "Truck", "Pedestrian", "Person", "Person_sitting", "Cyclist", "Tram",
               "Misc", "DontCare")
POINTRCNN_TYPES = {1: "Pedestrian", 2: "Car", 3: "Cyclist"}


@dataclasses.dataclass(frozen=True)
class KittiLabels:
  """All rows of one label_02 file (N rows, file order)."""
  frame: np.ndarray  # [N] int64, from 0
  ids: np.ndarray  # [N] int64 (-1 for DontCare)
  type: np.ndarray  # [N] str
  truncated: np.ndarray  # [N] float64 (0..1; 0/1/2 levels in tracking labels)
  occluded: np.ndarray  # [N] int64 0..3
  alpha: np.ndarray  # [N] float64
  box2d: np.ndarray  # [N, 4] float64 x1, y1, x2, y2
  dims: np.ndarray  # [N, 3] float64 h, w, l (metres)
  loc: np.ndarray  # [N, 3] float64 x, y, z camera coordinates (metres)
  rot_y: np.ndarray  # [N] float64
  path: str = ""

  def select(self, mask: np.ndarray) -> KittiLabels:
    return dataclasses.replace(self, **{f.name: getattr(self, f.name)[mask]
                                        for f in dataclasses.fields(self) if f.name != "path"})


def read_labels(path: str | os.PathLike, num_frames: int | None = None) -> KittiLabels:
  """Reads a KITTI tracking label_02 file (17 space-separated columns)."""
  lines = read_lines(path)
  n = len(lines)
  types = np.empty(n, object)
  nums = np.zeros((n, 16), np.float64)
  linenos = np.zeros(n, np.int64)
  what = "frame track_id type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y"
  for r, (lineno, line) in enumerate(lines):
    fields = split_fields(line, None)
    if len(fields) not in (17, 18):  # 18 = with score (tracker results)
      raise DataFormatError(path, lineno, f"expected 17 columns ({what}), got {len(fields)}")
    if fields[2] not in KITTI_TYPES:
      raise DataFormatError(path, lineno, f"expected a KITTI type {KITTI_TYPES}, got "
                            f"{fields[2]!r}")
    types[r] = fields[2]
    try:
      vals = [float(f) for f in fields[:2] + fields[3:17]]
    except ValueError:
      raise DataFormatError(path, lineno, f"expected numeric fields ({what})") from None
    if not np.all(np.isfinite(vals)):
      raise DataFormatError(path, lineno, "expected finite numbers, got NaN or inf")
    nums[r] = vals
    linenos[r] = lineno
  frame = check_integer(path, nums[:, 0], linenos, "frame number")
  check_range(path, frame, linenos, "frame number", 0, None if num_frames is None
              else num_frames - 1)
  ids = check_integer(path, nums[:, 1], linenos, "track id")
  box2d = nums[:, 5:9].copy()
  care = types != "DontCare"
  check_positive(path, (box2d[:, 2] - box2d[:, 0])[care], linenos[care], "box width (x2 - x1)")
  check_positive(path, (box2d[:, 3] - box2d[:, 1])[care], linenos[care], "box height (y2 - y1)")
  return KittiLabels(frame=frame, ids=ids, type=types.astype(str), truncated=nums[:, 2].copy(),
                     occluded=nums[:, 3].astype(np.int64), alpha=nums[:, 4].copy(), box2d=box2d,
                     dims=nums[:, 9:12].copy(), loc=nums[:, 12:15].copy(),
                     rot_y=nums[:, 15].copy(), path=os.fspath(path))


@dataclasses.dataclass(frozen=True)
class KittiCalib:
  """Camera calibration of one KITTI tracking sequence."""
  P: np.ndarray  # [4, 3, 4] projection matrices P0..P3
  R_rect: np.ndarray  # [3, 3]
  Tr_velo_cam: np.ndarray  # [3, 4]
  Tr_imu_velo: np.ndarray  # [3, 4]


# The tracking benchmark's files spell the keys R_rect / Tr_velo_cam; AB3DMOT's copies use the
# object benchmark's names. Both are accepted.
_CALIB_ALIASES = {"R0_rect": "R_rect", "Tr_velo_to_cam": "Tr_velo_cam",
                  "Tr_imu_to_velo": "Tr_imu_velo"}


def read_calib(path: str | os.PathLike) -> KittiCalib:
  """Reads a KITTI tracking calib file (lines ``P0: 12 numbers`` ... ``Tr_imu_velo: 12``)."""
  want = {"P0": 12, "P1": 12, "P2": 12, "P3": 12, "R_rect": 9, "Tr_velo_cam": 12,
          "Tr_imu_velo": 12}
  got = {}
  for lineno, line in read_lines(path):
    fields = split_fields(line, None)
    key = _CALIB_ALIASES.get(fields[0].rstrip(":"), fields[0].rstrip(":"))
    if key not in want:
      raise DataFormatError(path, lineno, f"expected one of {sorted(want)}, got {key!r}")
    try:
      vals = np.asarray([float(v) for v in fields[1:]])
    except ValueError:
      raise DataFormatError(path, lineno, f"expected {want[key]} numbers after {key}") from None
    if len(vals) != want[key] or not np.all(np.isfinite(vals)):
      raise DataFormatError(path, lineno, f"expected {want[key]} finite numbers after {key}, "
                            f"got {len(vals)}")
    got[key] = vals
  missing = sorted(set(want) - set(got))
  if missing:
    raise DataFormatError(path, None, f"expected keys {missing}")
  return KittiCalib(P=np.stack([got[f"P{i}"].reshape(3, 4) for i in range(4)]),
                    R_rect=got["R_rect"].reshape(3, 3), Tr_velo_cam=got["Tr_velo_cam"].reshape(3, 4),
                    Tr_imu_velo=got["Tr_imu_velo"].reshape(3, 4))


def read_seqmap(path: str | os.PathLike) -> list[str]:
  """Reads an AB3DMOT/KITTI seqmap (``0001 empty 000000 000447``); returns sequence names."""
  names = []
  for lineno, line in read_lines(path):
    fields = split_fields(line, None)
    if not fields[0].isdigit():
      raise DataFormatError(path, lineno, f"expected a sequence number first, got {fields[0]!r}")
    names.append(fields[0].zfill(4))
  return names


@dataclasses.dataclass(frozen=True)
class Detections3D:
  """PointRCNN 3D detections of one sequence, sorted by frame."""
  frame: np.ndarray  # [N] int64 from 0
  type: np.ndarray  # [N] str
  box2d: np.ndarray  # [N, 4] x1, y1, x2, y2
  score: np.ndarray  # [N] float64 (unnormalised logit-like)
  dims: np.ndarray  # [N, 3] h, w, l
  loc: np.ndarray  # [N, 3] x, y, z
  rot_y: np.ndarray  # [N]
  alpha: np.ndarray  # [N]
  path: str = ""


def read_pointrcnn(path: str | os.PathLike, num_frames: int | None = None) -> Detections3D:
  """Reads a PointRCNN detection file (15 comma-separated columns)."""
  what = "frame,type,x1,y1,x2,y2,score,h,w,l,x,y,z,rot_y,alpha"
  vals, lines = read_numeric_table(path, (15,), what=what)
  frame = check_integer(path, vals[:, 0], lines, "frame number")
  check_range(path, frame, lines, "frame number", 0, None if num_frames is None
              else num_frames - 1)
  cls = check_integer(path, vals[:, 1], lines, "type")
  bad = np.nonzero(~np.isin(cls, list(POINTRCNN_TYPES)))[0]
  if bad.size:
    raise DataFormatError(path, int(lines[bad[0]]), f"expected type 1 (Ped), 2 (Car) or 3 (Cyc), "
                          f"got {cls[bad[0]]}")
  check_positive(path, vals[:, 7], lines, "3D height")
  check_positive(path, vals[:, 8], lines, "3D width")
  check_positive(path, vals[:, 9], lines, "3D length")
  order = np.argsort(frame, kind="stable")
  v = vals[order]
  return Detections3D(frame=frame[order], type=np.array([POINTRCNN_TYPES[c] for c in cls[order]],
                                                        dtype=str).reshape(-1),
                      box2d=v[:, 2:6], score=v[:, 6], dims=v[:, 7:10], loc=v[:, 10:13],
                      rot_y=v[:, 13], alpha=v[:, 14], path=os.fspath(path))


@dataclasses.dataclass(frozen=True)
class Detections2D:
  """RRC 2D detections of one sequence, sorted by frame."""
  frame: np.ndarray  # [N] int64 from 0
  box2d: np.ndarray  # [N, 4] x1, y1, x2, y2
  score: np.ndarray  # [N]
  path: str = ""


def read_rrc(path: str | os.PathLike, num_frames: int | None = None) -> Detections2D:
  """Reads an RRC 2D detection file (frame,x1,y1,x2,y2,score)."""
  vals, lines = read_numeric_table(path, (6,), what="frame,x1,y1,x2,y2,score")
  frame = check_integer(path, vals[:, 0], lines, "frame number")
  check_range(path, frame, lines, "frame number", 0, None if num_frames is None
              else num_frames - 1)
  check_positive(path, vals[:, 3] - vals[:, 1], lines, "box width (x2 - x1)")
  check_positive(path, vals[:, 4] - vals[:, 2], lines, "box height (y2 - y1)")
  order = np.argsort(frame, kind="stable")
  return Detections2D(frame=frame[order], box2d=vals[order, 1:5], score=vals[order, 5],
                      path=os.fspath(path))


def image_size(seq_root: str | os.PathLike, default=(1242.0, 375.0)) -> tuple[float, float]:
  """Returns (W, H) of a sequence's first PNG if present, else KITTI's usual size."""
  import cv2
  pngs = sorted(Path(seq_root).glob("*.png")) if Path(seq_root).is_dir() else []
  if pngs:
    img = cv2.imread(str(pngs[0]))
    if img is not None:
      return float(img.shape[1]), float(img.shape[0])
  return default


RESULT_COLUMNS = "frame id type truncated occluded alpha x1 y1 x2 y2 h w l x y z ry score"


def format_results(frame, ids, types, box2d, dims=None, loc=None, rot_y=None,
                   scores=None) -> str:
  """KITTI tracking result rows (18 columns, frames from 0), sorted by frame then id.

  Args:
    frame: [N] int frames counted from 0; ids: [N] int track ids; types: [N] str KITTI types.
    box2d: [N, 4] x1, y1, x2, y2 pixels (the image-plane box the 2D evaluation scores).
    dims, loc, rot_y: [N, 3] h, w, l, [N, 3] x, y, z (bottom centre), [N] rotation_y of a 3D
      box, or None for 2D-only results (KITTI's placeholders -1, -1000, -10 are written).
    scores: [N] confidences (the 3D evaluation sweeps thresholds over them), default 1.
  """
  n = len(frame)
  dims = np.full((n, 3), -1.0) if dims is None else np.asarray(dims, np.float64)
  loc = np.full((n, 3), -1000.0) if loc is None else np.asarray(loc, np.float64)
  rot_y = np.full(n, -10.0) if rot_y is None else np.asarray(rot_y, np.float64)
  scores = np.ones(n) if scores is None else np.asarray(scores, np.float64)
  order = np.lexsort((np.asarray(ids), np.asarray(frame)))
  lines = []
  for i in order:
    b, d, p = box2d[i], dims[i], loc[i]
    lines.append(f"{int(frame[i])} {int(ids[i])} {types[i]} -1 -1 -10 "
                 f"{b[0]:.2f} {b[1]:.2f} {b[2]:.2f} {b[3]:.2f} {d[0]:.4f} {d[1]:.4f} {d[2]:.4f} "
                 f"{p[0]:.4f} {p[1]:.4f} {p[2]:.4f} {rot_y[i]:.4f} {scores[i]:.6f}")
  return "".join(line + "\n" for line in lines)
