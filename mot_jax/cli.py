"""`mot-jax`: track MOTChallenge sequences, evaluate and draw results, run the synthetic demo.

  mot-jax track SEQ_DIR [SEQ_DIR ...] --out OUT_DIR [--config NAME_OR_FILE] [--set k=v ...]
                [--workers N] [--no-pin] [--no-progress] [--render FILE.mp4|FILE.jpg]
  mot-jax track VIDEO|SEQ_DIR ... --detector hog [--detector-set k=v ...] --out OUT_DIR [...]
  mot-jax eval --gt SEQ_DIR [SEQ_DIR ...] --results OUT_DIR [--json FILE] [--allow-missing]
  mot-jax track --kitti-root ROOT [--seqs 0001,0006|val] --out OUT_DIR [--config kalman|lstm]
  mot-jax eval --kitti-root ROOT [--seqs ...] --results OUT_DIR [--json FILE]
  mot-jax track3d --kitti-root ROOT [--seqs ...] --out OUT_DIR [--config kalman3d|bev_lstm]
  mot-jax eval3d --kitti-root ROOT [--seqs ...] --results OUT_DIR [--json FILE]
  mot-jax render SEQ_DIR --results OUT_DIR_OR_FILE --out FILE.mp4|FILE.jpg [--max-frames N]
                 [--first-frame K]
  mot-jax demo [--out DIR] [--seed N]
  mot-jax sweep DEFINITION.py|.json --out DIR [--workers N | --ray auto|ADDRESS]
  mot-jax sweep SEQ_DIR ... --out DIR [--configs NAME ...] [--grid KEY=V1,V2 ...]
                [--folds loso|K] [--metric HOTA] [--reference ENTRY]
  mot-jax config show [NAME_OR_FILE] [--set k=v ...]
  mot-jax --version

Every subcommand takes ``--debug``. A failure prints one line ``mot-jax CMD: error: ...`` and
exits with code 2 (``--debug`` adds the traceback); see :func:`mot_jax.errors.run_reported`.
The entry points stay thin: one function per subcommand that calls :mod:`mot_jax.runner`.
"""

from __future__ import annotations

import argparse
import sys

from mot_jax import __version__
from mot_jax.errors import InputError, run_reported


def _add_config_args(p: argparse.ArgumentParser, default: str | None = "kalman",
                     help: str = "kalman (default), lstm, lstm_appearance, or a .py/.json "
                                 "file") -> None:
  p.add_argument("--config", default=default, metavar="NAME_OR_FILE", help=help)
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="override a config field, e.g. --set tracker.max_age=50 (repeatable; "
                      "`mot-jax config show` lists the keys)")


