"""A sweep's sequences: MOTChallenge folders (and generated synthetic ones) or KITTI tracking
sequences, each a :class:`SeqRef` with the files its cell reads (for the cache key)."""

from __future__ import annotations

import dataclasses
import glob
import os
import shutil
import tempfile
from pathlib import Path

from mot_jax.errors import ConfigError
from mot_jax.sweep.spec import Sweep


@dataclasses.dataclass(frozen=True)
class SeqRef:
  """One sequence of a sweep.

  Attributes:
    kind: "mot", "kitti2d" or "kitti3d".
    name: the sequence's name (MOT: seqinfo's name; KITTI: "0001").
    path: the MOT sequence folder, or the KITTI root.
    group: its benchmark ("MOT17", "MOT15", "synthetic", "KITTI"), for pooled rows per group
      and the training splits.
  """
  kind: str
  name: str
  path: str
  group: str = ""

  def input_files(self) -> list[Path]:
    """The files this sequence's tracking and scoring read (frames only as a folder)."""
    if self.kind == "mot":
      p = Path(self.path)
      return [p / "seqinfo.ini", p / "det" / "det.txt", p / "gt" / "gt.txt", p / "img1"]
    from mot_jax import kitti_runner
    return kitti_runner.input_files(self.path, self.name, self.kind == "kitti3d")


def _group_of(folder: Path) -> str:
  # <data root>/<MOT17|MOT15>/train/<seq>: the benchmark is the folder two levels up.
  return folder.parent.parent.name if folder.parent.name in ("train", "test") else ""


def generate_synthetic(sweep: Sweep, workdir: Path) -> list[Path]:
  """Generates the sweep's synthetic sequences into ``workdir/data`` (each once: a folder is
  written whole into a temporary folder and renamed; an existing one is reused)."""
  from mot_jax import synthetic
  out = []
  for s in sweep.synthetic:
    final = workdir / "data" / s.name
    if not (final / "seqinfo.ini").is_file():
      try:
        cfg = synthetic.SceneConfig(**dict(s.scene))
      except TypeError as e:
        raise ConfigError(f"sweep {sweep.name!r}: synthetic {s.name!r}: {e}") from None
      final.parent.mkdir(parents=True, exist_ok=True)
      tmp = Path(tempfile.mkdtemp(prefix=f".{s.name}-", dir=final.parent))
      try:
        synthetic.generate_sequence(tmp, cfg, name=s.name)
        if final.exists():
          shutil.rmtree(final)
        os.rename(tmp / s.name, final)
      finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out.append(final)
  return out


def resolve(sweep: Sweep, data_root: Path | None, workdir: Path) -> list[SeqRef]:
  """The sweep's sequences, checked (each folder or KITTI sequence exists with its files)."""
  from mot_jax import runner
  if sweep.kind == "train":
    return []
  if sweep.kind == "mot":
    folders = []
    for pattern in sweep.sequences:
      base = Path(pattern)
      if not base.is_absolute():
        if data_root is None:
          raise ConfigError(f"sweep {sweep.name!r}: sequence {pattern!r} is relative to the "
                            f"data root, and there is none (--data-root or MOT_JAX_DATA)")
        base = data_root / base
      hits = sorted(glob.glob(str(base))) if glob.has_magic(str(base)) else [str(base)]
      if not hits:
        raise ConfigError(f"sweep {sweep.name!r}: no sequence folder matches {base}")
      folders += [Path(h) for h in hits]
    synth = generate_synthetic(sweep, workdir)
    seqs = runner.load_sequences(folders + synth, need_gt=True)
    refs = [SeqRef("mot", s.name, str(Path(s.root).resolve()), _group_of(Path(s.root)))
            for s in seqs[:len(folders)]]
    refs += [SeqRef("mot", s.name, str(Path(s.root).resolve()), "synthetic")
             for s in seqs[len(folders):]]
  else:
    from mot_jax import kitti_runner
    root = Path(sweep.kitti_root)
    if not root.is_absolute() and data_root is not None:
      root = data_root / root
    root = kitti_runner.check_root(root)
    names = []
    for s in sweep.sequences:
      names += kitti_runner.parse_seqs(root, s)
    three_d = sweep.kind == "kitti3d"
    kitti_runner.check_inputs(root, names, three_d)
    refs = [SeqRef(sweep.kind, n, str(root.resolve()), "KITTI") for n in names]
  names = [r.name for r in refs]
  dup = sorted({n for n in names if names.count(n) > 1})
  if dup:
    raise ConfigError(f"sweep {sweep.name!r}: sequence {dup[0]!r} is given twice")
  if not refs:
    raise ConfigError(f"sweep {sweep.name!r}: no sequences")
  return refs
