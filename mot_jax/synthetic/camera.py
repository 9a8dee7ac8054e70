"""Synthetic scenes, part 4: a jerky panning and zooming camera over a static-camera scene.

The scene of :func:`~mot_jax.synthetic.simulate` is the world: its image plane is a large
canvas seen by a fixed camera. A moving camera views a window of it: at frame t, world pixel p
goes to view pixel ``s_t (p - c_t) + (W, H) / 2``, with the view centre ``c_t`` (world pixels)
and zoom ``s_t`` (view pixels per world pixel). The pan velocity and the zoom rate are
piecewise constant over short segments and jump between them, like a handheld camera or a car
turning: a constant-velocity filter that tracks people in image coordinates takes every jump
for a sudden move of every person at once. Ground truth and detections are the world's, mapped
into the view, clipped to it (detections) and kept where they overlap it; frames are the
world's rendered frames warped into the view (``cv2.warpAffine``), so the background moves with
the camera and optical flow sees it.

:attr:`CameraScene.warps` holds the true camera motion from frame k-1 to k as the 2x3
similarity that camera-motion compensation estimates (:mod:`mot_jax.tracking.cmc`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from mot_jax.errors import InputError
from mot_jax.synthetic.render import render_frames
from mot_jax.synthetic.scene import SceneConfig, SceneData, simulate


@dataclasses.dataclass(frozen=True)
class CameraConfig:
  """A moving camera's path over a world scene.

  Attributes:
    seed: seeds the path (the world scene has its own seed).
    width, height: the view (the camera's image) in pixels.
    max_pan: the largest pan speed of a segment, view pixels per frame (per axis, x; y gets
      a third of it).
    zoom: (lowest, highest) zoom, view pixels per world pixel.
    max_zoom_rate: the largest zoom change of a segment, a fraction per frame.
    segment_frames: (shortest, longest) segment of constant pan velocity and zoom rate.
  """
  seed: int = 0
  width: int = 480
  height: int = 270
  max_pan: float = 14.0
  zoom: tuple[float, float] = (1.0, 1.5)
  max_zoom_rate: float = 0.02
  segment_frames: tuple[int, int] = (4, 12)

  def __post_init__(self):
    if not (self.width >= 32 and self.height >= 32 and self.max_pan >= 0
            and 0 < self.zoom[0] <= self.zoom[1] and self.max_zoom_rate >= 0
            and 1 <= self.segment_frames[0] <= self.segment_frames[1]):
      raise InputError("CameraConfig: expected width, height >= 32, max_pan >= 0, 0 < zoom[0] "
                       "<= zoom[1], max_zoom_rate >= 0, 1 <= segment_frames[0] <= [1]")


@dataclasses.dataclass(frozen=True)
class CameraScene:
  """A world scene seen by a moving camera: MOT-style rows in view pixels.

  Rows are sorted by frame (gt then by id); boxes are x, y, w, h.
  """
  world: SceneData
  camera: CameraConfig
  centre: np.ndarray  # [T, 2] view centre c_t in world pixels
  zoom: np.ndarray  # [T] s_t
  gt_frame: np.ndarray  # [G] int64, from 1
  gt_id: np.ndarray  # [G] int64
  gt_box: np.ndarray  # [G, 4] float64, view pixels (unclipped)
  det_frame: np.ndarray  # [D] int64
  det_box: np.ndarray  # [D, 4] float64, clipped to the view
  det_score: np.ndarray  # [D] float64
  det_gt_id: np.ndarray  # [D] int64 (-1: false positive)

  @property
  def size(self) -> tuple[int, int]:
    return self.camera.width, self.camera.height

  @property
  def num_frames(self) -> int:
    return len(self.zoom)

  def to_view(self, t: int) -> np.ndarray:
    """[2, 3] world -> view similarity of frame t (from 1)."""
    s, (cx, cy) = self.zoom[t - 1], self.centre[t - 1]
    w, h = self.size
    return np.array([[s, 0.0, w / 2 - s * cx], [0.0, s, h / 2 - s * cy]])

  @property
  def warps(self) -> np.ndarray:
    """[T, 2, 3] the camera's motion from frame k-1 to k in view pixels (frame 1: identity)."""
    out = np.tile(np.eye(2, 3), (self.num_frames, 1, 1))
    for t in range(2, self.num_frames + 1):
      a, b = _full(self.to_view(t)), _full(self.to_view(t - 1))
      out[t - 1] = (a @ np.linalg.inv(b))[:2]
    return out

  def frame_slice(self, frame: int) -> tuple[slice, slice]:
    """(gt rows, det rows) of one frame (from 1)."""
    g0, g1 = np.searchsorted(self.gt_frame, [frame, frame + 1])
    d0, d1 = np.searchsorted(self.det_frame, [frame, frame + 1])
    return slice(int(g0), int(g1)), slice(int(d0), int(d1))

  def frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame, (detection boxes [n, 4], scores [n]): what ``Tracker.run`` takes."""
    out = []
    for k in range(1, self.num_frames + 1):
      _, d = self.frame_slice(k)
      out.append((self.det_box[d], self.det_score[d]))
    return out

  def ground_truth(self):
    """The gt rows as :class:`~mot_jax.data.motchallenge.GroundTruth` (every row evaluated)."""
    from mot_jax.data.motchallenge import GroundTruth
    g = len(self.gt_frame)
    return GroundTruth(frame=self.gt_frame, ids=self.gt_id, boxes=self.gt_box, conf=np.ones(g),
                       cls=np.ones(g, np.int64), vis=np.ones(g))


def _full(m: np.ndarray) -> np.ndarray:
  return np.vstack([m, [0.0, 0.0, 1.0]])


def camera_path(camera: CameraConfig, num_frames: int, world_size) -> tuple[np.ndarray, np.ndarray]:
  """(centre [T, 2] world pixels, zoom [T]): piecewise-constant pan velocity and zoom rate that
  jump between segments, kept so that the view stays inside the world (a segment that would
  leave it turns back)."""
  rng = np.random.default_rng(camera.seed)
  ww, wh = world_size
  zoom = np.empty(num_frames)
  centre = np.empty((num_frames, 2))
  s, c = float(np.mean(camera.zoom)), np.array([ww / 2, wh / 2], np.float64)
  vel, rate, left = np.zeros(2), 0.0, 0
  for t in range(num_frames):
    if left <= 0:
      left = int(rng.integers(camera.segment_frames[0], camera.segment_frames[1] + 1))
      vel = rng.uniform(-1, 1, 2) * camera.max_pan * np.array([1.0, 1.0 / 3])
      rate = float(rng.uniform(-1, 1)) * camera.max_zoom_rate
    if t > 0:
      s_new = s * (1 + rate)
      if not camera.zoom[0] <= s_new <= camera.zoom[1]:
        rate = -rate
        s_new = s * (1 + rate)
      s = float(np.clip(s_new, *camera.zoom))
      c = c + vel / s  # view pixels per frame -> world pixels
      half = np.array([camera.width, camera.height]) / (2 * s)
      lo, hi = half, np.array([ww, wh]) - half
      out = (c < lo) | (c > hi)
      vel[out] = -vel[out]
      c = np.clip(c, lo, hi)
    left -= 1
    zoom[t], centre[t] = s, c
  return centre, zoom


def _map_boxes(m: np.ndarray, boxes: np.ndarray) -> np.ndarray:
  s = m[0, 0]
  return np.column_stack([s * boxes[:, 0] + m[0, 2], s * boxes[:, 1] + m[1, 2],
                          s * boxes[:, 2], s * boxes[:, 3]])


def simulate_camera(world: SceneConfig, camera: CameraConfig = CameraConfig()) -> CameraScene:
  """Simulates the world scene (its own fixed camera) and views it with the moving camera.

  The world must be larger than the view at the lowest zoom (``world.width * zoom[0] >=
  camera.width``, same for the height).
  """
  if world.width * camera.zoom[0] < camera.width or world.height * camera.zoom[0] < camera.height:
    raise InputError("simulate_camera: the world must cover the view at the lowest zoom")
  scene = simulate(world)
  centre, zoom = camera_path(camera, world.num_frames, (world.width, world.height))
  out = CameraScene(world=scene, camera=camera, centre=centre, zoom=zoom, gt_frame=None,
                    gt_id=None, gt_box=None, det_frame=None, det_box=None, det_score=None,
                    det_gt_id=None)
  w, h = camera.width, camera.height
  gts, dets = [], []
  for k in range(1, world.num_frames + 1):
    m = out.to_view(k)
    g, d = scene.frame_slice(k)
    gb = _map_boxes(m, scene.gt_box[g])
    keep = (gb[:, 0] < w) & (gb[:, 0] + gb[:, 2] > 0) & (gb[:, 1] < h) & (gb[:, 1] + gb[:, 3] > 0)
    gts.append((np.full(int(keep.sum()), k), scene.gt_id[g][keep], gb[keep]))
    db = _map_boxes(m, scene.det_box[d])
    x0, y0 = np.clip(db[:, 0], 0, w), np.clip(db[:, 1], 0, h)
    x1, y1 = np.clip(db[:, 0] + db[:, 2], 0, w), np.clip(db[:, 1] + db[:, 3], 0, h)
    db = np.column_stack([x0, y0, x1 - x0, y1 - y0])
    keep = (db[:, 2] >= 4.0) & (db[:, 3] >= 4.0)
    dets.append((np.full(int(keep.sum()), k), db[keep], scene.det_score[d][keep],
                 scene.det_gt_id[d][keep]))
  cat = lambda rows, i: np.concatenate([r[i] for r in rows])
  return dataclasses.replace(
      out, gt_frame=cat(gts, 0).astype(np.int64), gt_id=cat(gts, 1).astype(np.int64),
      gt_box=np.round(cat(gts, 2).reshape(-1, 4), 2), det_frame=cat(dets, 0).astype(np.int64),
      det_box=np.round(cat(dets, 1).reshape(-1, 4), 2), det_score=cat(dets, 2),
      det_gt_id=cat(dets, 3).astype(np.int64))


def render_camera_frames(scene: CameraScene) -> Iterator[np.ndarray]:
  """The view's frames: each rendered world frame warped into the view (BGR uint8 [H, W, 3])."""
  import cv2
  for k, image in enumerate(render_frames(scene.world), start=1):
    yield cv2.warpAffine(image, scene.to_view(k), scene.size, flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)
