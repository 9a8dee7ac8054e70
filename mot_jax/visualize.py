"""Drawing tracks on a sequence's frames: an .mp4 video or a contact sheet (.jpg/.png).

Videos are H.264 (yuv420p, moov atom first) written by the ffmpeg binary that the
``imageio-ffmpeg`` wheel ships, so that a browser plays them; OpenCV's wheels only write
MPEG-4 Part 2 ('mp4v'), which browsers do not play (used, with a warning, only when
imageio-ffmpeg is missing). ``mot-jax render`` is the command-line entry.

Example::

  from mot_jax.visualize import render_tracks
  render_tracks("out/synthetic/synthetic-00", rows, "out/tracks.jpg")   # 12-frame sheet
  render_tracks("out/synthetic/synthetic-00", rows, "out/tracks.mp4")   # whole video
"""

from __future__ import annotations

import colorsys
import os
import tempfile
import warnings
from pathlib import Path

import cv2
import numpy as np

from mot_jax import errors
from mot_jax.data.motchallenge import FrameSource, file_mode, read_seqinfo, write_atomic
from mot_jax.errors import InputError, RunError

_SHEET_EXTS = (".jpg", ".jpeg", ".png")
OUTPUT_EXTS = (".mp4",) + _SHEET_EXTS


def check_render_path(out_path: str | os.PathLike) -> Path:
  """Checks the output name's extension (.mp4 for a video, .jpg/.jpeg/.png for a sheet)."""
  out_path = Path(out_path)
  if out_path.suffix.lower() not in OUTPUT_EXTS:
    raise InputError(f"{out_path}: expected a .mp4 (video), .jpg or .png (contact sheet) "
                     f"file name")
  return out_path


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
                  max_frames: int | None = None, every: int = 1, *, first_frame: int = 1,
                  sheet_tiles: int = 12, sheet_width: int = 1600, progress=None) -> Path:
  """Draws tracks on a sequence and writes a video or a contact sheet.

  Frames come from the sequence's ``img1/`` or its video file (``FrameSource``). The candidate
  frames are first_frame..seqLength, thinned to every ``every``-th and cut to the first
  ``max_frames``;
  missing images are skipped (MOT17 ships only its first frames); an image that exists but
  cannot be read, or a video shorter than seqLength, is an error.

  Args:
    seq_dir: a MOTChallenge sequence folder.
    tracks: [N, >=6] float rows frame,id,x,y,w,h (frame from 1); extra columns are ignored, so
      a MOT result file's 10 columns work as they are.
    out_path: ``.mp4`` for an H.264 video, ``.jpg``/``.png`` for a contact sheet of
      ``sheet_tiles`` evenly spaced frames scaled to fit ``sheet_width`` pixels.
    max_frames: keep at most this many candidate frames (None: all).
    every: take every ``every``-th frame.
    first_frame: the first candidate frame (1 = the sequence's first).
    sheet_tiles: number of frames on a contact sheet.
    sheet_width: contact sheet width in pixels (at most).
    progress: called as ``progress(done, total)`` with the frames drawn so far.

  Returns:
    ``out_path`` as a Path (written atomically: a temporary file, then a rename).

  Raises:
    FileNotFoundError: none of the selected frames exists.
    DataFormatError: a frame that exists cannot be read.
    ValueError: bad ``tracks`` shape, ``every`` < 1, ``first_frame`` outside the sequence or an
      unknown output extension.
    RunError: the video encoder failed.
  """
  seq_dir, out_path = Path(seq_dir), Path(out_path)
  tracks = np.asarray(tracks, np.float64)
  if tracks.size == 0:
    tracks = np.zeros((0, 6))
  if tracks.ndim != 2 or tracks.shape[1] < 6:
    raise InputError(f"tracks: expected rows frame,id,x,y,w,h ([N, >=6]), got {tracks.shape}")
  if every < 1:
    raise InputError(f"every: expected >= 1, got {every}")
  ext = check_render_path(out_path).suffix.lower()

  info = read_seqinfo(seq_dir)
  source = FrameSource(seq_dir, info)  # img1/ or the sequence's video file
  rate = info.frame_rate
  if not 1 <= first_frame <= info.seq_length:
    raise InputError(f"first frame: expected 1..{info.seq_length} (seqLength of {seq_dir}), got "
                     f"{first_frame}")
  frames = list(range(first_frame, info.seq_length + 1))[::every]
  if max_frames is not None:
    frames = frames[:max_frames]
  wanted = len(frames)
  frames = [k for k in frames if source.has_frame(k)]
  if not frames:
    raise FileNotFoundError(f"no frames found in {source.image_dir} or a video in {seq_dir}")
  if len(frames) < wanted and len(tracks):
    last = int(np.round(tracks[:, 0]).max())
    if last > frames[-1]:
      errors.warn(f"{seq_dir}: only {len(frames)} of the {wanted} frames asked for exist "
                  f"(the last is {frames[-1]}); the tracks go on to frame {last} and are drawn "
                  f"only where a frame exists")

  track_frame = np.round(tracks[:, 0]).astype(np.int64)
  order = np.argsort(track_frame, kind="stable")
  tracks, track_frame = tracks[order], track_frame[order]

  def annotated(k: int) -> np.ndarray:
    img = source.read(k)
    a, b = np.searchsorted(track_frame, [k, k + 1])
    return draw_tracks(img, tracks[a:b])

  out_path.parent.mkdir(parents=True, exist_ok=True)
  try:
    if ext == ".mp4":
      _write_video(out_path, _reported((annotated(k) for k in frames), len(frames), progress),
                   rate / every)
    else:
      _write_sheet(out_path, frames, annotated, sheet_tiles, sheet_width, progress)
  finally:
    source.close()
  return out_path


