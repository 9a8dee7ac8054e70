"""Moved to :mod:`mot_jax.crops` (image utilities sit below the data layer); kept as an alias."""

from mot_jax.crops import *  # noqa: F401,F403
from mot_jax.crops import crop_and_resize  # noqa: F401
