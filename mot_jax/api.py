"""The online Python API: build a tracker by config name and step it frame by frame.

    import mot_jax
    tracker = mot_jax.make_tracker("kalman", overrides=["tracker.max_age=50"])
    state = tracker.init(image_size=(1920, 1080))
    for boxes_xywh, scores in my_detector(video):
      state, tracks = tracker.step(state, boxes_xywh, scores)
      # tracks.rows(): this frame's tracks as numpy rows (id, x, y, w, h, score)

With ``tracker.reference_fps`` set (the frame counts meant for a video at that rate), pass the
video's rate: ``tracker.init(image_size=(1920, 1080), frame_rate=25)``; without it ``init``
raises an InputError rather than read the counts as frames.

The names are those of ``mot-jax track --config NAME --set key=value``; stepping a sequence
through this API gives exactly what ``mot-jax track`` writes for it (tests/test_api.py).
"""

from __future__ import annotations

from collections.abc import Sequence


def make_tracker(config: str = "kalman", overrides: Sequence[str] = ()):
  """A :class:`mot_jax.tracking.tracker.Tracker` for a named config (or a .py/.json config
  file) with ``key=value`` overrides."""
  from mot_jax.config import build_tracker, load_config
  return build_tracker(load_config(config, list(overrides)))
