"""Synthetic scenes, part 2: rendering frames (textured people on a textured background)."""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np

from mot_jax.synthetic.scene import _NUM_STREAMS, _STREAM_RENDER, SceneConfig, SceneData, depth_order

# Appearance template size (height, width); resized to each box when drawn.
_TEMPLATE_HW = (128, 52)


def _random_colours(rng: np.random.Generator, k: int) -> np.ndarray:
  """[k, 3] uint8 BGR colours with well-spread hues (distinct palettes help re-identification)."""
  hue = (rng.random() + np.arange(k) / k + rng.uniform(-0.08, 0.08, k)) % 1.0
  hsv = np.stack([hue * 180.0, rng.uniform(90, 255, k), rng.uniform(70, 255, k)], axis=1)
  return cv2.cvtColor(hsv.astype(np.uint8)[None], cv2.COLOR_HSV2BGR)[0]


def _pattern(rng: np.random.Generator, hw: tuple[int, int]) -> np.ndarray:
  """A binary texture [h, w]: stripes, checks or blobs with a random frequency."""
  h, w = hw
  yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
  kind = rng.integers(0, 4)
  if kind == 0:  # stripes at a random angle
    ang = rng.choice([0.0, 0.5 * np.pi, 0.25 * np.pi, -0.25 * np.pi]) + rng.normal(0, 0.1)
    period = rng.uniform(4.0, 16.0)
    return np.sin(2 * np.pi * (xx * np.cos(ang) + yy * np.sin(ang)) / period
                  + rng.uniform(0, 2 * np.pi)) > 0
  if kind == 1:  # checks
    p = rng.uniform(5.0, 14.0)
    return ((np.floor(xx / p) + np.floor((yy + rng.uniform(0, p)) / p)) % 2) > 0
  if kind == 2:  # blobs
    k = int(rng.integers(3, 9))
    c = rng.random((k, 2)) * [w, h]
    r = rng.uniform(3.0, 10.0, k)
    d2 = (xx[None] - c[:, 0, None, None]) ** 2 + (yy[None] - c[:, 1, None, None]) ** 2
    return (d2 < (r ** 2)[:, None, None]).any(axis=0)
  return np.zeros((h, w), bool)  # plain


