"""Drawing tracks on a sequence's frames: an .mp4 video or a contact sheet (.jpg/.png).

Example::

  from mot_jax.visualize import render_tracks
  render_tracks("out/synthetic/synthetic-00", rows, "out/tracks.jpg")   # 12-frame sheet
  render_tracks("out/synthetic/synthetic-00", rows, "out/tracks.mp4")   # whole video
"""

from __future__ import annotations

import colorsys
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from mot_jax.data.motchallenge import FrameSource, read_seqinfo, write_atomic
from mot_jax.errors import DataFormatError

_SHEET_EXTS = (".jpg", ".jpeg", ".png")


def id_colour(track_id: int) -> tuple[int, int, int]:
  """A bright BGR colour fixed by the id (golden-ratio hue steps keep neighbouring ids apart)."""
  hue = (abs(int(track_id)) * 0.618033988749895) % 1.0
  r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 1.0)
  return int(b * 255), int(g * 255), int(r * 255)


def draw_tracks(image: np.ndarray, rows: np.ndarray, thickness: int = 2) -> np.ndarray:
  """Draws boxes and ids on a copy of an image.

  Args:
    image: BGR uint8 [H, W, 3].
    rows: [N, >=6] rows frame,id,x,y,w,h (only id and box are used).
    thickness: box line width in pixels.

  Returns:
    The annotated copy.
  """
  out = image.copy()
  rows = np.asarray(rows, np.float64)
  if rows.size == 0:
    return out
  scale = max(0.4, image.shape[0] / 900.0)
  for row in rows.reshape(-1, rows.shape[-1]):
    tid = int(round(row[1]))
    x0, y0 = int(round(row[2])), int(round(row[3]))
    x1, y1 = int(round(row[2] + row[4])), int(round(row[3] + row[5]))
    c = id_colour(tid)
    cv2.rectangle(out, (x0, y0), (x1, y1), c, thickness)
    label = str(tid)
    (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    ty = max(y0, th + base)  # keep the label inside the image at the top border
    cv2.rectangle(out, (x0, ty - th - base), (x0 + tw + 2, ty), c, -1)
    cv2.putText(out, label, (x0 + 1, ty - base), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1,
                cv2.LINE_AA)
  return out


def render_tracks(seq_dir: str | os.PathLike, tracks: np.ndarray, out_path: str | os.PathLike,
                  max_frames: int | None = None, every: int = 1, *, sheet_tiles: int = 12,
                  sheet_width: int = 1600) -> Path:
  """Draws tracks on a sequence and writes a video or a contact sheet.

  Frames come from the sequence's ``img1/`` or its video file (``FrameSource``). The candidate
  frames are 1..seqLength, thinned to every ``every``-th and cut to the first ``max_frames``;
  missing images are skipped.

  Args:
    seq_dir: a MOTChallenge sequence folder.
    tracks: [N, >=6] float rows frame,id,x,y,w,h (frame from 1); extra columns are ignored, so
      a MOT result file's 10 columns work as they are.
    out_path: ``.mp4`` for a video (cv2 'mp4v'), ``.jpg``/``.png`` for a contact sheet of
      ``sheet_tiles`` evenly spaced frames scaled to fit ``sheet_width`` pixels.
    max_frames: keep at most this many candidate frames (None: all).
    every: take every ``every``-th frame.
    sheet_tiles: number of frames on a contact sheet.
    sheet_width: contact sheet width in pixels (at most).

  Returns:
    ``out_path`` as a Path (written atomically: a temporary file, then a rename).

  Raises:
    FileNotFoundError: none of the selected frames exists.
    ValueError: bad ``tracks`` shape, ``every`` < 1 or an unknown output extension.
  """
  seq_dir, out_path = Path(seq_dir), Path(out_path)
  tracks = np.asarray(tracks, np.float64)
  if tracks.size == 0:
    tracks = np.zeros((0, 6))
  if tracks.ndim != 2 or tracks.shape[1] < 6:
    raise ValueError(f"tracks: expected rows frame,id,x,y,w,h ([N, >=6]), got {tracks.shape}")
  if every < 1:
    raise ValueError(f"every: expected >= 1, got {every}")
  ext = out_path.suffix.lower()
  if ext not in _SHEET_EXTS + (".mp4",):
    raise ValueError(f"out_path: expected .mp4, .jpg or .png, got {out_path.name!r}")

  info = read_seqinfo(seq_dir)
  source = FrameSource(seq_dir, info)  # img1/ or the sequence's video file
  rate = info.frame_rate
  frames = list(range(1, info.seq_length + 1))[::every]
  if max_frames is not None:
    frames = frames[:max_frames]
  frames = [k for k in frames if source.has_frame(k)]
  if not frames:
    raise FileNotFoundError(f"no frames found in {source.image_dir} or a video in {seq_dir}")

  track_frame = np.round(tracks[:, 0]).astype(np.int64)
  order = np.argsort(track_frame, kind="stable")
  tracks, track_frame = tracks[order], track_frame[order]

  def annotated(k: int) -> np.ndarray | None:
    try:
      img = source.read(k)
    except DataFormatError:
      return None  # unreadable counts as missing
    a, b = np.searchsorted(track_frame, [k, k + 1])
    return draw_tracks(img, tracks[a:b])

  out_path.parent.mkdir(parents=True, exist_ok=True)
  if ext == ".mp4":
    _write_video(out_path, (annotated(k) for k in frames), rate / every)
  else:
    _write_sheet(out_path, frames, annotated, sheet_tiles, sheet_width)
  return out_path


def _write_video(out_path: Path, images, fps: float) -> None:
  fd, tmp = tempfile.mkstemp(prefix=f".{out_path.stem}.", suffix=out_path.suffix,
                             dir=out_path.parent)
  os.close(fd)
  writer, size, n = None, None, 0
  try:
    for img in images:
      if img is None:
        continue
      if writer is None:
        size = (img.shape[1], img.shape[0])
        writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), max(fps, 1.0), size)
        if not writer.isOpened():
          raise RuntimeError(f"cv2.VideoWriter could not open {tmp} (mp4v)")
      if (img.shape[1], img.shape[0]) != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
      writer.write(img)
      n += 1
    if writer is not None:
      writer.release()
      writer = None
    if n == 0:
      raise FileNotFoundError(f"no readable frames for {out_path}")
    os.replace(tmp, out_path)
  finally:
    if writer is not None:
      writer.release()
    if os.path.exists(tmp):
      os.unlink(tmp)


