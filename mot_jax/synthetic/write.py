"""Synthetic scenes, part 3: writing a sequence folder in MOTChallenge layout (atomically)."""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Sequence
from pathlib import Path

import cv2

from mot_jax.data.motchallenge import write_atomic
from mot_jax.synthetic.render import render_frames
from mot_jax.synthetic.scene import SceneConfig, SceneData, simulate


def format_gt(scene: SceneData) -> str:
  """gt.txt text: frame,id,x,y,w,h,1,1,visibility (boxes 2 decimals, visibility 5)."""
  return "".join(f"{f},{i},{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},1,1,{v:.5f}\n"
                 for f, i, b, v in zip(scene.gt_frame.tolist(), scene.gt_id.tolist(),
                                       scene.gt_box.tolist(), scene.gt_visibility.tolist()))


def format_det(scene: SceneData) -> str:
  """det.txt text: frame,-1,x,y,w,h,score,-1,-1,-1 (boxes 2 decimals, score 4)."""
  return "".join(f"{f},-1,{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.4f},-1,-1,-1\n"
                 for f, b, s in zip(scene.det_frame.tolist(), scene.det_box.tolist(),
                                    scene.det_score.tolist()))


def format_det_ids(scene: SceneData) -> str:
  """det_gt_ids.txt text: for each det.txt row, in the same order, the gt id the simulated
  detector drew it from (-1 = a false positive). The identity labels behind the Siamese
  training crops (``mot_jax.data.reid``)."""
  return "".join(f"{i}\n" for i in scene.det_gt_id.tolist())


def format_seqinfo(config: SceneConfig, name: str) -> str:
  """seqinfo.ini text (no spaces around '=', like the MOTChallenge files)."""
  return (f"[Sequence]\nname={name}\nimDir=img1\nframeRate={config.frame_rate}\n"
          f"seqLength={config.num_frames}\nimWidth={config.width}\nimHeight={config.height}\n"
          f"imExt=.jpg\n")


def generate_sequence(out_dir: str | os.PathLike, config: SceneConfig = SceneConfig(),
                      name: str = "synthetic-00", *, write_images: bool = True) -> Path:
  """Simulates, renders and writes one sequence folder in MOTChallenge layout.

  Every file is written atomically. Frames left over from an earlier, longer run with the same
  name are removed so the folder always matches seqinfo.ini.

  Args:
    out_dir: parent folder; the sequence goes to ``out_dir/name``.
    config: the scene settings.
    name: sequence folder name (also ``name=`` in seqinfo.ini).
    write_images: render and write ``img1/``; False writes only the text files (fast).

  Returns:
    The sequence folder ``out_dir/name``.
  """
  seq = Path(out_dir) / name
  scene = simulate(config)
  img_dir = seq / "img1"
  if write_images:
    img_dir.mkdir(parents=True, exist_ok=True)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(config.jpeg_quality)]
    for t, frame in enumerate(render_frames(scene)):
      ok, buf = cv2.imencode(".jpg", frame, params)
      if not ok:
        raise RuntimeError(f"JPEG encoding failed for frame {t + 1} of {seq}")
      write_atomic(img_dir / f"{t + 1:06d}.jpg", buf.tobytes())
    for p in img_dir.iterdir():
      m = re.fullmatch(r"(\d{6})\.jpg", p.name)
      if m and int(m.group(1)) > config.num_frames:
        p.unlink()
  write_atomic(seq / "gt" / "gt.txt", format_gt(scene).encode())
  write_atomic(seq / "det" / "det.txt", format_det(scene).encode())
  write_atomic(seq / "det" / "det_gt_ids.txt", format_det_ids(scene).encode())
  # seqinfo.ini last: its presence means the rest of the folder is complete.
  write_atomic(seq / "seqinfo.ini", format_seqinfo(config, name).encode())
  return seq


def generate_dataset(out_dir: str | os.PathLike, seeds: Sequence[int],
                     config: SceneConfig = SceneConfig(), *, prefix: str = "synthetic",
                     write_images: bool = True) -> list[Path]:
  """Writes one sequence per seed, named ``{prefix}-00``, ``{prefix}-01``, ...

  Args:
    out_dir: parent folder.
    seeds: one seed per sequence (replaces ``config.seed``).
    config: settings shared by all sequences.
    prefix: sequence name prefix.
    write_images: see :func:`generate_sequence`.

  Returns:
    The sequence folders, in the order of ``seeds``.
  """
  return [generate_sequence(out_dir, dataclasses.replace(config, seed=int(s)),
                            f"{prefix}-{k:02d}", write_images=write_images)
          for k, s in enumerate(seeds)]
