"""Synthetic scenes, part 1: trajectories, visibility and the simulated detector (no pixels).

See :mod:`mot_jax.synthetic` for the conventions; :func:`simulate` is deterministic in the seed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mot_jax.errors import InputError


# Streams spawned from SeedSequence(seed): keep the order fixed so that files stay reproducible.
_STREAM_MOTION, _STREAM_DETECTOR, _STREAM_RENDER = 0, 1, 2
_NUM_STREAMS = 3


@dataclasses.dataclass(frozen=True)
class SceneConfig:
  """Settings of one synthetic sequence.

  Attributes:
    seed: seeds every random choice; same seed -> identical files.
    num_frames: sequence length (frames 1..num_frames).
    width: image width in pixels.
    height: image height in pixels.
    num_objects: number of pedestrians spawned over the sequence. Each one that becomes visible
      gets an id; one spawned late and slow may never reach the image and then has no rows.
    frame_rate: frames per second (speeds are in body heights per second, so this sets px/frame).
    moving_camera: apply a smooth global pan to everything (background included).
    pan_amplitude: (x, y) peak pan as a fraction of (width, height).
    min_height: box height (px) at the far edge of the walkable ground.
    max_height: box height (px) at the bottom of the image.
    aspect: mean width / height of a box (each object varies by +-10%).
    horizon: image row of the horizon as a fraction of the height (sets the perspective).
    walk_speed: (low, high) walking speed in body heights per second.
    stop_prob: chance that a motion segment is a stop (scripted crossing pairs never stop).
    crossing_fraction: fraction of objects spawned as pairs walking in opposite directions on
      similar rows, so that their paths cross. The first pair is placed to meet mid-sequence.
    initial_fraction: fraction of unpaired objects already in view at frame 1.
    miss_base: detector miss probability of a fully visible box.
    miss_occlusion_growth: added miss probability per unit of occluded fraction:
      p_miss = miss_base + miss_occlusion_growth * (1 - visibility).
    detect_min_visibility: boxes with visibility below this are never detected (in particular
      fully occluded ones).
    jitter_sigma: std of the detection's centre shift as a fraction of the box size, and of the
      log of its size change.
    false_positives_per_frame: Poisson rate of false positives per frame.
    true_score_beta: Beta(a, b) of the scores of true detections.
    false_score_beta: Beta(a, b) of the scores of false positives.
    jpeg_quality: JPEG quality of the frames.
  """
  seed: int = 0
  num_frames: int = 150
  width: int = 640
  height: int = 480
  num_objects: int = 10
  frame_rate: int = 25
  moving_camera: bool = False
  pan_amplitude: tuple[float, float] = (0.08, 0.02)
  min_height: float = 60.0
  max_height: float = 200.0
  aspect: float = 0.4
  horizon: float = 0.25
  walk_speed: tuple[float, float] = (0.5, 1.1)
  stop_prob: float = 0.15
  crossing_fraction: float = 0.6
  initial_fraction: float = 0.3
  miss_base: float = 0.05
  miss_occlusion_growth: float = 0.6
  detect_min_visibility: float = 0.1
  jitter_sigma: float = 0.05
  false_positives_per_frame: float = 1.0
  true_score_beta: tuple[float, float] = (8.0, 2.0)
  false_score_beta: tuple[float, float] = (2.0, 4.0)
  jpeg_quality: int = 90

  def __post_init__(self):
    checks = [
        (self.num_frames >= 1, "num_frames >= 1"),
        (self.width >= 32 and self.height >= 32, "width, height >= 32"),
        (self.num_objects >= 0, "num_objects >= 0"),
        (self.frame_rate > 0, "frame_rate > 0"),
        (0 < self.min_height < self.max_height, "0 < min_height < max_height"),
        (0.0 <= self.horizon < 1.0, "0 <= horizon < 1"),
        (self.aspect > 0, "aspect > 0"),
        (0 < self.walk_speed[0] <= self.walk_speed[1], "0 < walk_speed[0] <= walk_speed[1]"),
        (all(0.0 <= p <= 1.0 for p in (self.stop_prob, self.crossing_fraction,
                                       self.initial_fraction, self.miss_base,
                                       self.detect_min_visibility)),
         "probabilities and fractions in [0, 1]"),
        (self.miss_occlusion_growth >= 0, "miss_occlusion_growth >= 0"),
        (self.jitter_sigma >= 0, "jitter_sigma >= 0"),
        (self.false_positives_per_frame >= 0, "false_positives_per_frame >= 0"),
        (min(self.true_score_beta + self.false_score_beta) > 0, "Beta parameters > 0"),
        (1 <= self.jpeg_quality <= 100, "1 <= jpeg_quality <= 100"),
    ]
    for ok, what in checks:
      if not ok:
        raise InputError(f"SceneConfig: expected {what}")


@dataclasses.dataclass(frozen=True)
class SceneData:
  """Everything :func:`simulate` produces, as flat MOT-style arrays (no disk access).

  Rows of ``gt_*`` are sorted by frame then id; rows of ``det_*`` by frame (random order within
  a frame, so the row order leaks nothing about identities). Values are rounded exactly as they
  are written to disk.
  """
  config: SceneConfig
  gt_frame: np.ndarray  # [G] int64, from 1
  gt_id: np.ndarray  # [G] int64, from 1
  gt_box: np.ndarray  # [G, 4] float64 x, y, w, h (top-left, pixels, image coordinates)
  gt_visibility: np.ndarray  # [G] float64 in [0, 1]
  det_frame: np.ndarray  # [D] int64, from 1
  det_box: np.ndarray  # [D, 4] float64 x, y, w, h, clipped to the image
  det_score: np.ndarray  # [D] float64 in (0, 1)
  det_gt_id: np.ndarray  # [D] int64: the gt id a detection came from, -1 for false positives
  camera_offset: np.ndarray  # [T, 2] float64: world -> image is (x, y) - offset

  def gt_rows(self) -> np.ndarray:
    """Returns gt.txt as a [G, 9] array: frame,id,x,y,w,h,conf=1,class=1,visibility."""
    g = len(self.gt_frame)
    return np.column_stack([self.gt_frame, self.gt_id, self.gt_box, np.ones(g), np.ones(g),
                            self.gt_visibility]).reshape(g, 9)

  def det_rows(self) -> np.ndarray:
    """Returns det.txt as a [D, 10] array: frame,-1,x,y,w,h,score,-1,-1,-1."""
    d = len(self.det_frame)
    neg = -np.ones(d)
    return np.column_stack([self.det_frame, neg, self.det_box, self.det_score, neg, neg,
                            neg]).reshape(d, 10)

  def frame_slice(self, frame: int) -> tuple[slice, slice]:
    """Returns (gt rows, det rows) of one frame (from 1) as slices into the flat arrays."""
    g0, g1 = np.searchsorted(self.gt_frame, [frame, frame + 1])
    d0, d1 = np.searchsorted(self.det_frame, [frame, frame + 1])
    return slice(int(g0), int(g1)), slice(int(d0), int(d1))

  def detection_frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each frame's (detection boxes [n, 4] x, y, w, h, scores [n]), frames 1.. in order: what
    ``Tracker.step`` takes."""
    frames = []
    for k in range(1, self.config.num_frames + 1):
      _, d = self.frame_slice(k)
      frames.append((self.det_box[d], self.det_score[d]))
    return frames