def _write_sheet(out_path: Path, frames: list[int], annotated, tiles: int, width: int) -> None:
  if len(frames) > tiles:
    pick = np.unique(np.round(np.linspace(0, len(frames) - 1, tiles)).astype(int))
    frames = [frames[i] for i in pick]
  images = [(k, im) for k in frames if (im := annotated(k)) is not None]
  if not images:
    raise FileNotFoundError(f"no readable frames for {out_path}")
  cols = min(int(np.ceil(np.sqrt(len(images)))), 4)  # 12 tiles -> 4x3, 6 -> 3x2
  rows = -(-len(images) // cols)
  h0, w0 = images[0][1].shape[:2]
  tile_w = max(1, min(w0, width // cols))
  tile_h = max(1, int(round(h0 * tile_w / w0)))
  sheet = np.zeros((rows * tile_h, cols * tile_w, 3), np.uint8)
  for n, (k, im) in enumerate(images):
    tile = cv2.resize(im, (tile_w, tile_h), interpolation=cv2.INTER_AREA)
    cv2.putText(tile, f"#{k}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, f"#{k}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1,
                cv2.LINE_AA)
    r, c = divmod(n, cols)
    sheet[r * tile_h:(r + 1) * tile_h, c * tile_w:(c + 1) * tile_w] = tile
  ok, buf = cv2.imencode(out_path.suffix.lower(), sheet)
  if not ok:
    raise RuntimeError(f"image encoding failed for {out_path}")
  write_atomic(out_path, buf.tobytes())
