"""mot_jax: online multi-object tracking in JAX/Flax.

Implements "Extending Multi-Object Tracking systems to better exploit appearance and 3D
information" (Ranasinghe et al.); ../shared/DESIGN.md maps the paper onto the code and
docs/design.md lists the parts. The online API is :func:`make_tracker`
(:mod:`mot_jax.api`).
"""

__version__ = "0.2.0"


def make_tracker(config: str = "kalman", overrides=()):
  """See :func:`mot_jax.api.make_tracker` (imported lazily: ``import mot_jax`` stays light)."""
  from mot_jax.api import make_tracker as _make
  return _make(config, overrides)
