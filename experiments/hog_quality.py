"""The built-in HOG people detector's quality on the MOT15 sequences that ship a video.

    python experiments/hog_quality.py --data-root ../shared/data --out runs/hog [--reuse]
        [--detector-set min_height=64] [--seqs PETS09-S2L1,TUD-Campus]

For each sequence it runs what a newcomer runs, ``mot-jax track SEQ --detector hog --out OUT``
(the default kalman config; ``--reuse`` keeps detections already in OUT/<name>/det/det.txt), then
prints one markdown table (also written to OUT/table.md): detection precision and recall at IoU 0.5 of the det.txt rows with
score >= t for several t (each row scored as a track of its own by the MOTChallenge evaluator,
so matching and the gt's ignore flags are those of ``mot-jax eval``), and the tracks' MOTA, IDF1
and HOTA (``mot-jax eval``).

The measured table: ``docs/results/hog.md`` (``make results ONLY=hog``).

PETS09-S2L1: 795 frames, 217 s CPU (0.27 s a frame for HOG at 768x576). Its people are 64-127
px tall (5th-95th percentile of the gt), below the 96 px that fill HOG's window, so
``--detector-set min_height=64`` should find more of them (not measured: 2.25x the time).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mot_jax import runner  # noqa: E402
from mot_jax.data import motchallenge as mc  # noqa: E402
from mot_jax.data.motchallenge import write_atomic  # noqa: E402
from mot_jax.errors import run_reported  # noqa: E402
from mot_jax.eval import metrics  # noqa: E402

THRESHOLDS = (0.4, 0.5, 0.6, 0.7)


def detection_scores(det: mc.Detections, gt: mc.GroundTruth, num_frames: int,
                     threshold: float) -> dict:
  """CLEAR precision / recall (percent) of the detections scored >= threshold, each its own
  track, so that every detection is matched at IoU 0.5 as a tracker's box would be."""
  keep = det.scores >= threshold
  n = int(keep.sum())
  rows = mc.TrackRows(frame=det.frame[keep], ids=np.arange(1, n + 1), boxes=det.boxes[keep],
                      scores=det.scores[keep])
  m = metrics.evaluate_sequence(gt, rows, num_frames)
  return {"precision": m["precision"], "recall": m["recall"], "dets": n}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--data-root", default="../shared/data")
  p.add_argument("--out", default="runs/hog")
  p.add_argument("--seqs", default="PETS09-S2L1,TUD-Campus")
  p.add_argument("--detector-set", action="append", default=[], metavar="KEY=VALUE")
  p.add_argument("--reuse", action="store_true",
                 help="keep OUT/<name>/det/det.txt where it exists (track and score only)")
  args = p.parse_args(argv)

  def run():
    out = Path(args.out)
    lines = ["| sequence | " + " | ".join(f"P/R @ {t}" for t in THRESHOLDS)
             + " | MOTA | IDF1 | HOTA | IDsw |", "|---|" + "---:|" * (len(THRESHOLDS) + 4)]
    for name in args.seqs.split(","):
      seq_dir = Path(args.data_root) / "MOT15" / "train" / name
      dets = out / name
      if args.reuse and (dets / "det" / "det.txt").is_file():
        runner.track_command([dets], out, "kalman", (), 1, progress=False)
      else:
        runner.detect_track_command([seq_dir], out, "hog", args.detector_set, progress=False)
      seq = mc.load_sequence(seq_dir, need_gt=True)
      det = mc.read_det(dets / "det" / "det.txt", seq.info.seq_length)
      pr = [detection_scores(det, seq.gt, seq.info.seq_length, t) for t in THRESHOLDS]
      per_seq, _ = runner.eval_command([seq_dir], out, print_table=False)
      m = per_seq[name]
      lines.append(f"| {name} | " + " | ".join(f"{s['precision']:.1f} / {s['recall']:.1f}"
                                               for s in pr)
                   + f" | {m['MOTA']:.1f} | {m['IDF1']:.1f} | {m['HOTA']:.1f} | {m['IDsw']} |")
    table = "\n".join(lines)
    print(table)
    write_atomic(out / "table.md", table + "\n")  # (experiments/results.py's hog block)

  return run_reported("hog_quality", run)


if __name__ == "__main__":
  sys.exit(main())
