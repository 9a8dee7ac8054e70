"""Writes one synthetic MOTChallenge-layout sequence (the embedded default dataset).

  python data_prep/make_synthetic.py --out out/synthetic [--seed 0] [--frames 150]
      [--num-objects 10] [--name synthetic-00] [--moving-camera]

Writes OUT/NAME/{seqinfo.ini, img1/*.jpg, gt/gt.txt, det/det.txt}; about 1 s for the default
150 frames at 640x480 on 2 CPU cores. The same seed always gives identical files. Everything
else lives in mot_jax.synthetic.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# Runnable from a checkout without installing the package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mot_jax.synthetic import SceneConfig, generate_sequence  # noqa: E402


def main(argv: list[str] | None = None) -> Path:
  defaults = SceneConfig()
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--out", required=True, help="parent folder of the sequence")
  p.add_argument("--seed", type=int, default=defaults.seed)
  p.add_argument("--frames", type=int, default=defaults.num_frames)
  p.add_argument("--num-objects", type=int, default=defaults.num_objects)
  p.add_argument("--name", default="synthetic-00", help="sequence folder name")
  p.add_argument("--moving-camera", action="store_true", help="smooth global camera pan")
  args = p.parse_args(argv)
  config = SceneConfig(seed=args.seed, num_frames=args.frames, num_objects=args.num_objects,
                       moving_camera=args.moving_camera)
  start = time.perf_counter()
  seq = generate_sequence(args.out, config, name=args.name)
  print(f"wrote {seq} ({config.num_frames} frames, {config.width}x{config.height}) "
        f"in {time.perf_counter() - start:.1f} s")
  return seq


if __name__ == "__main__":
  main()
