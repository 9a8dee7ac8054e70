"""Moved to :mod:`mot_jax.contracts` (the part records in one low module); kept as an alias."""

from mot_jax.contracts import CostTerm, Observation, SlotExtras  # noqa: F401
