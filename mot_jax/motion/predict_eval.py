"""Next-frame prediction on held-out gt tracklets: the LSTM against a constant-velocity Kalman.

Protocol (the paper's "single object tracking for individual tracklets", Sec. IV-B). Each
held-out tracklet b_0..b_{n-1} (consecutive frames, exact gt boxes) is fed to the predictor one
box at a time with confidence 1. Before seeing frame t (t >= 1) the predictor gives its box for
frame t from b_0..b_{t-1}:

* **avg IoU** (%): mean IoU(pred_t, b_t) over all such predictions.
* **AP@0.5**: every gt box b_t is one positive and its prediction one detection, a *hit* when
  IoU >= 0.5. Predictions are ranked by the predictor's confidence (LSTM: the product over the
  four parameters of the max anchor probability; Kalman: 1 / (1 + sqrt(S_cx + S_cy) / h) from
  its innovation covariance S), and AP is the area under the precision-recall curve with the
  VOC all-point interpolation. With one prediction per positive, AP <= hit rate (also
  reported): AP is high only if the misses are the low-confidence predictions. The paper does
  not define its AP, so its 0.96 is not directly comparable.
* **centre error** (pixels): |centre(pred_t) - centre(b_t)| one step ahead, and H = 5 steps
  ahead: after b_0..b_t the predictor coasts without observations (the LSTM on its own
  predictions with the missed flag set, the Kalman on its motion model) and predicts b_{t+H}.
* **coverage@2sd**: fraction of (cx, cy) one-step errors within twice the predicted spread
  (0.95 for a calibrated Gaussian).

A third row, "last box", predicts no motion at all: any useful model must beat it.

The Kalman predictor is the SORT / Deep SORT constant-velocity model on (cx, cy, w, h) with
process and measurement noise proportional to the box height (Deep SORT's weights 1/20 for
position and 1/160 for velocity); it is written here in NumPy, independent of the tracker's
Kalman motion model, so the comparison does not depend on it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.motion import lstm
from mot_jax.motion.tracklets import Tracklet

HORIZON = 5


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
  """Deep SORT's noise weights (relative to the box height)."""
  std_weight_position: float = 1.0 / 20
  std_weight_velocity: float = 1.0 / 160


class KalmanPredictor:
  """Batched constant-velocity Kalman filter on (cx, cy, w, h), state [N, 8], NumPy.

  Noise standard deviations are proportional to the current box height h, as in Deep SORT
  (which filters (cx, cy, aspect, h); here the width has the same h-proportional noise).
  """

  def __init__(self, cfg: KalmanConfig = KalmanConfig()):
    self.cfg = cfg
    self.F = np.eye(8)
    self.F[:4, 4:] = np.eye(4)
    self.H = np.eye(4, 8)

  def initiate(self, boxes: np.ndarray):
    """boxes [N, 4] -> (mean [N, 8], cov [N, 8, 8])."""
    n = len(boxes)
    h = boxes[:, 3:4]
    std = np.concatenate([2 * self.cfg.std_weight_position * h * np.ones((n, 4)),
                          10 * self.cfg.std_weight_velocity * h * np.ones((n, 4))], axis=1)
    mean = np.concatenate([boxes, np.zeros((n, 4))], axis=1)
    return mean, _diag(np.square(std))

  def predict(self, mean, cov):
    h = mean[:, 3:4]
    n = len(mean)
    std = np.concatenate([self.cfg.std_weight_position * h * np.ones((n, 4)),
                          self.cfg.std_weight_velocity * h * np.ones((n, 4))], axis=1)
    mean = mean @ self.F.T
    cov = self.F @ cov @ self.F.T + _diag(np.square(std))
    return mean, cov

  def project(self, mean, cov):
    """Predicted measurement (box [N, 4]) and innovation covariance S [N, 4, 4]."""
    h = mean[:, 3:4]
    r = np.square(self.cfg.std_weight_position * h * np.ones((len(mean), 4)))
    return mean[:, :4], cov[:, :4, :4] + _diag(r)

  def update(self, mean, cov, boxes, mask):
    """Kalman update with boxes [N, 4] where mask [N] (others unchanged)."""
    z, s = self.project(mean, cov)
    pht = cov[:, :, :4]  # P H^T
    gain = np.linalg.solve(s, np.swapaxes(pht, 1, 2))  # S^-1 H P -> [N, 4, 8]
    gain = np.swapaxes(gain, 1, 2)  # [N, 8, 4]
    new_mean = mean + np.einsum("nij,nj->ni", gain, boxes - z)
    new_cov = cov - gain @ s @ np.swapaxes(gain, 1, 2)
    m = mask[:, None]
    return np.where(m, new_mean, mean), np.where(m[:, :, None], new_cov, cov)


