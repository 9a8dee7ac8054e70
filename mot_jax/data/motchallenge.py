"""MOTChallenge sequences: seqinfo.ini, gt/gt.txt, det/det.txt, frames, and result files.

Boxes are kept as the files write them: top-left x, y, width, height in pixels. Frames count
from 1. gt comes in two forms, told apart by the column count:

* MOT16/17 (9 columns): frame, id, x, y, w, h, conf (0 = ignore, 1 = evaluate), class, visibility.
* MOT15 (10 columns): frame, id, x, y, w, h, flag (1 = evaluate, 0 = ignore), wx, wy, wz.
  There is no class column, so every row is read as class 1 (pedestrian), visibility 1.

How the distractor classes are treated is the evaluator's business (`mot_jax.eval.metrics`); the
reader keeps every row.
"""

from __future__ import annotations

import configparser
import dataclasses
import functools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mot_jax.data.table import (check_integer, check_positive, check_range, read_numeric_table)
from mot_jax.errors import DataFormatError

VIDEO_EXTS = (".mp4", ".avi", ".mkv", ".mov")


@dataclasses.dataclass(frozen=True)
class SeqInfo:
  """The [Sequence] section of seqinfo.ini."""
  name: str
  frame_rate: float
  seq_length: int
  im_width: int
  im_height: int
  im_ext: str = ".jpg"
  im_dir: str = "img1"


@dataclasses.dataclass(frozen=True)
class GroundTruth:
  """All gt rows of one sequence (N rows), in file order."""
  frame: np.ndarray  # [N] int64, from 1
  ids: np.ndarray  # [N] int64
  boxes: np.ndarray  # [N, 4] float64 x, y, w, h (top-left, pixels)
  conf: np.ndarray  # [N] float64: 1 = evaluate, 0 = ignore (MOT15 flag)
  cls: np.ndarray  # [N] int64 MOT16/17 class (1 = pedestrian); 1 for MOT15
  vis: np.ndarray  # [N] float64 visibility in [0, 1]; 1 for MOT15
  path: str = ""


