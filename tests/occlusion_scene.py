"""The synthetic occlusion scene of the appearance tests (tests/test_appearance_*.py)."""

from __future__ import annotations

import numpy as np


def paint(img, box, kind):
  """A textured figure in the middle rows 15..45 of a 30 x 60 box (the box is wider than the
  person, as detector boxes are): red stripes ("a") or blue-yellow checks ("b")."""
  x0, y0 = int(box[0]), int(box[1])
  patch = img[y0 + 15:y0 + 45, x0 + 3:x0 + 27]
  if kind == "a":
    patch[:] = (30, 30, 220)
    patch[::6] = (250, 250, 250)
  else:
    patch[:] = (220, 60, 20)
    patch[(np.add.outer(np.arange(30) // 5, np.arange(24) // 5) % 2) == 1] = (20, 200, 240)


def scene(reappear: bool = True, gap=range(11, 31), n_frames=40, offset: int = 21,
          newcomer: bool = True):
  """Person a (red) walks right for 10 frames, is hidden for 20, and comes back where its
  motion predicts, 21 px lower; at the same time a new person b (blue) appears 15 px above the
  prediction, closer to it. Both detections pass the IoU gate of a's prediction (IoU 0.48 and
  0.6), so motion alone hands a's identity to b; a's template says otherwise."""
  rng = np.random.default_rng(0)
  frames = []
  for k in range(1, n_frames + 1):
    img = np.full((240, 320, 3), 120, np.uint8)
    img += rng.integers(0, 8, img.shape, dtype=np.uint8)
    x = 60 + 2 * k
    if k < gap.start or not reappear:
      dets = [("a", [x, 100, 30, 60])]
    elif k in gap:
      dets = []
    else:
      dets = [("a", [x, 100 + offset, 30, 60])] + ([("b", [x, 85, 30, 60])] if newcomer else [])
    for kind, box in dets:
      paint(img, box, kind)
    boxes = np.array([b for _, b in dets], np.float64).reshape(-1, 4)
    frames.append((boxes, np.full(len(dets), 0.9), None, img.copy()))
  return frames