# --------------------------------------------------------------------------------------------
# Geometry


def depth_order(boxes: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
  """Returns indices that sort boxes from far to near (the drawing order).

  Args:
    boxes: [N, 4] x, y, w, h.
    ids: [N] tie-breakers (larger = nearer on equal bottoms); defaults to the row index.

  Returns:
    [N] int64 indices, farthest first.
  """
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  ids = np.arange(len(boxes)) if ids is None else np.asarray(ids)
  return np.lexsort((ids, boxes[:, 1] + boxes[:, 3])).astype(np.int64)


def compute_visibility(boxes: np.ndarray, order: np.ndarray, width: float,
                       height: float) -> np.ndarray:
  """Exact visible fraction of each box given a far-to-near order.

  Visible area = area of the box inside the image [0, width] x [0, height] not covered by the
  union of the nearer boxes; it is divided by the full box area (so truncation by the image
  border counts as not visible). The union is measured exactly by coordinate compression.

  Args:
    boxes: [N, 4] x, y, w, h with w, h > 0.
    order: [N] permutation, farthest first (e.g. :func:`depth_order`).
    width: image width.
    height: image height.

  Returns:
    [N] float64 visibility in [0, 1], in the order of ``boxes``.
  """
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  n = len(boxes)
  x0, y0 = boxes[:, 0], boxes[:, 1]
  x1, y1 = x0 + boxes[:, 2], y0 + boxes[:, 3]
  rank = np.empty(n, np.int64)
  rank[np.asarray(order)] = np.arange(n)
  vis = np.zeros(n)
  for i in range(n):
    ax0, ay0 = max(x0[i], 0.0), max(y0[i], 0.0)
    ax1, ay1 = min(x1[i], float(width)), min(y1[i], float(height))
    if ax1 <= ax0 or ay1 <= ay0:
      continue
    inside = (ax1 - ax0) * (ay1 - ay0)
    near = rank > rank[i]
    # Occluders clipped to the visible part of box i; empty ones drop out.
    ox0, ox1 = np.clip(x0[near], ax0, ax1), np.clip(x1[near], ax0, ax1)
    oy0, oy1 = np.clip(y0[near], ay0, ay1), np.clip(y1[near], ay0, ay1)
    keep = (ox1 > ox0) & (oy1 > oy0)
    covered = 0.0
    if keep.any():
      ox0, ox1, oy0, oy1 = ox0[keep], ox1[keep], oy0[keep], oy1[keep]
      xs = np.unique(np.concatenate([[ax0, ax1], ox0, ox1]))
      ys = np.unique(np.concatenate([[ay0, ay1], oy0, oy1]))
      cx, cy = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])
      # A compressed cell is covered iff its centre is inside some occluder: [K, nx] x [K, ny].
      in_x = (ox0[:, None] < cx[None]) & (cx[None] < ox1[:, None])
      in_y = (oy0[:, None] < cy[None]) & (cy[None] < oy1[:, None])
      cell = (in_x[:, :, None] & in_y[:, None, :]).any(axis=0)
      covered = float((np.diff(xs)[:, None] * np.diff(ys)[None, :])[cell].sum())
    vis[i] = max(inside - covered, 0.0) / (boxes[i, 2] * boxes[i, 3])
  return np.clip(vis, 0.0, 1.0)


