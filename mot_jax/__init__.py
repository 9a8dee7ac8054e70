"""mot_jax: online multi-object tracking in JAX/Flax.

Implements "Extending Multi-Object Tracking systems to better exploit appearance and 3D
information" (Ranasinghe et al.): an LSTM anchor motion model, Siamese appearance similarity,
IoU-gated Hungarian association with Deep SORT's lifecycle, occlusion-aware template update,
and a 3D BEV extension. See ../shared/DESIGN.md for the map from the paper onto the code.
"""

__version__ = "0.1.0"