def _parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="mot-jax", description=__doc__.split("\n\n")[0])
  p.add_argument("--version", action="version", version=f"mot-jax {__version__}")
  common = argparse.ArgumentParser(add_help=False)
  common.add_argument("--debug", action="store_true",
                      help="on an error, also print the Python traceback")
  common.add_argument("--no-compile-cache", action="store_true",
                      help="do not use JAX's persistent compilation cache (default: "
                           "~/.cache/mot_jax/jax_cache; also off with MOT_JAX_NO_COMPILE_CACHE=1)")
  sub = p.add_subparsers(dest="command", required=True)

  t = sub.add_parser("track", parents=[common],
                     help="track MOTChallenge sequence folders (or KITTI with --kitti-root)")
  t.add_argument("seqs", nargs="*", metavar="SEQ_DIR",
                 help="MOTChallenge sequence folders (with --detector, also video files)")
  t.add_argument("--out", required=True, metavar="OUT_DIR")
  _add_kitti_args(t, required=False)
  # The default is the protocol's choice for the data: kalman for MOTChallenge folders,
  # kitti2d (cross-validated on the 19 KITTI sequences) with --kitti-root.
  _add_config_args(t, None, "kalman (default), kitti2d (the default with --kitti-root), lstm, "
                            "lstm_appearance, or a .py/.json file")
  t.add_argument("--workers", type=int, default=1, help="parallel worker processes (>= 1)")
  t.add_argument("--no-pin", action="store_true",
                 help="do not pin each tracking process to one CPU core (see README, Speed)")
  t.add_argument("--no-progress", action="store_true", help="no progress bars")
  t.add_argument("--detector", default=None, metavar="NAME",
                 help="hog: detect people in every frame (OpenCV's HOG people detector, "
                      "mot_jax.detectors) instead of reading det/det.txt; writes "
                      "OUT_DIR/<name>/det/det.txt")
  t.add_argument("--detector-set", action="append", default=[], metavar="KEY=VALUE",
                 help="a detector setting, e.g. --detector-set min_height=48 (repeatable; "
                      "mot_jax.detectors.HogConfig lists them)")
  t.add_argument("--render", metavar="FILE",
                 help="then draw the tracks of the (one) sequence: .mp4 (H.264) or .jpg/.png")
  t.set_defaults(run=_track)

  e = sub.add_parser("eval", parents=[common], help="score result files against ground truth")
  e.add_argument("--gt", nargs="+", metavar="SEQ_DIR")
  _add_kitti_args(e, required=False)
  e.add_argument("--results", required=True, metavar="OUT_DIR")
  e.add_argument("--json", metavar="FILE", help="also write all metrics as JSON")
  e.add_argument("--allow-missing", action="store_true",
                 help="score a sequence without a result file as empty (default: an error)")
  e.set_defaults(run=_eval)

  t3 = sub.add_parser("track3d", parents=[common],
                      help="track KITTI sequences in 3D on the PointRCNN detections")
  _add_kitti_args(t3, required=True)
  t3.add_argument("--out", required=True, metavar="OUT_DIR")
  t3.add_argument("--config", default="kalman3d", metavar="NAME_OR_FILE",
                  help="kalman3d (default), bev_lstm, or a .py/.json file")
  t3.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  t3.add_argument("--no-pin", action="store_true", help="do not pin to one CPU core")
  t3.set_defaults(run=_track3d)

  e3 = sub.add_parser("eval3d", parents=[common],
                      help="KITTI 3D tracking metrics (AB3DMOT's sAMOTA, AMOTA, MOTA, ...)")
  _add_kitti_args(e3, required=True)
  e3.add_argument("--results", required=True, metavar="OUT_DIR")
  e3.add_argument("--json", metavar="FILE", help="also write all metrics as JSON")
  e3.add_argument("--allow-missing", action="store_true",
                  help="score a sequence without a result file as empty (default: an error)")
  e3.set_defaults(run=_eval3d)

  r = sub.add_parser("render", parents=[common],
                     help="draw a result file's tracks: H.264 .mp4 video or .jpg contact sheet")
  r.add_argument("seq", metavar="SEQ_DIR")
  r.add_argument("--results", required=True, metavar="OUT_DIR_OR_FILE",
                 help="the folder `track` wrote (its <sequence>.txt is used) or a result file")
  r.add_argument("--out", required=True, metavar="FILE",
                 help=".mp4 (H.264, plays in browsers) or .jpg/.png (contact sheet)")
  r.add_argument("--max-frames", type=int, default=None, metavar="N",
                 help="draw only the first N frames")
  r.add_argument("--first-frame", type=int, default=1, metavar="K",
                 help="start at frame K (default 1)")
  r.add_argument("--no-progress", action="store_true", help="no progress bar")
  r.set_defaults(run=_render)

  d = sub.add_parser("demo", parents=[common],
                     help="generate a synthetic scene, track, evaluate, render")
  d.add_argument("--out", default="runs/demo", metavar="DIR")
  d.add_argument("--seed", type=int, default=0)
  _add_config_args(d)
  d.set_defaults(run=_demo)

  w = sub.add_parser("sweep", parents=[common],
                     help="a grid of configs and overrides over sequences, cached, with folds")
  w.add_argument("inputs", nargs="*", metavar="DEFINITION|SEQ_DIR",
                 help="a sweep definition (.py/.json, e.g. experiments/sweeps/cv_2d.py) or "
                      "MOTChallenge sequence folders")
  w.add_argument("--out", required=True, metavar="DIR", help="sweep.md, sweep.json, sweep.png")
  w.add_argument("--workdir", metavar="DIR", help="the cell cache (default OUT/cache)")
  w.add_argument("--configs", nargs="+", default=[], metavar="NAME_OR_FILE",
                 help="configs of a command-line grid (default kalman)")
  w.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                 help="a swept key and its values (repeatable: the grid is the product)")
  w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="an override every entry of a command-line grid carries")
  _add_kitti_args(w, required=False)
  w.add_argument("--3d", dest="three_d", action="store_true",
                 help="with --kitti-root: track in 3D on PointRCNN (default 2D on RRC)")
  w.add_argument("--folds", metavar="none|loso|K",
                 help="selection inside folds: leave one sequence out or K folds by sequence")
  w.add_argument("--metric", help="the selection metric (HOTA; KITTI car.HOTA, car.sAMOTA)")
  w.add_argument("--reference", metavar="ENTRY", help="the entry differences are taken against")
  w.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  w.add_argument("--workers", type=int, default=1, help="local worker processes (>= 1)")
  w.add_argument("--ray", metavar="auto|ADDRESS",
                 help="run the cells on a Ray cluster (the optional extra: pip install "
                      "'mot_jax[ray]')")
  w.add_argument("--no-pin", action="store_true", help="do not pin workers to their own cores")
  w.add_argument("--no-progress", action="store_true", help="no progress bar")
  w.set_defaults(run=_sweep)

  c = sub.add_parser("config", parents=[common], help="show a tracker config's keys and values")
  c.add_argument("action", choices=["show"])
  c.add_argument("name", nargs="?", default="kalman", metavar="NAME_OR_FILE",
                 help="kalman (default), lstm, or a .py/.json file")
  c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  c.set_defaults(run=_config)
  return p


