"""The motion-model contract the tracker is written against.

A motion model is three pure functions of ONE track, which the tracker vmaps over its slots:

* ``init(params, box[B], score[], ctx) -> mstate``
* ``predict(params, mstate, ctx) -> (mstate, pred_box[B], spread[B])``
* ``update(params, mstate, box[B], score[], matched[] bool, ctx) -> mstate``

Boxes are in the tracker geometry's internal layout (:mod:`mot_jax.tracking.geometry`): B = 4,
(cx, cy, w, h) pixels, in 2D; B = 7, (x, y, z, h, w, l, ry) camera coordinates, in 3D.
``ctx`` is the per-sequence context the tracker was initialised with (2D: the image size
(W, H) as a [2] float32 array, which the LSTM normalises by; the Kalman filters ignore it).
``spread`` is a per-parameter standard deviation that the association may use to widen its
gate. ``mstate`` is a fixed-shape pytree, so a tracker state of T slots holds it with a leading
[T] axis. Unmatched tracks are updated with ``matched`` False (they coast on the prediction).

Optionally ``output(params, mstate) -> box[B]`` gives the filtered box after an update (the
Kalman posterior). The tracker reports it for matched tracks through the posterior *split at
its gain*, a pair that must give the same box as ``output(update(mstate, box, matched=True))``:

* ``report(params, mstate, ctx) -> r[P]``: device, per slot, on the predicted state (for the
  Kalman filters: the predicted observation and the gain of each coordinate);
* ``output_host(r [M, P], box [M, B]) -> [M, B]``: host, NumPy, the posterior box of M
  (slot, detection) pairs from their slots' ``r`` and the detections.

So a frame's tracks are known right after its association on the host, and the device computes
P numbers per slot rather than a posterior for every (slot, detection) pair. A model without
the pair reports the matched detection box.

Optionally ``update_or_init(params, mstate, box, score, matched, birth, ctx) -> mstate``
does both in one pass (``birth`` selects a fresh track on ``box``). The tracker needs both every
frame for every slot; a model whose init and update share their expensive part (the LSTM cell)
provides it so the cell runs once per slot, not twice. :func:`update_or_init` gives the default.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class MotionModel:
  """A motion model: a name, its parameters and three per-track pure functions."""
  name: str
  params: Any  # pytree passed as the first argument of init/predict/update
  init: Callable
  predict: Callable
  update: Callable
  output: Callable | None = None
  update_or_init: Callable | None = None
  report: Callable | None = None  # the posterior split at its gain (module docstring)
  output_host: Callable | None = None
  # (params, mstate, boxes [D, B], ctx) -> [D] squared Mahalanobis distance of each box to the
  # predicted observation (Deep SORT's gating distance; ``tracker.gate = "mahalanobis"``)
  mahalanobis: Callable | None = None


def update_or_init(model: MotionModel) -> Callable:
  """The model's fused update/birth function, or the default: both, then select."""
  if model.update_or_init is not None:
    return model.update_or_init

  def fn(params, mstate, box, score, matched, birth, ctx):
    upd = model.update(params, mstate, box, score, matched, ctx)
    new = model.init(params, box, score, ctx)
    return jax.tree.map(lambda n, u: jnp.where(birth, n, u), new, upd)

  return fn


def posterior(model: MotionModel) -> Callable | None:
  """``(params, mstate, box, score, ctx) -> box``: the box a track reports if it is matched to
  ``box`` (the model's ``output`` after the update), or None for models without ``output``."""
  if model.output is None:
    return None

  def fn(params, mstate, box, score, ctx):
    return model.output(params, model.update(params, mstate, box, score, True, ctx))

  return fn
