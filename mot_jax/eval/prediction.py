"""Next-frame prediction on held-out gt tracklets: the LSTM against a constant-velocity Kalman.

Protocol (the paper's "single object tracking for individual tracklets", Sec. IV-B). Each
held-out tracklet b_0..b_{n-1} (consecutive frames, exact gt boxes) is fed to the predictor one
box at a time with confidence 1. Before seeing frame t (t >= 1) the predictor gives its box for
frame t from b_0..b_{t-1}:

* **avg IoU** (%): mean IoU(pred_t, b_t) over all such predictions.
* **AP@0.5**: every gt box b_t is one positive and its prediction one detection, a *hit* when
  IoU >= 0.5. Predictions are ranked by the predictor's confidence (LSTM: the product over the
  four parameters of the max anchor probability; Kalman: 1 / (1 + sqrt(S_cx + S_cy) / h) from
  its innovation covariance S, i.e. its spread), and AP is the area under the precision-recall curve with the
  VOC all-point interpolation. With one prediction per positive, AP <= hit rate (also
  reported): AP is high only if the misses are the low-confidence predictions. The paper does
  not define its AP, so its 0.96 is not directly comparable.
* **centre error** (pixels): |centre(pred_t) - centre(b_t)| one step ahead, and H = 5 steps
  ahead: after b_0..b_t the predictor coasts without observations (the LSTM on its own
  predictions with the missed flag set, the Kalman on its motion model) and predicts b_{t+H}.
* **coverage@2sd**: fraction of (cx, cy) one-step errors within twice the predicted spread
  (0.95 for a calibrated Gaussian).

A third row, "last box", predicts no motion at all: any useful model must beat it.

The Kalman predictor is the tracker's own motion model (:mod:`mot_jax.motion.kalman`, Deep
SORT's constant-velocity filter with noise proportional to the box height), run through the
same motion-model contract and the same loop as the LSTM (:func:`_model_tracks`), so "Kalman"
means the same filter here and in the tracking tables.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mot_jax.motion import kalman, lstm
from mot_jax.motion.base import MotionModel
from mot_jax.boxes import iou_elementwise
from mot_jax.data.tracklets import Tracklet

HORIZON = 5


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
  """Elementwise IoU of cxcywh boxes a [..., 4] and b [..., 4] (``boxes.iou_elementwise``)."""
  return iou_elementwise(np.asarray(a), np.asarray(b), np)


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


@functools.partial(jax.jit, static_argnums=(0, 1, 5))
def _model_tracks(fns, conf_fn, weights, boxes, image_size, horizon: int):
  """Runs a motion model's init/predict/update over tracklets (one frame = predict, update).

  Args:
    fns: the model's (init, predict, update) (static: hashed by identity); ``weights`` are
      its params.
    conf_fn: (mstate before the frame, pred_box, spread) -> [] confidence used to rank for AP.
    boxes: [N, T, 4] gt boxes; image_size [N, 2].

  Returns:
    pred1 [N, T, 4] (index t: prediction for frame t from frames < t; t = 0 is a dummy),
    spread1 [N, T, 4], conf1 [N, T], predh [N, T, 4] (index t: prediction for frame
    t + horizon - 1 from frames < t, coasting horizon - 1 frames).
  """

  init, predict, update = fns

  def one(track, size):
    ms = init(weights, track[0], jnp.float32(1.0), size)

    def coast(ms, _):
      ms, pred, _ = predict(weights, ms, size)
      return update(weights, ms, pred, jnp.float32(0.0), False, size), None

    def step(ms, box):
      far, _ = jax.lax.scan(coast, ms, None, length=horizon - 1)
      _, pred_h, _ = predict(weights, far, size)
      ms_pred, pred, spread = predict(weights, ms, size)
      conf = conf_fn(ms, pred, spread)
      ms = update(weights, ms_pred, box, jnp.float32(1.0), True, size)
      return ms, (pred, spread, conf, pred_h)

    _, out = jax.lax.scan(step, ms, track[1:])
    return jax.tree.map(lambda o: jnp.concatenate([o[:1] * 0, o]), out)

  return jax.vmap(one)(boxes, image_size)


def _spread_confidence(mstate, pred, spread):
  """1 / (1 + centre sigma / height): a sharper prediction ranks higher."""
  del mstate
  return 1.0 / (1.0 + jnp.sqrt(spread[0]**2 + spread[1]**2) / jnp.maximum(pred[3], 1e-6))


def run_model(model: MotionModel, conf_fn, tracks: list[Tracklet], horizon: int = HORIZON,
              chunk: int = 256) -> dict[str, np.ndarray]:
  """A motion model's predictions for each tracklet (padded arrays, see :func:`_model_tracks`)."""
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
    fns = (model.init, model.predict, model.update)
    res = jax.device_get(_model_tracks(fns, conf_fn, model.params, boxes, sizes, horizon))
    for k, v in zip(("pred1", "spread1", "conf1", "predh"), res):
      outs[k][idx] = v[:, :length] if t_pad >= length else np.pad(
          v, [(0, 0), (0, length - t_pad)] + [(0, 0)] * (v.ndim - 2))
  return outs


def run_lstm(params, config: lstm.LSTMConfig, tracks: list[Tracklet], horizon: int = HORIZON,
             chunk: int = 256) -> dict[str, np.ndarray]:
  """LSTM predictions, ranked by the product of the four max anchor probabilities."""
  model = lstm.make_lstm_motion_model(params, config)
  return run_model(model, _lstm_confidence(config), tracks, horizon, chunk)


@functools.lru_cache(maxsize=8)
def _lstm_confidence(config: lstm.LSTMConfig):
  def conf(mstate, pred, spread):
    del pred, spread
    return jnp.prod(lstm.decode(config, mstate.logits, mstate.reg)["conf"])
  return conf


def run_kalman(tracks: list[Tracklet], horizon: int = HORIZON,
               cfg: kalman.KalmanConfig = kalman.KalmanConfig()) -> dict[str, np.ndarray]:
  """The tracker's Kalman filter, ranked by its centre spread (see the module docstring)."""
  return run_model(kalman.make_kalman_motion_model(cfg), _spread_confidence, tracks, horizon)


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
             horizon: int = HORIZON,
             kalman_cfg: kalman.KalmanConfig = kalman.KalmanConfig()) -> dict[str, Any]:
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
        "kalman": score(tracks, run_kalman(tracks, horizon, kalman_cfg), horizon),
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