def _add_kitti_args(p: argparse.ArgumentParser, required: bool) -> None:
  p.add_argument("--kitti-root", required=required, metavar="ROOT",
                 help="a KITTI folder (tracking/training/{calib,label_02}, detections/...)")
  p.add_argument("--seqs", dest="kitti_seqs", default="val", metavar="LIST",
                 help="KITTI sequences: 0001,0006 or a seqmap name (val, train); default val")


def _track(args) -> None:
  if args.kitti_root:
    if args.seqs:
      raise InputError("give either SEQ_DIRs or --kitti-root, not both")
    if args.detector or args.render:
      raise InputError("--detector and --render apply to SEQ_DIRs and videos, not --kitti-root")
    if args.workers != 1:
      raise InputError("--workers applies to SEQ_DIRs; KITTI sequences are tracked in one "
                       "process")
    from mot_jax import kitti_runner
    kitti_runner.track_command(args.kitti_root, args.kitti_seqs, args.out,
                               args.config or "kitti2d", args.set, three_d=False,
                               pin=not args.no_pin)
    return
  if not args.seqs:
    raise InputError("expected SEQ_DIR arguments (or --kitti-root ROOT --seqs LIST)")
  from mot_jax import runner
  if args.detector_set and not args.detector:
    raise InputError("--detector-set needs --detector")
  runner.detect_track_command(args.seqs, args.out, args.detector, args.detector_set,
                              args.config or "kalman", args.set, render=args.render,
                              workers=args.workers,
                              pin=not args.no_pin, progress=not args.no_progress)


def _track3d(args) -> None:
  from mot_jax import kitti_runner
  kitti_runner.track_command(args.kitti_root, args.kitti_seqs, args.out, args.config, args.set,
                             three_d=True, pin=not args.no_pin)


def _eval(args) -> None:
  if args.kitti_root:
    if args.gt:
      raise InputError("give either --gt SEQ_DIRs or --kitti-root, not both")
    from mot_jax import kitti_runner
    kitti_runner.eval_command(args.kitti_root, args.kitti_seqs, args.results, args.json,
                              three_d=False, allow_missing=args.allow_missing)
    return
  if not args.gt:
    raise InputError("expected --gt SEQ_DIR ... (or --kitti-root ROOT --seqs LIST)")
  from mot_jax import runner
  runner.eval_command(args.gt, args.results, args.json, allow_missing=args.allow_missing)


def _eval3d(args) -> None:
  from mot_jax import kitti_runner
  kitti_runner.eval_command(args.kitti_root, args.kitti_seqs, args.results, args.json,
                            three_d=True, allow_missing=args.allow_missing)


def _render(args) -> None:
  from mot_jax import runner
  runner.render_command(args.seq, args.results, args.out, max_frames=args.max_frames,
                        first_frame=args.first_frame, progress=not args.no_progress)


def _demo(args) -> None:
  from mot_jax import runner
  runner.demo_command(args.out, args.seed, args.config, args.set)


def _sweep(args) -> None:
  from mot_jax.sweep.run import sweep_command
  definition = None
  seqs = list(args.inputs)
  if seqs and seqs[0].endswith((".py", ".json")):
    definition = seqs.pop(0)
  sweep_command(definition, seqs, args.out, workdir=args.workdir, configs=args.configs,
                grid=args.grid, overrides=args.set, kitti_root=args.kitti_root,
                kitti_seqs=args.kitti_seqs, three_d=args.three_d, folds=args.folds,
                metric=args.metric, reference=args.reference, data_root=args.data_root,
                workers=args.workers, ray=args.ray, pin=not args.no_pin,
                compile_cache=not args.no_compile_cache, progress=not args.no_progress)


def _config(args) -> None:
  from mot_jax.config import config_lines, load_config, stage_summary
  cfg = load_config(args.name, args.set)
  print(f"# config {cfg.name}: every key it reads (set one with --set KEY=VALUE)")
  print("# defaults without --config: mot-jax track SEQ_DIR: kalman; mot-jax track --kitti-root: "
        "kitti2d; mot-jax track3d: kalman3d")
  print("\n".join(config_lines(cfg)))
  print("# stages, in order")
  print("\n".join(f"# {line}" for line in stage_summary(cfg)))


def main(argv: list[str] | None = None) -> int:
  args = _parser().parse_args(argv)
  from mot_jax.cpu_affinity import setup_process
  # This process owns its JAX runtime: inline dispatch, the persistent compilation cache.
  setup_process(not args.no_compile_cache)
  return run_reported(f"mot-jax {args.command}", lambda: args.run(args), debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