@dataclasses.dataclass(frozen=True)
class Detections:
  """All detections of one sequence, sorted by frame (stable)."""
  frame: np.ndarray  # [N] int64
  boxes: np.ndarray  # [N, 4] float64 x, y, w, h
  scores: np.ndarray  # [N] float64
  path: str = ""

  def split_by_frame(self, num_frames: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Returns, for frames 1..num_frames, (boxes [n, 4], scores [n]) of that frame."""
    bounds = np.searchsorted(self.frame, np.arange(1, num_frames + 2))
    return [(self.boxes[bounds[k]:bounds[k + 1]], self.scores[bounds[k]:bounds[k + 1]])
            for k in range(num_frames)]


@dataclasses.dataclass(frozen=True)
class TrackRows:
  """Tracker output rows (MOTChallenge result format), sorted by frame then id."""
  frame: np.ndarray  # [N] int64
  ids: np.ndarray  # [N] int64
  boxes: np.ndarray  # [N, 4] float64 x, y, w, h
  scores: np.ndarray  # [N] float64
  path: str = ""


def read_seqinfo(path: str | os.PathLike) -> SeqInfo:
  """Reads seqinfo.ini (``path`` may be the file or the sequence folder)."""
  path = Path(path)
  if path.is_dir():
    path = path / "seqinfo.ini"
  if not path.is_file():
    raise DataFormatError(path, None, "file not found (a MOTChallenge seqinfo.ini)"
                          + _parent_hint(path.parent))
  parser = configparser.ConfigParser()
  try:
    parser.read_string(path.read_text(), source=os.fspath(path))
  except configparser.MissingSectionHeaderError as e:
    raise DataFormatError(path, e.lineno, "expected the section header [Sequence] before "
                          "the first key") from None
  except configparser.Error as e:
    # Its message quotes the parser's internals over several lines: keep the first one.
    first = str(getattr(e, "message", e)).splitlines()[0]
    raise DataFormatError(path, getattr(e, "lineno", None),
                          f"expected an ini file ({first})") from None
  except UnicodeDecodeError:
    raise DataFormatError(path, None, "expected a text file") from None
  if not parser.has_section("Sequence"):
    raise DataFormatError(path, None, "expected a [Sequence] section")
  sec = parser["Sequence"]

  def get(key, conv, default=None):
    if key not in sec:
      if default is not None:
        return default
      raise DataFormatError(path, _ini_line(path, "Sequence"), f"expected key {key!r}")
    try:
      value = conv(sec[key])
    except ValueError:
      raise DataFormatError(path, _ini_line(path, key), f"expected {conv.__name__} {key}, "
                            f"got {sec[key]!r}") from None
    if conv is not str and not value > 0:
      raise DataFormatError(path, _ini_line(path, key), f"expected a positive {key}, "
                            f"got {sec[key]!r}")
    return value

  return SeqInfo(name=get("name", str, path.parent.name), frame_rate=get("frameRate", float),
                 seq_length=get("seqLength", int), im_width=get("imWidth", int),
                 im_height=get("imHeight", int), im_ext=get("imExt", str, ".jpg"),
                 im_dir=get("imDir", str, "img1"))


def _parent_hint(folder: Path) -> str:
  """A hint when ``folder`` is not a sequence but holds sequences (``MOT15/train``)."""
  try:
    subs = sorted(p.name for p in folder.iterdir() if (p / "seqinfo.ini").is_file())
  except OSError:
    return ""
  if not subs:
    return ""
  shown = ", ".join(subs[:3]) + (", ..." if len(subs) > 3 else "")
  return (f"; {folder} holds {len(subs)} sequence folders ({shown}): pass them, e.g. "
          f"{folder / '*'}")


def _ini_line(path: Path, key: str) -> int | None:
  for i, line in enumerate(path.read_text().splitlines()):
    if line.strip().lower().startswith(key.lower()) or line.strip() == f"[{key}]":
      return i + 1
  return None


def _check_frames(path, frame_col, lines, seq_length):
  frame = check_integer(path, frame_col, lines, "frame number")
  check_range(path, frame, lines, "frame number", 1, seq_length)
  return frame


def _check_boxes(path, vals, lines):
  check_positive(path, vals[:, 4], lines, "box width")
  check_positive(path, vals[:, 5], lines, "box height")


def read_gt(path: str | os.PathLike, seq_length: int | None = None) -> GroundTruth:
  """Reads gt/gt.txt in MOT15 (10 columns) or MOT16/17 (9 columns) form.

  Args:
    path: the gt file.
    seq_length: when given, frame numbers must lie in 1..seq_length.
  """
  what = "frame,id,x,y,w,h,conf,class,visibility or MOT15 frame,id,x,y,w,h,flag,wx,wy,wz"
  vals, lines = read_numeric_table(path, (9, 10), what=what)
  frame = _check_frames(path, vals[:, 0], lines, seq_length)
  ids = check_integer(path, vals[:, 1], lines, "track id")
  _check_boxes(path, vals, lines)
  n = len(vals)
  if vals.shape[1] == 9:
    cls = check_integer(path, vals[:, 7], lines, "class")
    vis = vals[:, 8]
    check_range(path, vis, lines, "visibility", 0.0, 1.0)
    conf = vals[:, 6]
  else:
    cls, vis, conf = np.ones(n, np.int64), np.ones(n), vals[:, 6]
  return GroundTruth(frame=frame, ids=ids, boxes=vals[:, 2:6].copy(), conf=conf.copy(), cls=cls,
                     vis=np.asarray(vis, np.float64).copy(), path=os.fspath(path))


def read_det(path: str | os.PathLike, seq_length: int | None = None) -> Detections:
  """Reads det/det.txt (7 or 10 columns, rows in any order); returns rows sorted by frame."""
  vals, lines = read_numeric_table(path, (7, 10), what="frame,-1,x,y,w,h,score[,-1,-1,-1]")
  frame = _check_frames(path, vals[:, 0], lines, seq_length)
  _check_boxes(path, vals, lines)
  order = np.argsort(frame, kind="stable")
  return Detections(frame=frame[order], boxes=vals[order, 2:6].copy(),
                    scores=vals[order, 6].copy(), path=os.fspath(path))


def read_results(path: str | os.PathLike, seq_length: int | None = None) -> TrackRows:
  """Reads a tracker result file (frame,id,x,y,w,h[,conf,x,y,z]); sorted by frame then id."""
  vals, lines = read_numeric_table(path, (6, 7, 8, 9, 10), what="frame,id,x,y,w,h,conf,-1,-1,-1")
  frame = _check_frames(path, vals[:, 0], lines, seq_length)
  ids = check_integer(path, vals[:, 1], lines, "track id")
  _check_boxes(path, vals, lines)
  scores = vals[:, 6] if vals.shape[1] > 6 else np.ones(len(vals))
  order = np.lexsort((lines, ids, frame))
  dup = np.flatnonzero((np.diff(frame[order]) == 0) & (np.diff(ids[order]) == 0))
  if dup.size:
    first, again = order[dup[0]], order[dup[0] + 1]
    raise DataFormatError(path, int(lines[again]), f"expected each track id once per frame, "
                          f"got id {ids[again]} in frame {frame[again]} again (first on line "
                          f"{lines[first]})")
  return TrackRows(frame=frame[order], ids=ids[order], boxes=vals[order, 2:6].copy(),
                   scores=scores[order].copy(), path=os.fspath(path))


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
  """Writes text or bytes to path through a temporary file in the same folder and a rename,
  so a reader never sees half a file and an interrupted write leaves the old one intact."""
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
  try:
    with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w") as f:
      f.write(data)
    os.chmod(tmp, file_mode())  # mkstemp makes it 0600; a new file gets 0666 less the umask
    os.replace(tmp, path)
  except BaseException:
    if os.path.exists(tmp):
      os.unlink(tmp)
    raise


def file_mode() -> int:
  """The mode a newly created file gets (0666 less the process umask)."""
  umask = None
  try:  # Linux >= 4.7 reports it without changing it
    for line in Path("/proc/self/status").read_text().splitlines():
      if line.startswith("Umask:"):
        umask = int(line.split()[1], 8)
  except (OSError, ValueError):
    pass
  if umask is None:
    umask = os.umask(0o022)
    os.umask(umask)
  return 0o666 & ~umask


def format_results(frame, ids, boxes, scores=None) -> str:
  """Formats rows in MOTChallenge result format: frame,id,x,y,w,h,conf,-1,-1,-1."""
  frame = np.asarray(frame, np.int64)
  ids = np.asarray(ids, np.int64)
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  scores = np.ones(len(frame)) if scores is None else np.asarray(scores, np.float64)
  return "".join(f"{f},{i},{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.4g},-1,-1,-1\n"
                 for f, i, b, s in zip(frame.tolist(), ids.tolist(), boxes.tolist(),
                                       scores.tolist()))


def write_results(path: str | os.PathLike, frame, ids, boxes, scores=None) -> None:
  """Writes a MOTChallenge result file atomically (temporary file, then rename)."""
  write_atomic(path, format_results(frame, ids, boxes, scores))


@dataclasses.dataclass(frozen=True)
class Sequence:
  """One MOTChallenge sequence folder."""
  root: Path
  info: SeqInfo
  det: Detections | None
  gt: GroundTruth | None

  @property
  def name(self) -> str:
    return self.info.name

  def frames(self) -> FrameSource:
    return FrameSource(self.root, self.info)

  def iter_frames(self, images: bool = False):
    """Streams frames 1..seq_length as (boxes [n, 4] x, y, w, h, scores [n], classes None,
    image) tuples (the fields of ``mot_jax.tracking.types.Frame``), one at a time.

    ``image`` is None, or (``images=True``) a zero-argument callable that decodes the frame
    through :class:`FrameSource` when called, so a tracker that needs no pixels decodes none.
    """
    bounds = np.searchsorted(self.det.frame, np.arange(1, self.info.seq_length + 2))
    source = self.frames() if images else None
    try:
      for k in range(self.info.seq_length):
        lo, hi = bounds[k], bounds[k + 1]
        image = functools.partial(source.read, k + 1) if source is not None else None
        yield self.det.boxes[lo:hi], self.det.scores[lo:hi], None, image
    finally:
      if source is not None:
        source.close()


def load_sequence(seq_dir: str | os.PathLike, *, need_det: bool = True,
                  need_gt: bool = False) -> Sequence:
  """Loads seqinfo.ini and, where present (or required), det/det.txt and gt/gt.txt."""
  root = Path(seq_dir)
  if not root.is_dir():
    raise DataFormatError(root, None, "expected a MOTChallenge sequence folder"
                          + (", got a file" if root.exists() else " (no such folder)"))
  info = read_seqinfo(root)
  det_path, gt_path = root / "det" / "det.txt", root / "gt" / "gt.txt"
  det = read_det(det_path, info.seq_length) if (need_det or det_path.exists()) else None
  gt = read_gt(gt_path, info.seq_length) if (need_gt or gt_path.exists()) else None
  return Sequence(root=root, info=info, det=det, gt=gt)


class FrameSource:
  """Frames of a sequence, from ``img1/`` or from a single video file in the folder.

  Video frame i (counting from 1) is gt frame i. Reading is sequential-friendly: asking for
  frames in increasing order decodes the video once.
  """

  def __init__(self, root: str | os.PathLike, info: SeqInfo):
    self.root = Path(root)
    self.info = info
    self.image_dir = self.root / info.im_dir
    videos = sorted(p for p in self.root.iterdir() if p.suffix.lower() in VIDEO_EXTS)
    has_images = self.image_dir.is_dir() and any(self.image_dir.iterdir())
    self.video = videos[0] if (videos and not has_images) else None
    self._cap = None
    self._next = 1

  def has_frame(self, k: int) -> bool:
    if self.video is not None:
      return 1 <= k <= self.info.seq_length
    return self._image_path(k).is_file()

  def _image_path(self, k: int) -> Path:
    return self.image_dir / f"{k:06d}{self.info.im_ext}"

  def read(self, k: int) -> np.ndarray:
    """Returns frame k (from 1) as a BGR uint8 array [H, W, 3]."""
    import cv2
    if self.video is None:
      path = self._image_path(k)
      img = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
      if img is None:
        raise DataFormatError(path, None, f"expected a readable image for frame {k}")
      return img
    if not 1 <= k <= self.info.seq_length:
      raise DataFormatError(self.video, None, f"expected a frame number in "
                            f"1..{self.info.seq_length} (seqLength), got frame {k}")
    if self._cap is None or k < self._next:
      self._open()
      if k > 1:
        # Seeking lands on the wanted frame in the codecs and containers tried here, but not in
        # every one: check where it landed, and decode from the start when it is not there.
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, k - 1)
        if int(round(self._cap.get(cv2.CAP_PROP_POS_FRAMES))) == k - 1:
          self._next = k
        else:
          self._open()
    while self._next < k:
      if not self._cap.grab():
        raise DataFormatError(self.video, None, f"expected {self.info.seq_length} frames "
                              f"(seqLength), the video ended at frame {self._next - 1}")
      self._next += 1
    ok, img = self._cap.read()
    if not ok:
      raise DataFormatError(self.video, None, f"expected {self.info.seq_length} frames "
                            f"(seqLength), the video ended at frame {k - 1}")
    self._next = k + 1
    return img

  def _open(self):
    """(Re)opens the video at frame 1 and checks that it holds seqLength frames."""
    import cv2
    if self._cap is not None:
      self._cap.release()
    self._cap = cv2.VideoCapture(str(self.video))
    if not self._cap.isOpened():
      raise DataFormatError(self.video, None, "expected a readable video file")
    self._next = 1
    count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
    # The container's count (0 when it does not say): fewer than seqLength frames is an error
    # before any is drawn; a count that is merely wrong is caught when the video ends early.
    if 0 < count < self.info.seq_length:
      raise DataFormatError(self.video, None, f"expected {self.info.seq_length} frames "
                            f"(seqLength in seqinfo.ini), the video has {count}")

  def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
    for k in range(1, self.info.seq_length + 1):
      if self.has_frame(k):
        yield k, self.read(k)

  def close(self):
    if self._cap is not None:
      self._cap.release()
      self._cap = None