def _diag(v):
  return v[:, :, None] * np.eye(v.shape[1])[None]


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
  """Elementwise IoU of cxcywh boxes a [..., 4] and b [..., 4]."""
  lo = np.maximum(a[..., :2] - a[..., 2:] / 2, b[..., :2] - b[..., 2:] / 2)
  hi = np.minimum(a[..., :2] + a[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2)
  inter = np.prod(np.clip(hi - lo, 0, None), axis=-1)
  union = np.prod(a[..., 2:], -1) + np.prod(b[..., 2:], -1) - inter
  return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def average_precision(conf: np.ndarray, hit: np.ndarray) -> float:
  """VOC all-point AP when every one of the len(hit) predictions has its own positive."""
  n = len(hit)
  if n == 0:
    return float("nan")
  order = np.argsort(-conf, kind="stable")
  h = hit[order].astype(np.float64)
  tp = np.cumsum(h)
  precision = tp / np.arange(1, n + 1)
  envelope = np.maximum.accumulate(precision[::-1])[::-1]
  return float(np.sum(envelope * h) / n)


def _pad(tracks: list[Tracklet], length: int):
  boxes = np.zeros((len(tracks), length, 4), np.float32)
  valid = np.zeros((len(tracks), length), bool)
  for i, tr in enumerate(tracks):
    n = len(tr.boxes)
    boxes[i, :n] = tr.boxes
    boxes[i, n:] = tr.boxes[-1]
    valid[i, :n] = True
  sizes = np.asarray([tr.image_size for tr in tracks], np.float32)
  return boxes, valid, sizes


@functools.partial(jax.jit, static_argnums=(0, 4))
def _lstm_tracks(config: lstm.LSTMConfig, params, boxes, image_size, horizon: int):
  """Runs the tracker-facing init/predict/update over tracklets.

  Args:
    boxes: [N, T, 4] gt boxes; image_size [N, 2].

  Returns:
    pred1 [N, T, 4] (index t: prediction for frame t from frames < t; t = 0 is a dummy),
    spread1 [N, T, 4], conf1 [N, T], predh [N, T, 4] (index t: prediction for frame
    t + horizon - 1 from frames < t, coasting horizon - 1 frames).
  """
  model = lstm.make_lstm_motion_model(params, config)
  weights = model.params  # packed once

  def one(track, size):
    ms = model.init(weights, track[0], jnp.float32(1.0), size)

    def coast(ms, _):
      ms = model.update(weights, ms, jnp.zeros(4), jnp.float32(0.0), False, size)
      return ms, None

    def step(ms, box):
      _, pred, spread = model.predict(weights, ms, size)
      conf = jnp.prod(lstm.decode(config, ms.logits, ms.reg)["conf"])
      far, _ = jax.lax.scan(coast, ms, None, length=horizon - 1)
      _, pred_h, _ = model.predict(weights, far, size)
      ms = model.update(weights, ms, box, jnp.float32(1.0), True, size)
      return ms, (pred, spread, conf, pred_h)

    _, out = jax.lax.scan(step, ms, track[1:])
    return jax.tree.map(lambda o: jnp.concatenate([o[:1] * 0, o]), out)

  return jax.vmap(one)(boxes, image_size)


def run_lstm(params, config: lstm.LSTMConfig, tracks: list[Tracklet], horizon: int = HORIZON,
             chunk: int = 256) -> dict[str, np.ndarray]:
  """LSTM predictions for each tracklet (padded arrays, see :func:`_lstm_tracks`)."""
  length = max(len(t.boxes) for t in tracks)
  order = np.argsort([len(t.boxes) for t in tracks], kind="stable")
  outs = {k: np.zeros((len(tracks), length) + s, np.float32)
          for k, s in (("pred1", (4,)), ("spread1", (4,)), ("conf1", ()), ("predh", (4,)))}
  for start in range(0, len(tracks), chunk):
    idx = order[start:start + chunk]
    sub = [tracks[i] for i in idx]
    # Pad to a multiple of 64 frames so that chunks share compilations.
    t_pad = int(np.ceil(max(len(t.boxes) for t in sub) / 64) * 64)
    boxes, _, sizes = _pad(sub, t_pad)
    res = jax.device_get(_lstm_tracks(config, params, boxes, sizes, horizon))
    for k, v in zip(("pred1", "spread1", "conf1", "predh"), res):
      outs[k][idx] = v[:, :length] if t_pad >= length else np.pad(
          v, [(0, 0), (0, length - t_pad)] + [(0, 0)] * (v.ndim - 2))
  return outs


def run_kalman(tracks: list[Tracklet], horizon: int = HORIZON,
               cfg: KalmanConfig = KalmanConfig()) -> dict[str, np.ndarray]:
  """Kalman predictions in the same layout as :func:`run_lstm`."""
  kf = KalmanPredictor(cfg)
  length = max(len(t.boxes) for t in tracks)
  boxes, valid, _ = _pad(tracks, length)
  boxes = boxes.astype(np.float64)
  n = len(tracks)
  pred1 = np.zeros((n, length, 4))
  spread1 = np.zeros((n, length, 4))
  conf1 = np.zeros((n, length))
  predh = np.zeros((n, length, 4))
  mean, cov = kf.initiate(boxes[:, 0])
  for t in range(1, length):
    m, c = kf.predict(mean, cov)
    z, s = kf.project(m, c)
    pred1[:, t], spread1[:, t] = z, np.sqrt(np.diagonal(s, axis1=1, axis2=2))
    conf1[:, t] = 1.0 / (1.0 + np.sqrt(s[:, 0, 0] + s[:, 1, 1]) / np.maximum(z[:, 3], 1e-6))
    mh, ch = m, c
    for _ in range(horizon - 1):
      mh, ch = kf.predict(mh, ch)
    predh[:, t] = mh[:, :4]
    mean, cov = kf.update(m, c, boxes[:, t], valid[:, t])
  return {"pred1": pred1, "spread1": spread1, "conf1": conf1, "predh": predh}


def run_last_box(tracks: list[Tracklet], horizon: int = HORIZON) -> dict[str, np.ndarray]:
  """The no-motion predictor: next box = last observed box (confidence 1, spread 0)."""
  length = max(len(t.boxes) for t in tracks)
  boxes, _, _ = _pad(tracks, length)
  prev = np.concatenate([boxes[:, :1], boxes[:, :-1]], axis=1)
  return {"pred1": prev, "spread1": np.zeros_like(prev), "conf1": np.ones(prev.shape[:2]),
          "predh": prev}


def score(tracks: list[Tracklet], out: dict[str, np.ndarray],
          horizon: int = HORIZON) -> dict[str, float]:
  """The metrics of one predictor's outputs on tracklets (see the module docstring)."""
  length = out["pred1"].shape[1]
  boxes, valid, _ = _pad(tracks, length)
  boxes = boxes.astype(np.float64)
  t = np.arange(length)[None, :]
  m1 = valid & (t >= 1)
  pred1 = out["pred1"].astype(np.float64)
  iou = box_iou(pred1, boxes)[m1]
  conf = out["conf1"][m1]
  err1 = np.linalg.norm(pred1[..., :2] - boxes[..., :2], axis=-1)[m1]
  z = np.abs(pred1[..., :2] - boxes[..., :2]) / np.maximum(out["spread1"][..., :2], 1e-9)
  cover = np.mean(z[m1] <= 2.0)
  # predh[:, t] targets frame t + horizon - 1.
  shift = horizon - 1
  target_h = boxes[:, shift:]
  mh = (valid[:, shift:] & (t[:, :length - shift] >= 1))
  predh = out["predh"][:, :length - shift].astype(np.float64)
  errh = np.linalg.norm(predh[..., :2] - target_h[..., :2], axis=-1)[mh]
  iouh = box_iou(predh, target_h)[mh]
  hit = iou >= 0.5
  return {"n": int(m1.sum()), "avg_iou": float(100 * iou.mean()),
          "ap50": average_precision(conf, hit), "hit50": float(hit.mean()),
          "center_err_1": float(err1.mean()), "center_err_1_median": float(np.median(err1)),
          f"n_{horizon}": int(mh.sum()), f"center_err_{horizon}": float(errh.mean()),
          f"center_err_{horizon}_median": float(np.median(errh)),
          f"avg_iou_{horizon}": float(100 * iouh.mean()), "coverage_2sd": float(cover)}


def evaluate(params, config: lstm.LSTMConfig, tracks_by_source: dict[str, list[Tracklet]],
             horizon: int = HORIZON, kalman: KalmanConfig = KalmanConfig()) -> dict[str, Any]:
  """{source: {"lstm": metrics, "kalman": metrics, "last_box": metrics}} on the same tracklets.

  Tracklets shorter than 2 frames give no prediction and are skipped.
  """
  results = {}
  for source, tracks in tracks_by_source.items():
    tracks = [t for t in tracks if len(t.boxes) >= 2]
    if not tracks:
      continue
    results[source] = {
        "lstm": score(tracks, run_lstm(params, config, tracks, horizon), horizon),
        "kalman": score(tracks, run_kalman(tracks, horizon, kalman), horizon),
        "last_box": score(tracks, run_last_box(tracks, horizon), horizon),
        "tracklets": len(tracks)}
  return results


def markdown_table(results: dict[str, Any], horizon: int = HORIZON) -> str:
  """The evaluation as one markdown table (rows: source x predictor)."""
  head = ("| held-out set | predictor | predictions | avg IoU (%) | AP@0.5 | hit@0.5 | "
          f"centre err 1-step (px) | centre err {horizon}-step (px) | IoU {horizon}-step (%) | "
          "coverage 2sd |")
  lines = [head, "|" + "---|" * (head.count("|") - 1)]
  for source, res in results.items():
    for name in ("lstm", "kalman", "last_box"):
      m = res[name]
      lines.append(f"| {source} ({res['tracklets']} tracklets) | {name} | {m['n']} | "
                   f"{m['avg_iou']:.2f} | {m['ap50']:.3f} | {m['hit50']:.3f} | "
                   f"{m['center_err_1']:.2f} | {m[f'center_err_{horizon}']:.2f} | "
                   f"{m[f'avg_iou_{horizon}']:.2f} | {m['coverage_2sd']:.3f} |")
  return "\n".join(lines)
