"""The motion-model contract the tracker is written against.

A motion model is three pure functions of ONE track, which the tracker vmaps over its slots:

* ``init(params, box[4], score[], image_size[2]) -> mstate``
* ``predict(params, mstate, image_size) -> (mstate, pred_box[4], spread[4])``
* ``update(params, mstate, box[4], score[], matched[] bool, image_size) -> mstate``

Boxes are (cx, cy, w, h) in pixels; ``image_size`` is (W, H). ``spread`` is a per-parameter
standard deviation in pixels that the association may use to widen its gate. ``mstate`` is a
fixed-shape pytree, so a tracker state of T slots holds it with a leading [T] axis.

Optionally ``output(params, mstate) -> box[4]`` gives the filtered box to report after an update
(the Kalman posterior); without it the tracker reports the matched detection box.

Optionally ``update_or_init(params, mstate, box, score, matched, birth, image_size) -> mstate``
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


def update_or_init(model: MotionModel) -> Callable:
  """The model's fused update/birth function, or the default: both, then select."""
  if model.update_or_init is not None:
    return model.update_or_init

  def fn(params, mstate, box, score, matched, birth, image_size):
    upd = model.update(params, mstate, box, score, matched, image_size)
    new = model.init(params, box, score, image_size)
    return jax.tree.map(lambda n, u: jnp.where(birth, n, u), new, upd)

  return fn
