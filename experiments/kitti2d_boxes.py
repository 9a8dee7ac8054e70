"""Why the Kalman posterior box loses on KITTI cars: the posterior against the matched detection,
box by box, on the same tracks.

Run after the KITTI part of the baselines (``python experiments/baselines.py --benchmarks
kitti2d --out OUT``), which tracks every sequence with ``kalman`` (``output=posterior``) and with
``kalman:detection``:

    python experiments/kitti2d_boxes.py --kitti-root ../shared/data/KITTI \\
      --posterior OUT/kitti2d/kalman --detection OUT/kitti2d/kalman_detection

The output box changes only what a matched track reports (mot_jax/tracking/outputs.py), so the
two runs hold the same (frame, id) rows; this is checked. Each row's detection box is matched to
the frame's ground truth of its class (Hungarian on IoU >= 0.5, gt of every occlusion level;
DontCare ignored); on those pairs it prints the mean IoU with the gt of

* the detection, the posterior, and hybrids that swap in one part of the posterior at a time:
  its centre, its height (detection aspect), its aspect (w / h, detection height), and the
  posterior clipped to the image; so the IoU the posterior loses is split into its parts;
* binned by how fast the detection's aspect w / h changes (relative change from the track's
  previous row), and by whether the box touches the image's left or right edge (a car entering
  or leaving the image changes its aspect fast);
* and the steady-state Kalman gain of each coordinate under the config's noise settings.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mot_jax import errors, kitti_runner  # noqa: E402
from mot_jax.config import load_config  # noqa: E402
from mot_jax.data import kitti as kitti_data  # noqa: E402
from mot_jax.eval import kitti as kitti_eval  # noqa: E402


def main():
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--kitti-root", default="../shared/data/KITTI")
  ap.add_argument("--posterior", required=True, help="results folder, output=posterior")
  ap.add_argument("--detection", required=True, help="results folder, output=detection")
  ap.add_argument("--seqs", default="train,val", help="seqmap names or sequence numbers")
  ap.add_argument("--cls", default="car", choices=("car", "pedestrian"))
  ap.add_argument("--config", default="kalman", help="for the steady-state gains")
  args = ap.parse_args()
  return errors.run_reported(Path(__file__).name, lambda: run(args))


def xyxy_iou(a, b):
  """Row-wise IoU of [N, 4] x1, y1, x2, y2 boxes."""
  w = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
  h = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
  inter = w * h
  area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
  return inter / (area(a) + area(b) - inter)


def to_cxcyah(b):
  w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
  return np.column_stack([b[:, 0] + w / 2, b[:, 1] + h / 2, w / h, h])


def from_cxcyah(z):
  w = z[:, 2] * z[:, 3]
  return np.column_stack([z[:, 0] - w / 2, z[:, 1] - z[:, 3] / 2, z[:, 0] + w / 2,
                          z[:, 1] + z[:, 3] / 2])


def paired_rows(root, seq, post_dir, det_dir, cls):
  """(frame, id, posterior box, detection box, gt box or NaN) of one sequence and class."""
  n = kitti_eval.sequence_length(root, seq)
  gt = kitti_data.read_labels(kitti_eval.label_path(root, seq), n)
  post = kitti_eval.read_kitti_results(Path(post_dir) / f"{seq}.txt", n)
  det = kitti_eval.read_kitti_results(Path(det_dir) / f"{seq}.txt", n)
  p, d = (r.select(r.type == cls) for r in (post, det))
  kp = np.lexsort((p.ids, p.frame))
  kd = np.lexsort((d.ids, d.frame))
  if not (np.array_equal(p.frame[kp], d.frame[kd]) and np.array_equal(p.ids[kp], d.ids[kd])):
    raise errors.InputError(f"sequence {seq}: the two runs do not hold the same (frame, id) "
                            f"rows; were they made with the same settings but the output box?")
  frame, ids, pb, db = p.frame[kp], p.ids[kp], p.box2d[kp], d.box2d[kd]
  g_own = np.char.lower(gt.type.astype(str)) == cls
  gbox = np.full_like(db, np.nan)
  for t in np.unique(frame):
    rows = np.nonzero(frame == t)[0]
    gi = np.nonzero(g_own & (gt.frame == t))[0]
    if not len(gi):
      continue
    iou = np.array([xyxy_iou(db[rows], np.repeat(gt.box2d[g][None], len(rows), 0)) for g in gi]).T
    r, c = linear_sum_assignment(-iou)
    ok = iou[r, c] >= 0.5
    gbox[rows[r[ok]]] = gt.box2d[gi[c[ok]]]
  return frame, ids, pb, db, gbox


def steady_gain(q, r, q_vel, steps=500):
  """Steady-state gain (position, velocity) of a 1D constant-velocity filter, variances given."""
  p = np.array([[r, 0.0], [0.0, 1.0]])
  f = np.array([[1.0, 1.0], [0.0, 1.0]])
  for _ in range(steps):
    p = f @ p @ f.T + np.diag([q, q_vel])
    s = p[0, 0] + r
    k = p[:, 0] / s
    p = p - np.outer(k, p[0])
  return k


def run(args) -> None:
  root = kitti_runner.check_root(args.kitti_root)
  names = [s for part in args.seqs.split(",") for s in kitti_runner.parse_seqs(root, part)]
  names = sorted(set(names))
  per_seq, allrows = [], []
  for seq in names:
    frame, ids, pb, db, gbox = paired_rows(root, seq, args.posterior, args.detection, args.cls)
    size = kitti_runner.load_sequence(root, seq).image_size
    m = np.all(np.isfinite(gbox), 1)
    # The detection's aspect change since the track's previous row (same id, previous frame).
    order = np.lexsort((frame, ids))
    da = np.full(len(frame), np.nan)
    a = to_cxcyah(db)[:, 2]
    o_ids, o_fr = ids[order], frame[order]
    prev = (o_ids[1:] == o_ids[:-1]) & (o_fr[1:] == o_fr[:-1] + 1)
    da[order[1:][prev]] = np.abs(np.log(a[order[1:]][prev] / a[order[:-1]][prev]))
    edge = (db[:, 0] <= 1.0) | (db[:, 2] >= size[0] - 2.0)
    allrows.append((seq, pb[m], db[m], gbox[m], da[m], edge[m], size))
    if m.any():  # a sequence without a box of the class (0017 has no car) has no row
      per_seq.append((seq, m.sum(), xyxy_iou(db[m], gbox[m]).mean(),
                      xyxy_iou(pb[m], gbox[m]).mean()))

  pb = np.concatenate([r[1] for r in allrows])
  db = np.concatenate([r[2] for r in allrows])
  gb = np.concatenate([r[3] for r in allrows])
  da = np.concatenate([r[4] for r in allrows])
  edge = np.concatenate([r[5] for r in allrows])
  w_img = np.concatenate([np.full(len(r[1]), r[6][0]) for r in allrows])
  h_img = np.concatenate([np.full(len(r[1]), r[6][1]) for r in allrows])
  zp, zd = to_cxcyah(pb), to_cxcyah(db)
  clip = pb.copy()
  clip[:, [0, 2]] = np.clip(clip[:, [0, 2]], 0, w_img[:, None] - 1)
  clip[:, [1, 3]] = np.clip(clip[:, [1, 3]], 0, h_img[:, None] - 1)
  hybrids = {
      "detection": db,
      "posterior": pb,
      "detection, posterior centre": from_cxcyah(np.column_stack([zp[:, :2], zd[:, 2:]])),
      "detection, posterior height (detection aspect)": from_cxcyah(
          np.column_stack([zd[:, :3], zp[:, 3]])),
      "detection, posterior aspect (detection height)": from_cxcyah(
          np.column_stack([zd[:, :2], zp[:, 2], zd[:, 3]])),
      "posterior, detection aspect": from_cxcyah(np.column_stack([zp[:, :2], zd[:, 2], zp[:, 3]])),
      "posterior clipped to the image": clip,
  }
  base = xyxy_iou(db, gb)
  print(f"class {args.cls}: {len(gb)} output boxes of {len(names)} sequences matched to gt "
        f"(IoU >= 0.5 of the detection)\n")
  print("| box | mean IoU with gt | vs detection |\n|---|---:|---:|")
  for name, b in hybrids.items():
    v = xyxy_iou(b, gb)
    print(f"| {name} | {100 * v.mean():.2f} | {100 * (v - base).mean():+.2f} |")
  rel = lambda x: 100 * np.abs(x)
  print(f"\nposterior - detection (median |.|): centre x {np.median(np.abs(zp[:, 0] - zd[:, 0])):.2f} "
        f"px, centre y {np.median(np.abs(zp[:, 1] - zd[:, 1])):.2f} px, height "
        f"{np.median(rel(zp[:, 3] / zd[:, 3] - 1)):.2f} %, aspect "
        f"{np.median(rel(zp[:, 2] / zd[:, 2] - 1)):.2f} %, width "
        f"{np.median(rel(zp[:, 2] * zp[:, 3] / (zd[:, 2] * zd[:, 3]) - 1)):.2f} %")
  post_iou = xyxy_iou(pb, gb)
  print("\n| detection's aspect change from the previous frame | boxes | IoU det | IoU post | "
        "IoU post, det aspect |\n|---|---:|---:|---:|---:|")
  asp = xyxy_iou(hybrids["posterior, detection aspect"], gb)
  bins = [(0, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, np.inf)]
  for lo, hi in bins:
    m = (da >= lo) & (da < hi)
    print(f"| {100 * lo:.0f}-{100 * hi:.0f} % | {m.sum()} | {100 * base[m].mean():.1f} | "
          f"{100 * post_iou[m].mean():.1f} | {100 * asp[m].mean():.1f} |")
  m = np.isnan(da)
  print(f"| (first row of a track run) | {m.sum()} | {100 * base[m].mean():.1f} | "
        f"{100 * post_iou[m].mean():.1f} | {100 * asp[m].mean():.1f} |")
  for label, m in (("touching the left/right image edge", edge), ("inside the image", ~edge)):
    print(f"| {label} | {m.sum()} | {100 * base[m].mean():.1f} | {100 * post_iou[m].mean():.1f} "
          f"| {100 * asp[m].mean():.1f} |")
  print("\n| sequence | boxes | IoU det | IoU post | d |\n|---|---:|---:|---:|---:|")
  for seq, n, a, b in per_seq:
    print(f"| {seq} | {n} | {100 * a:.1f} | {100 * b:.1f} | {100 * (b - a):+.1f} |")

  cfg = load_config(args.config)
  if cfg.motion != "kalman":  # the gains below are Deep SORT's filter's
    return 0
  k = cfg.settings("kalman")
  h = 100.0  # the noise scales with the height; the gains do not depend on it
  pos = steady_gain((k.std_weight_position * h)**2, (k.std_weight_position * h)**2,
                    (k.std_weight_velocity * h)**2)
  asp_k = steady_gain(k.std_aspect**2, k.std_aspect_measurement**2, k.std_aspect_velocity**2)
  print(f"\nsteady-state gains of config {args.config!r} (1 = the posterior is the detection): "
        f"centre / height {pos[0]:.3f} (velocity {pos[1]:.3f}), aspect {asp_k[0]:.3f} "
        f"(velocity {asp_k[1]:.5f})")


if __name__ == "__main__":
  sys.exit(main())
