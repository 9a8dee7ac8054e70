"""Track a video of your own, with detections from your own code, through the online API.

    python examples/track_own_video.py VIDEO.mp4 --out OUT_DIR [--config kalman] [--set k=v ...]

Writes ``OUT_DIR/<video name>.txt`` (MOTChallenge result rows: frame, id, x, y, w, h, score,
-1, -1, -1; ``mot-jax eval`` scores it against a gt/gt.txt) and ``OUT_DIR/<video name>.mp4``
(H.264: the tracks drawn on the frames, plays in a browser).

:func:`detect` is the part to replace with your detector: any function from a frame to boxes and
scores works. So that this example runs as it is, it calls the built-in HOG people detector
(``mot_jax.detectors``, the one ``mot-jax track VIDEO --detector hog`` uses).

The API in four calls (``mot_jax.make_tracker``, ``tracker.init``, ``tracker.step``,
``tracks.rows()``):

* boxes are top-left x, y, width, height in pixels of the frame; scores below the config's
  ``tracker.det_score_threshold`` (0.5 by default) are not matched;
* frames are [H, W, 3] uint8 in OpenCV's BGR order (as ``cv2.VideoCapture`` reads them); only
  the appearance configs read them;
* ``tracker.step`` returns the new state (use it for the next frame) and this frame's tracks.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

import mot_jax
from mot_jax.data.motchallenge import write_results
from mot_jax.detectors import make_detector
from mot_jax.errors import run_reported
from mot_jax.visualize import draw_tracks, write_video

_hog = None


def detect(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """Your detector goes here.

  Args:
    frame: [H, W, 3] uint8 BGR.

  Returns:
    boxes [n, 4] top-left x, y, width, height (pixels), scores [n] (the tracker keeps those
    >= tracker.det_score_threshold, 0.5 by default).
  """
  global _hog
  if _hog is None:
    _hog = make_detector("hog")
  return _hog(frame)


def track_video(video: str | Path, out_dir: str | Path, config: str = "kalman",
                overrides=()) -> tuple[Path, Path]:
  """Detects, tracks and draws every frame of ``video``; returns (result file, H.264 video)."""
  video, out_dir = Path(video), Path(out_dir)
  cap = cv2.VideoCapture(str(video))
  if not cap.isOpened():
    raise ValueError(f"{video}: expected a readable video file")
  fps = cap.get(cv2.CAP_PROP_FPS) or 25.0
  tracker = mot_jax.make_tracker(config, overrides)
  rows = []  # [n, 7] per frame: frame, id, x, y, w, h, score

  def drawn_frames():
    """Reads, detects, tracks and draws one frame at a time (the video is never all in
    memory)."""
    state, k = None, 0
    while True:
      ok, frame = cap.read()
      if not ok:
        break
      k += 1
      if state is None:
        state = tracker.init(image_size=(frame.shape[1], frame.shape[0]))
      boxes, scores = detect(frame)
      state, tracks = tracker.step(state, boxes, scores, image=frame)
      r = np.column_stack([np.full(len(tracks.ids), k), tracks.rows()])
      rows.append(r)
      yield draw_tracks(frame, r)

  try:
    drawn = write_video(out_dir / f"{video.stem}.mp4", drawn_frames(), fps)
  finally:
    cap.release()
  r = np.concatenate(rows) if rows else np.zeros((0, 7))
  result = out_dir / f"{video.stem}.txt"
  write_results(result, r[:, 0].astype(int), r[:, 1].astype(int), r[:, 2:6], r[:, 6])
  return result, drawn


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("video")
  p.add_argument("--out", required=True, metavar="OUT_DIR")
  p.add_argument("--config", default="kalman")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  args = p.parse_args(argv)

  def run():
    result, drawn = track_video(args.video, args.out, args.config, args.set)
    print(f"wrote {result} and {drawn}")

  return run_reported("track_own_video", run)


if __name__ == "__main__":
  sys.exit(main())
