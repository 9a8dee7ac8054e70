"""Readers and writers for MOTChallenge, KITTI tracking and the synthetic scenes."""

from __future__ import annotations

import os
from pathlib import Path


def resolve_data_root(data_root: str | os.PathLike | None = None) -> Path:
  """``data_root``, else ``$MOT_JAX_DATA``, else ``../shared/data`` beside the project.

  Raises:
    FileNotFoundError: naming the folder, when it does not exist.
  """
  if data_root is None:
    data_root = os.environ.get("MOT_JAX_DATA")
  if data_root is None:
    data_root = Path(__file__).resolve().parents[3] / "shared" / "data"
  root = Path(data_root)
  if not root.is_dir():
    raise FileNotFoundError(f"data root {root} does not exist (pass --data-root or set "
                            "MOT_JAX_DATA)")
  return root
