"""The motion models' posterior split at the gain (``report`` on the device, ``output_host`` on
the host) gives the box of ``output(update(...))``, which the tracker no longer computes for
every (slot, detection) pair."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from mot_jax.motion import lstm
from mot_jax.motion.base import posterior
from mot_jax.motion.kalman import make_kalman_motion_model
from mot_jax.motion.kalman3d import make_kalman3d_motion_model


def _states(model, boxes, steps, ctx=None):
  """Predicted states after a birth on ``boxes`` and ``steps`` coasting frames."""
  init = jax.vmap(model.init, in_axes=(None, 0, 0, None))
  pred = jax.vmap(model.predict, in_axes=(None, 0, None))
  coast = jax.vmap(model.update, in_axes=(None, 0, 0, 0, None, None))
  ones = np.ones(len(boxes), np.float32)
  s = init(model.params, boxes, ones, ctx)
  for _ in range(steps):
    if model.name == "lstm":  # its predict leaves the state as it is: coast with update
      s = coast(model.params, s, boxes, 0 * ones, False, ctx)
    s, _, _ = pred(model.params, s, ctx)
  return s


def _check(model, boxes, dets, steps, ctx=None):
  states = _states(model, boxes, steps, ctx)
  want = jax.vmap(posterior(model), in_axes=(None, 0, 0, 0, None))(
      model.params, states, dets, np.ones(len(dets), np.float32), ctx)
  rep = np.asarray(jax.vmap(model.report, in_axes=(None, 0, None))(model.params, states, ctx))
  got = model.output_host(rep, dets)
  np.testing.assert_allclose(got, np.asarray(want), rtol=2e-5, atol=2e-4)


@pytest.mark.parametrize("steps", [1, 4])
def test_kalman_2d_split_equals_posterior(steps):
  rng = np.random.default_rng(0)
  n = 200
  boxes = np.c_[rng.uniform(0, 1900, (n, 2)), rng.uniform(5, 300, (n, 2))].astype(np.float32)
  dets = (boxes * rng.uniform(0.8, 1.2, boxes.shape)).astype(np.float32)
  _check(make_kalman_motion_model(), boxes, dets, steps)


@pytest.mark.parametrize("steps", [1, 3])
def test_kalman_3d_split_equals_posterior_with_orientation_correction(steps):
  rng = np.random.default_rng(1)
  n = 300
  boxes = np.c_[rng.uniform(-20, 20, (n, 3)), rng.uniform(1, 5, (n, 3)),
                rng.uniform(-math.pi, math.pi, n)].astype(np.float32)
  dets = boxes + rng.normal(0, 0.3, boxes.shape).astype(np.float32)
  # Headings on both sides of the flip (> 90 degrees apart) and across the +-pi wrap.
  dets[:, 6] = np.concatenate([boxes[: n // 3, 6] + math.pi * rng.uniform(0.6, 1.4, n // 3),
                               np.full(n // 3, math.pi - 1e-3),
                               -boxes[2 * (n // 3):, 6]]).astype(np.float32)
  _check(make_kalman3d_motion_model(), boxes, dets, steps)


@pytest.mark.parametrize("steps", [0, 3])
@pytest.mark.slow
def test_lstm_with_a_filter_reports_the_filters_posterior(steps):
  """observe "filtered" / coast_mode "kalman": the LSTM's filtered box is its Kalman
  filter's posterior, split at the gain like the Kalman tracker's; without a filter the
  LSTM has no posterior (the tracker reports the detection or the fused box)."""
  cfg = lstm.LSTMConfig(hidden_size=8, head_hidden=0, observe="filtered", delta_norm="box")
  model = lstm.make_lstm_motion_model(lstm.init_params(cfg, jax.random.key(0)), cfg)
  rng = np.random.default_rng(2)
  n = 100
  boxes = np.c_[rng.uniform(0, 1900, (n, 2)), rng.uniform(5, 300, (n, 2))].astype(np.float32)
  dets = (boxes * rng.uniform(0.8, 1.2, boxes.shape)).astype(np.float32)
  _check(model, boxes, dets, steps, ctx=np.asarray([1920.0, 1080.0], np.float32))
  plain = lstm.LSTMConfig(hidden_size=8, head_hidden=0)
  assert lstm.make_lstm_motion_model(lstm.init_params(plain, jax.random.key(0)),
                                     plain).output_host is None