def _round_box(a: np.ndarray) -> np.ndarray:
  # + 0.0 turns -0.0 into 0.0 so the text never says "-0.00".
  return np.round(a, 2) + 0.0


# --------------------------------------------------------------------------------------------
# Simulation


def _camera_offsets(config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
  """[T, 2] smooth pan: two sinusoids per axis with periods in seconds (not in frames), so a
  short sequence pans as slowly as a long one."""
  t = np.arange(config.num_frames, dtype=np.float64)
  draws = rng.random((2, 4))  # always drawn, so moving_camera does not shift other streams
  if not config.moving_camera:
    return np.zeros((config.num_frames, 2))
  out = np.zeros((config.num_frames, 2))
  for axis, (amp, size) in enumerate(zip(config.pan_amplitude, (config.width, config.height))):
    p1 = (6.0 + 6.0 * draws[axis, 0]) * config.frame_rate
    p2 = (2.5 + 2.0 * draws[axis, 1]) * config.frame_rate
    ph1, ph2 = 2 * np.pi * draws[axis, 2], 2 * np.pi * draws[axis, 3]
    wave = 0.65 * np.sin(2 * np.pi * t / p1 + ph1) + 0.35 * np.sin(2 * np.pi * t / p2 + ph2)
    out[:, axis] = amp * size * wave
  return out


class _Ground:
  """Ground-plane perspective: box height grows linearly with the bottom row."""

  def __init__(self, config: SceneConfig):
    self.y_h = config.horizon * config.height
    self.k = config.max_height / (config.height - self.y_h)
    self.yb_min = self.y_h + config.min_height / self.k
    self.yb_max = float(config.height) - 2.0
    self.min_h, self.max_h = config.min_height, config.max_height

  def height(self, yb: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.clip(self.k * (yb - self.y_h) * scale, self.min_h, self.max_h)


def _simulate_tracks(config: SceneConfig, rng: np.random.Generator, cam: np.ndarray):
  """Walks the pedestrians; returns per-frame lists of (object index, box xywh in image px)."""
  n, T, W = config.num_objects, config.num_frames, float(config.width)
  fps = float(config.frame_rate)
  ground = _Ground(config)
  lo, hi = config.walk_speed

  # --- spawn schedule -----------------------------------------------------------------------
  direction = np.where(rng.random(n) < 0.5, 1.0, -1.0)
  yb = rng.uniform(ground.yb_min, ground.yb_max, n)
  t0 = np.zeros(n, np.int64)
  inside = rng.random(n) < config.initial_fraction  # start in view at frame 1
  t0[~inside] = rng.integers(0, max(1, int(0.8 * T)), int((~inside).sum()))
  scripted = np.zeros(n, bool)
  x_start = rng.uniform(0.1 * W, 0.9 * W, n)
  speed = rng.uniform(lo, hi, n)  # body heights / s
  heading = np.zeros(n)
  n_pairs = int(round(n * config.crossing_fraction / 2))
  if n >= 2:
    n_pairs = max(n_pairs, 1)
  pair_t0 = rng.integers(0, max(1, int(0.5 * T)), max(n_pairs, 1))
  row_gap = rng.uniform(0.015, 0.05, max(n_pairs, 1)) * config.height
  for p in range(n_pairs):
    a, b = 2 * p, 2 * p + 1
    direction[a], direction[b] = 1.0, -1.0
    # Similar rows but a clear depth gap, so the nearer one stays nearer while they overlap.
    yb[b] = np.clip(yb[a] + row_gap[p] * (1 if yb[a] < 0.5 * (ground.yb_min + ground.yb_max)
                                          else -1), ground.yb_min, ground.yb_max)
    if p == 0:
      # The guaranteed crossing: both in view at frame 1, placed to meet at ~0.4 T even at
      # the slowest speed they may pick, and never stopping.
      scripted[[a, b]] = True
      inside[[a, b]] = True
      t0[[a, b]] = 0
      h = ground.height(yb[[a, b]], 1.0)
      v = speed[[a, b]] * h / fps  # px / frame
      t_meet = min(0.4 * T, 0.4 * W / max(v.max(), 1e-6))
      x_meet = rng.uniform(0.4 * W, 0.6 * W)
      x_start[a] = x_meet - v[0] * t_meet
      x_start[b] = x_meet + v[1] * t_meet
    else:
      inside[[a, b]] = False
      t0[a] = pair_t0[p]
      t0[b] = min(T - 1, pair_t0[p] + int(rng.integers(0, 10)))
  scale = rng.uniform(0.93, 1.07, n)
  aspect = config.aspect * rng.uniform(0.9, 1.1, n)

  # --- per-frame walk -----------------------------------------------------------------------
  x = np.zeros(n)
  vel = np.zeros((n, 2))  # body heights / s, (x, y)
  seg_left = np.zeros(n, np.int64)
  stopped = np.zeros(n, bool)
  active = np.zeros(n, bool)
  done = np.zeros(n, bool)
  acc = 1.5 / fps  # max change of velocity per frame (heights / s per frame): ~0.5 s to walk
  margin = 10.0
  frames = []
  for t in range(T):
    cx, cy = cam[t]
    spawn = (t0 == t) & ~active & ~done
    if spawn.any():
      idx = np.nonzero(spawn)[0]
      h = ground.height(yb[idx], scale[idx])
      w = aspect[idx] * h
      enter_x = np.where(direction[idx] > 0, cx - w / 2 - 1.0, cx + W + w / 2 + 1.0)
      x[idx] = np.where(inside[idx], x_start[idx] + cx, enter_x)
      vel[idx, 0] = direction[idx] * speed[idx]  # already walking when first seen
      vel[idx, 1] = 0.0
      active[idx] = True
    # New motion segments: a random heading and speed, or a stop, held for 0.8-2.4 s.
    seg_left -= 1
    draws = rng.random((n, 4))
    new = active & (seg_left <= 0)
    stop = new & (draws[:, 0] < config.stop_prob) & ~scripted
    stopped = np.where(new, stop, stopped)
    dur = np.where(stop, 0.6 + 1.4 * draws[:, 1], 0.8 + 1.6 * draws[:, 1]) * fps
    seg_left = np.where(new, np.maximum(dur.astype(np.int64), 1), seg_left)
    speed = np.where(new & ~stop, lo + (hi - lo) * draws[:, 2], speed)
    max_turn = np.where(scripted, np.deg2rad(4.0), np.deg2rad(15.0))
    heading = np.where(new & ~stop, (2 * draws[:, 3] - 1) * max_turn, heading)
    target = np.stack([direction * speed * np.cos(heading), speed * np.sin(heading)], axis=1)
    target[stopped] = 0.0
    noise = rng.normal(0.0, 0.02, (n, 2)) * (~stopped)[:, None]  # small random accelerations
    vel = vel + np.clip(target - vel, -acc, acc) + noise
    vel[:, 0] = np.where(direction > 0, np.maximum(vel[:, 0], 0.0), np.minimum(vel[:, 0], 0.0))
    h = ground.height(yb, scale)
    if t > 0:  # frame 1 shows the spawn positions
      step = np.where(active[:, None], vel * h[:, None] / fps, 0.0)
      x = x + step[:, 0]
      yb = yb + step[:, 1]
      # Keep to the walkable ground by turning back vertically at its edges.
      off = (yb < ground.yb_min) | (yb > ground.yb_max)
      yb = np.clip(yb, ground.yb_min, ground.yb_max)
      vel[off, 1] *= -1.0
      heading[off] *= -1.0
      h = ground.height(yb, scale)
    w = aspect * h
    # Left through the far border (the one it walks towards): gone for good, id never reused.
    gone = active & np.where(direction > 0, x - w / 2 > cx + W + margin,
                             x + w / 2 < cx - margin)
    done |= gone
    active &= ~gone
    boxes = np.stack([x - w / 2 - cx, yb - h - cy, w, h], axis=1)
    frames.append((np.nonzero(active)[0], boxes[active]))
  return frames


def _simulate_detector(config: SceneConfig, rng: np.random.Generator, gt_frame, gt_id, gt_box,
                       gt_vis):
  """Noisy detections of the gt boxes plus false positives; returns flat det arrays."""
  W, H, T = float(config.width), float(config.height), config.num_frames
  g = len(gt_frame)
  u = rng.random(g)
  jit = rng.normal(0.0, config.jitter_sigma, (g, 4))
  score_t = rng.beta(*config.true_score_beta, g)
  p_miss = np.clip(config.miss_base + config.miss_occlusion_growth * (1.0 - gt_vis), 0.0, 1.0)
  hit = (u >= p_miss) & (gt_vis >= config.detect_min_visibility) & (gt_vis > 0)
  w, h = gt_box[:, 2], gt_box[:, 3]
  cx = gt_box[:, 0] + w / 2 + jit[:, 0] * w
  cy = gt_box[:, 1] + h / 2 + jit[:, 1] * h
  w2, h2 = w * np.exp(jit[:, 2]), h * np.exp(jit[:, 3])
  tp = np.stack([cx - w2 / 2, cy - h2 / 2, w2, h2], axis=1)

  # False positives: plausible pedestrian-ish sizes from the same ground model, anywhere.
  counts = rng.poisson(config.false_positives_per_frame, T)
  f = int(counts.sum())
  ground = _Ground(config)
  fyb = rng.uniform(ground.yb_min, H, f)
  fh = ground.height(fyb, rng.uniform(0.7, 1.2, f))
  fw = fh * config.aspect * np.exp(rng.normal(0.0, 0.25, f))
  fx = rng.uniform(-0.2, 1.0, f) * (W - fw * 0.8)
  fp = np.stack([fx, fyb - fh, fw, fh], axis=1)
  score_f = rng.beta(*config.false_score_beta, f)

  frame = np.concatenate([gt_frame[hit], np.repeat(np.arange(1, T + 1), counts)])
  box = np.concatenate([tp[hit], fp]).reshape(-1, 4)
  score = np.concatenate([score_t[hit], score_f])
  src = np.concatenate([gt_id[hit], -np.ones(f, np.int64)])
  # Detectors see only the image: clip, and drop slivers.
  x0, y0 = np.clip(box[:, 0], 0, W), np.clip(box[:, 1], 0, H)
  x1, y1 = np.clip(box[:, 0] + box[:, 2], 0, W), np.clip(box[:, 1] + box[:, 3], 0, H)
  box = _round_box(np.stack([x0, y0, x1 - x0, y1 - y0], axis=1))
  keep = (box[:, 2] >= 4.0) & (box[:, 3] >= 4.0)
  shuffle = rng.random(len(frame))
  frame, box, score, src, shuffle = frame[keep], box[keep], score[keep], src[keep], shuffle[keep]
  order = np.lexsort((shuffle, frame))
  score = np.clip(np.round(score[order], 4), 1e-4, 1.0)
  return frame[order].astype(np.int64), box[order], score, src[order].astype(np.int64)


def simulate(config: SceneConfig) -> SceneData:
  """Simulates trajectories, visibility and detections of one sequence, without touching disk.

  Args:
    config: the scene settings.

  Returns:
    SceneData with gt rows (sorted by frame, id) and det rows (sorted by frame).
  """
  seqs = np.random.SeedSequence(config.seed).spawn(_NUM_STREAMS)
  rng_motion = np.random.default_rng(seqs[_STREAM_MOTION])
  rng_det = np.random.default_rng(seqs[_STREAM_DETECTOR])
  cam = _camera_offsets(config, rng_motion)
  per_frame = _simulate_tracks(config, rng_motion, cam)
  W, H = config.width, config.height

  frames, objs, boxes, vis = [], [], [], []
  for t, (obj, box) in enumerate(per_frame):
    box = _round_box(box)
    x0, y0 = box[:, 0], box[:, 1]
    in_image = (x0 < W) & (x0 + box[:, 2] > 0) & (y0 < H) & (y0 + box[:, 3] > 0)
    obj, box = obj[in_image], box[in_image]
    v = compute_visibility(box, depth_order(box, obj), W, H)
    frames.append(np.full(len(obj), t + 1, np.int64))
    objs.append(obj)
    boxes.append(box)
    vis.append(v)
  gt_frame = np.concatenate(frames)
  obj = np.concatenate(objs).astype(np.int64)
  gt_box = np.concatenate(boxes).reshape(-1, 4)
  gt_vis = np.round(np.concatenate(vis), 5) + 0.0
  # Ids 1..K by first appearance (objects that never reach the image get none).
  first = {}
  for o in obj.tolist():
    first.setdefault(o, len(first) + 1)
  gt_id = np.array([first[o] for o in obj.tolist()], np.int64)
  order = np.lexsort((gt_id, gt_frame))
  gt_frame, gt_id, gt_box, gt_vis = gt_frame[order], gt_id[order], gt_box[order], gt_vis[order]
  det = _simulate_detector(config, rng_det, gt_frame, gt_id, gt_box, gt_vis)
  return SceneData(config=config, gt_frame=gt_frame, gt_id=gt_id, gt_box=gt_box,
                   gt_visibility=gt_vis, det_frame=det[0], det_box=det[1], det_score=det[2],
                   det_gt_id=det[3], camera_offset=cam)