def write_video(out_path: str | os.PathLike, images, fps: float) -> Path:
  """Writes frames as an H.264 .mp4 (the encoder of :func:`render_tracks`).

  Args:
    out_path: the .mp4 file (written atomically: a temporary file, then a rename).
    images: an iterable of [H, W, 3] uint8 BGR frames, consumed lazily (frames of another size
      are resized to the first one's).
    fps: frames per second of the video.

  Returns:
    ``out_path`` as a Path.

  Raises:
    ValueError: not a .mp4 name. FileNotFoundError: no frames. RunError: the encoder failed.
  """
  out_path = Path(out_path)
  if out_path.suffix.lower() != ".mp4":
    raise InputError(f"{out_path}: expected a .mp4 file name")
  out_path.parent.mkdir(parents=True, exist_ok=True)
  _write_video(out_path, images, fps)
  return out_path


def _reported(images, total: int, progress):
  for done, img in enumerate(images, start=1):
    yield img
    if progress is not None:
      progress(done, total)


def _write_video(out_path: Path, images, fps: float) -> None:
  """Writes BGR frames as an H.264 .mp4 (atomically: a temporary file, then a rename)."""
  fd, tmp = tempfile.mkstemp(prefix=f".{out_path.stem}.", suffix=out_path.suffix,
                             dir=out_path.parent)
  os.close(fd)
  try:
    try:
      import imageio_ffmpeg
    except ImportError:
      errors.warn("imageio-ffmpeg is not installed: writing MPEG-4 Part 2 ('mp4v'), which "
                  "browsers do not play (pip install imageio-ffmpeg for H.264)")
      n = _write_mp4v(tmp, images, fps)
    else:
      n = _write_h264(imageio_ffmpeg, tmp, images, fps)
    if n == 0:
      raise FileNotFoundError(f"no readable frames for {out_path}")
    os.chmod(tmp, file_mode())
    os.replace(tmp, out_path)
  finally:
    if os.path.exists(tmp):
      os.unlink(tmp)


def _write_h264(imageio_ffmpeg, tmp: str, images, fps: float) -> int:
  writer, size, n = None, None, 0
  try:
    for img in images:
      if writer is None:
        size = (img.shape[1], img.shape[0])
        # yuv420p needs even sides: pad by a pixel where odd.
        padded = (size[0] + size[0] % 2, size[1] + size[1] % 2)
        writer = imageio_ffmpeg.write_frames(
            tmp, padded, pix_fmt_in="bgr24", pix_fmt_out="yuv420p", fps=max(float(fps), 1.0),
            codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-preset", "veryfast", "-crf", "23", "-movflags", "+faststart"])
        with warnings.catch_warnings():
          # JAX warns at every fork; subprocess forks and execs ffmpeg at once (in C), which
          # is safe.
          warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
          writer.send(None)  # starts ffmpeg
      if (img.shape[1], img.shape[0]) != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
      if padded != size:
        img = cv2.copyMakeBorder(img, 0, padded[1] - size[1], 0, padded[0] - size[0],
                                 cv2.BORDER_REPLICATE)
      writer.send(np.ascontiguousarray(img))
      n += 1
    if writer is not None:
      w, writer = writer, None
      w.close()  # waits for ffmpeg; raises when it failed
  except (OSError, RuntimeError) as e:
    raise RunError(f"the H.264 encoder (ffmpeg from imageio-ffmpeg) failed: "
                   f"{errors.message(e)}") from e
  finally:
    if writer is not None:
      writer.close()
  return n


def _write_mp4v(tmp: str, images, fps: float) -> int:
  writer, size, n = None, None, 0
  try:
    for img in images:
      if writer is None:
        size = (img.shape[1], img.shape[0])
        writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), max(fps, 1.0), size)
        if not writer.isOpened():
          raise RunError(f"cv2.VideoWriter could not open {tmp} (mp4v)")
      if (img.shape[1], img.shape[0]) != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
      writer.write(img)
      n += 1
  finally:
    if writer is not None:
      writer.release()
  return n


def _write_sheet(out_path: Path, frames: list[int], annotated, tiles: int, width: int,
                 progress=None) -> None:
  if len(frames) > tiles:
    pick = np.unique(np.round(np.linspace(0, len(frames) - 1, tiles)).astype(int))
    frames = [frames[i] for i in pick]
  images = list(zip(frames, _reported((annotated(k) for k in frames), len(frames), progress)))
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
    raise RunError(f"image encoding failed for {out_path}")
  write_atomic(out_path, buf.tobytes())
