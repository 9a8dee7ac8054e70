"""Hybrid-SORT's height-modulated IoU and BoostTrack's shape term (issue 21, item 3) on
constructed boxes: hand-computed values, and a frame where the height decides the match."""

from __future__ import annotations

import numpy as np
import pytest

from mot_jax import boxes as bx
from mot_jax.config import build_tracker, load_config
from mot_jax.costs import hmiou, shape
from mot_jax.errors import ConfigError


def _c(*xywh):
  return bx.xywh_to_cxcywh(np.asarray(xywh, np.float64).reshape(-1, 4))


def test_height_modulated_iou_by_hand():
  a = _c(0, 0, 10, 20)
  b = _c([0, 10, 10, 20], [0, 0, 10, 20], [50, 0, 10, 20], [5, 0, 10, 20])
  # b0: IoU 100 / 300, heights [0, 20] and [10, 30] overlap 10 of 30; b1 the same box;
  # b2 no overlap (its heights agree: HIoU 1, IoU 0); b3 shifted in x: HIoU 1, IoU 50 / 150
  np.testing.assert_allclose(hmiou.height_iou(a, b, np), [[1 / 3, 1, 1, 1]])
  np.testing.assert_allclose(hmiou.hmiou_matrix(a, b, np), [[1 / 9, 1, 0, 1 / 3]])


def test_shape_distance_by_hand():
  a = _c(0, 0, 10, 20)
  b = _c([100, 100, 10, 20], [0, 0, 20, 20], [0, 0, 5, 40])
  np.testing.assert_allclose(shape.shape_distance(a, b, np),
                             [[0.0, 1 - np.exp(-0.5), 1 - np.exp(-(0.5 + 0.5))]])


def test_height_decides_a_match_that_iou_gets_wrong():
  """A tall person (near) and a short one (farther, to the right); in the last frame only one
  detection, the short person grown wider, left of where they were. Its IoU with the tall
  track's prediction (0.43) beats its IoU with the short track's (0.33), so plain IoU hands it
  the tall person's identity; their heights disagree (HMIoU 0.21, outside the gate), the short
  track's agree (HMIoU 0.33), so HMIoU keeps the short person's."""
  tall, short, grown = [100.0, 100.0, 60.0, 160.0], [150.0, 180.0, 40.0, 80.0], \
      [100.0, 180.0, 80.0, 80.0]
  iou = bx.iou_matrix(_c(tall, short), _c(grown), np)[:, 0]
  hm = hmiou.hmiou_matrix(_c(tall, short), _c(grown), np)[:, 0]
  np.testing.assert_allclose(iou, [3 / 7, 1 / 3])
  np.testing.assert_allclose(hm, [3 / 14, 1 / 3])
  frames = [(np.array([tall, short]), np.array([0.9, 0.9]))] * 4
  frames.append((np.array([grown]), np.array([0.9])))

  def last_ids(over):
    tr = build_tracker(load_config("kalman", ["tracker.n_init=1"] + over))
    state = tr.init((640, 480))
    for boxes, scores in frames:
      state, t = tr.step(state, boxes, scores)
    return t.ids.tolist()
  assert last_ids([]) == [1]  # the tall person's identity
  assert last_ids(["stages.cascade.cost=hmiou", "stages.cascade.gates=(\"hmiou\",)"]) == [2]


def test_hmiou_gate_is_validated():
  with pytest.raises(ConfigError, match="hmiou.gate"):
    load_config("kalman", ["stages.cascade.cost=hmiou", "stages.cascade.gates=(\"hmiou\",)",
                           "hmiou.gate=0"])