def _make_appearance(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
  """One pedestrian template: (BGR [th, tw, 3] uint8, silhouette mask [th, tw] bool)."""
  th, tw = _TEMPLATE_HW
  yy, xx = np.mgrid[0:th, 0:tw].astype(np.float64)
  u, v = (xx + 0.5) / tw, (yy + 0.5) / th
  head = ((u - 0.5) / 0.2) ** 2 + ((v - 0.09) / 0.085) ** 2 <= 1.0
  torso = (v >= 0.16) & (v < 0.58) & (u >= 0.06) & (u <= 0.94)
  legs = (v >= 0.56) & (((u >= 0.14) & (u <= 0.48)) | ((u >= 0.52) & (u <= 0.86)))
  mask = head | torso | legs

  pal = _random_colours(rng, 4).astype(np.float64)
  img = np.zeros((th, tw, 3))
  top = _pattern(rng, (th, tw))
  bottom = _pattern(rng, (th, tw)) if rng.random() < 0.5 else np.zeros((th, tw), bool)
  img[:] = np.where(top[..., None], pal[0], pal[1])
  img[legs & ~torso] = np.where(bottom[legs & ~torso][:, None], pal[2], pal[3])
  skin = np.array([[80, 120, 190], [60, 100, 160], [40, 70, 110], [120, 160, 220]], np.float64)
  hair = np.array([[20, 20, 20], [30, 60, 100], [150, 180, 200], [60, 60, 70]], np.float64)
  img[head] = skin[rng.integers(0, len(skin))]
  img[head & (v < 0.05 + 0.03 * rng.random())] = hair[rng.integers(0, len(hair))]
  # Horizontal shading reads as a rounded body and keeps flat patches from looking like boxes.
  shade = 0.75 + 0.25 * np.cos((u - 0.5) * np.pi)
  img = img * shade[..., None] + rng.normal(0.0, 4.0, (th, tw, 1))
  return np.clip(img, 0, 255).astype(np.uint8), mask


def _make_background(rng: np.random.Generator, config: SceneConfig, pad: tuple[int, int]):
  """World canvas [H + 2 pad_y, W + 2 pad_x, 3]: gradient sky/ground, low- and high-frequency
  noise, ground lines and a few static structures (texture for camera-motion estimation)."""
  py, px = pad
  H, W = config.height + 2 * py, config.width + 2 * px
  y_h = int(config.horizon * config.height) + py
  yy = np.arange(H, dtype=np.float64)[:, None, None]
  sky = np.array([200, 180, 150], np.float64) + rng.uniform(-30, 30, 3)
  grd = np.array([90, 110, 120], np.float64) + rng.uniform(-30, 30, 3)
  t = np.clip((yy - y_h) / max(H - y_h, 1), 0, 1)
  img = np.where(yy < y_h, sky - 40 * (yy / max(y_h, 1)), grd * (0.8 + 0.4 * t))
  img = np.broadcast_to(img, (H, W, 3)).copy()
  # Mostly-grey blotches (luminance 25, chroma 8) so the ground does not mimic clothing colours.
  low = cv2.resize(rng.uniform(-1, 1, (H // 32 + 2, W // 32 + 2, 4)).astype(np.float32), (W, H),
                   interpolation=cv2.INTER_CUBIC)
  img += 25.0 * low[..., :1] + 8.0 * low[..., 1:] + rng.normal(0.0, 6.0, (H, W, 1))
  img = np.clip(img, 0, 255).astype(np.uint8)
  base = y_h + config.height // 24
  for _ in range(int(rng.integers(6, 14))):  # buildings / street furniture above the ground
    w = int(rng.integers(max(2, W // 24), max(3, W // 5)))
    h = int(rng.integers(max(2, base // 6), max(3, base + 1)))
    x0 = int(rng.integers(0, max(1, W - w)))
    c = tuple(int(a) for a in rng.integers(40, 220, 3))
    cv2.rectangle(img, (x0, base - h), (x0 + w, base), c, -1)
  vp = (W // 2 + int(rng.integers(-W // 4, W // 4)), y_h)
  line_c = tuple(int(a) for a in (grd * 0.6).astype(int))
  for k in range(1, 9):  # paving lines, denser towards the horizon
    y = int(y_h + (H - y_h) * (k / 8.0) ** 2)
    cv2.line(img, (0, y), (W, y), line_c, 1, cv2.LINE_AA)
  for x in np.linspace(-W, 2 * W, 13):
    cv2.line(img, vp, (int(x), H), line_c, 1, cv2.LINE_AA)
  return img


def render_frames(scene: SceneData) -> Iterator[np.ndarray]:
  """Renders the frames of a simulated scene, far-to-near so nearer objects occlude.

  Args:
    scene: the output of :func:`simulate`.

  Yields:
    BGR uint8 images [height, width, 3] for frames 1..num_frames.
  """
  cfg = scene.config
  rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(_NUM_STREAMS)[_STREAM_RENDER])
  pad = (int(np.ceil(cfg.pan_amplitude[1] * cfg.height)) + 2,
         int(np.ceil(cfg.pan_amplitude[0] * cfg.width)) + 2)
  bg = _make_background(rng, cfg, pad)
  n_ids = int(scene.gt_id.max()) if len(scene.gt_id) else 0
  looks = [_make_appearance(rng) for _ in range(n_ids)]
  # Sensor noise: a few precomputed fields applied with saturating uint8 ops (cheap per frame).
  noise = [np.abs(rng.normal(0.0, 3.0, (cfg.height, cfg.width, 3))).astype(np.uint8)
           for _ in range(4)]
  picks = rng.integers(0, len(noise), (cfg.num_frames, 2))
  W, H = cfg.width, cfg.height
  for t in range(cfg.num_frames):
    ox = int(round(scene.camera_offset[t, 0])) + pad[1]
    oy = int(round(scene.camera_offset[t, 1])) + pad[0]
    frame = bg[oy:oy + H, ox:ox + W].copy()
    sl, _ = scene.frame_slice(t + 1)
    boxes, ids = scene.gt_box[sl], scene.gt_id[sl]
    for j in depth_order(boxes, ids):
      x, y, w, h = boxes[j]
      x0, y0 = int(round(x)), int(round(y))
      x1, y1 = int(round(x + w)), int(round(y + h))
      if x1 <= x0 or y1 <= y0:
        continue
      tex, mask = looks[ids[j] - 1]
      cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
      if cx1 <= cx0 or cy1 <= cy0:
        continue
      tex_r = cv2.resize(tex, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
      m_r = cv2.resize(mask.view(np.uint8), (x1 - x0, y1 - y0),
                       interpolation=cv2.INTER_NEAREST).astype(bool)
      sub_t = tex_r[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
      sub_m = m_r[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
      region = frame[cy0:cy1, cx0:cx1]
      region[sub_m] = sub_t[sub_m]
    frame = cv2.subtract(cv2.add(frame, noise[picks[t, 0]]), noise[picks[t, 1]])
    yield frame
