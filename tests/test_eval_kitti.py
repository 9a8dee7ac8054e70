"""Tests of the KITTI tracking evaluators: mot_jax.eval.kitti (2D, as TrackEval's Kitti2DBox)
and mot_jax.eval.kitti3d (3D, as AB3DMOT's scripts/KITTI/evaluate.py).

Golden 2D test: tracker outputs made from the real KITTI val gt by a deterministic perturbation
(:func:`perturb`: dropped boxes, small and large jitter, swapped / merged / switched ids, false
positives of every height, boxes inside and half inside DontCare regions, Vans and sitting
people reported as Car / Pedestrian, boxes on truncated and occluded objects) are scored by ours
and by TrackEval 1.3.0 (test-only dependency) on a tmp folder laid out as it expects. Ours must
agree to 0.1 on MOTA / HOTA and exactly on IDsw, FP, FN; every other count is checked too.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pytest

from mot_jax.data.kitti import read_labels
from mot_jax.errors import DataFormatError
from mot_jax.eval import kitti as K


def _data_root() -> Path:
  env = os.environ.get("MOT_JAX_DATA")
  return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


KITTI = _data_root() / "KITTI"
needs_kitti = pytest.mark.skipif(
    not (KITTI / "tracking" / "training" / "label_02").is_dir(),
    reason=f"KITTI data not found at {KITTI} (set MOT_JAX_DATA to the shared data folder)")
# Val sequences with Cars, Vans, Pedestrians, sitting Persons, Cyclists and DontCare regions.
GOLDEN_SEQS = ("0001", "0006", "0012", "0013", "0014")


# ----------------------------------------------------------------------------- tracker outputs

def _row(frame, tid, typ, box, dims=(1.5, 1.6, 3.9), loc=(0.0, 1.6, 30.0), ry=0.0,
         score=1.0, trunc=0, occ=0):
  """One result line (3D fields default to a far-away car-sized box)."""
  x1, y1, x2, y2 = box
  return (f"{frame} {tid} {typ} {trunc} {occ} -10 {x1:.6f} {y1:.6f} {x2:.6f} {y2:.6f} "
          f"{dims[0]:.6f} {dims[1]:.6f} {dims[2]:.6f} {loc[0]:.6f} {loc[1]:.6f} {loc[2]:.6f} "
          f"{ry:.6f} {score:.6f}")


def perturb(labels, seed: int) -> list[str]:
  """A deterministic imperfect tracker made from gt labels (KITTI result-format lines).

  Per gt track (Car, Van, Pedestrian, Person, Cyclist, Truck): Vans are reported as Car and
  Persons as Pedestrian 60% of the time, Trucks as Car 30%; 12% of boxes are dropped; boxes
  get small jitter and 8% a large one (IoU mostly < 0.5); some tracks switch to a new id half
  way, some pairs swap ids, some later tracks reuse an ended track's id. False positives: random
  boxes (heights 8-150 px, so some are <= 25 px), boxes inside DontCare regions and boxes half
  inside them. 3D fields are the gt's with small jitter (and a large one on 8%); scores are
  per-track constants plus noise.
  """
  rng = np.random.default_rng(seed)
  types_ = np.asarray(labels.type)
  rows = []
  ids = np.asarray(labels.ids)
  track_ids = sorted(set(ids[(types_ != "DontCare") & (ids >= 0)].tolist()))
  out_type, new_id = {}, {}
  for tid in track_ids:
    t = types_[ids == tid][0]
    u = rng.random()
    out_type[tid] = {"Van": "Car" if u < 0.6 else "Van",
                     "Person": "Pedestrian" if u < 0.6 else "Person",
                     "Truck": "Car" if u < 0.3 else "Truck"}.get(t, t)
    new_id[tid] = tid + 1
  # Per (track, frame) output id: switches, swaps and merges.
  frames_of = {tid: np.sort(labels.frame[ids == tid]) for tid in track_ids}
  out_id = {tid: {int(f): new_id[tid] for f in frames_of[tid]} for tid in track_ids}
  for tid in track_ids:
    fr = frames_of[tid]
    if len(fr) > 6 and rng.random() < 0.15:  # switch to a fresh id half way
      cut = fr[len(fr) // 2]
      for f in fr[fr >= cut]:
        out_id[tid][int(f)] = 20000 + tid
  by_type = {}
  for tid in track_ids:
    by_type.setdefault(out_type[tid], []).append(tid)
  for group in by_type.values():
    perm = rng.permutation(group)
    for a, b in zip(perm[0::2], perm[1::2]):
      common = np.intersect1d(frames_of[a], frames_of[b])
      if len(common) > 4 and rng.random() < 0.5:  # swap ids from a common frame on
        cut = common[len(common) // 2]
        for f in common[common >= cut]:
          out_id[a][int(f)], out_id[b][int(f)] = out_id[b][int(f)], out_id[a][int(f)]
      elif len(common) == 0 and rng.random() < 0.5:  # merge: b reuses a's id
        first = a if frames_of[a][0] < frames_of[b][0] else b
        other = b if first == a else a
        for f in frames_of[other]:
          out_id[other][int(f)] = new_id[first]
  track_score = {tid: rng.uniform(0.2, 1.0) for tid in track_ids}
  for r in range(len(ids)):
    tid, typ = int(ids[r]), types_[r]
    f = int(labels.frame[r])
    if typ == "DontCare":
      x1, y1, x2, y2 = labels.box2d[r]
      u = rng.random()
      w, h = x2 - x1, y2 - y1
      if u < 0.15:  # inside the region
        rows.append(_row(f, 40000 + r, "Car", (x1 + 0.1 * w, y1 + 0.1 * h, x2 - 0.1 * w,
                                               y2 - 0.05 * h), score=rng.random()))
      elif u < 0.25:  # about half inside (IoA near 0.5)
        s = rng.uniform(0.4, 0.6)
        rows.append(_row(f, 40000 + r, "Pedestrian",
                         (x1 + s * w, y1, x2 + s * w, y2 + 30), score=rng.random()))
      continue
    if tid < 0 or typ in ("Misc", "Tram") or rng.random() < 0.12:
      continue
    x1, y1, x2, y2 = labels.box2d[r]
    w, h = x2 - x1, y2 - y1
    if rng.random() < 0.08:
      dx, dy = rng.uniform(0.3, 0.7) * w * rng.choice([-1, 1]), rng.normal(0, 0.1) * h
    else:
      dx, dy = rng.normal(0, 0.03) * w, rng.normal(0, 0.03) * h
    sw, sh = np.exp(rng.normal(0, 0.04, 2))
    cx, cy = (x1 + x2) / 2 + dx, (y1 + y2) / 2 + dy
    box = (cx - sw * w / 2, cy - sh * h / 2, cx + sw * w / 2, cy + sh * h / 2)
    big = rng.random() < 0.08
    loc = labels.loc[r] + rng.normal(0, 0.6 if big else 0.05, 3) * np.array([1, 0.2, 1])
    dims = labels.dims[r] * np.exp(rng.normal(0, 0.03, 3))
    ry = labels.rot_y[r] + rng.normal(0, 0.05)
    score = track_score[tid] + rng.normal(0, 0.05)
    rows.append(_row(f, out_id[tid][f], out_type[tid], box, dims, loc, ry, score))
  num_frames = int(labels.frame.max()) + 1
  for k in range(num_frames // 3):  # random false positives, 1-3 frames long
    f0 = int(rng.integers(0, num_frames))
    h = float(rng.uniform(8, 150))
    w = h * float(rng.uniform(0.4, 2.5))
    x1, y1 = float(rng.uniform(0, 1242 - w)), float(rng.uniform(100, 375 - h / 2))
    typ = "Car" if rng.random() < 0.6 else "Pedestrian"
    loc = (rng.uniform(-20, 20), 1.6, rng.uniform(5, 60))
    dims = (1.5, 1.6, 3.9) if typ == "Car" else (1.7, 0.6, 0.8)
    s = rng.random()
    for f in range(f0, min(num_frames, f0 + int(rng.integers(1, 4)))):
      rows.append(_row(f, 30000 + k, typ, (x1, y1, x1 + w, y1 + h), dims, loc, 0.0, s))
  return rows


@functools.lru_cache(maxsize=None)
def perturbed_dir(tmp_root: str) -> Path:
  """Writes perturbed results for GOLDEN_SEQS under tmp_root/pert/data (TrackEval's layout)."""
  out = Path(tmp_root) / "trackers" / "pert" / "data"
  out.mkdir(parents=True, exist_ok=True)
  for i, seq in enumerate(GOLDEN_SEQS):
    labels = read_labels(K.label_path(KITTI, seq))
    (out / f"{seq}.txt").write_text("\n".join(perturb(labels, seed=100 + i)) + "\n")
  return out


@pytest.fixture(scope="module")
def golden_results(tmp_path_factory):
  return perturbed_dir(str(tmp_path_factory.mktemp("kitti_golden")))


# ----------------------------------------------------------------------------- TrackEval oracle

def trackeval_kitti_2d(kitti_root: Path, seqs, tracker_data: Path, classes, tmp: Path):
  """TrackEval 1.3.0 Kitti2DBox + CLEAR/Identity/HOTA per sequence and combined, per class."""
  pytest.importorskip("trackeval")
  from trackeval.datasets import Kitti2DBox
  from trackeval.metrics import CLEAR, HOTA, Identity
  gt = tmp / "gt"
  (gt / "label_02").mkdir(parents=True, exist_ok=True)
  lines = []
  for seq in seqs:
    n = K.sequence_length(kitti_root, seq)
    lines.append(f"{seq} empty 000000 {n:06d}")
    dst = gt / "label_02" / f"{seq}.txt"
    if not dst.exists():
      dst.symlink_to(K.label_path(kitti_root, seq))
  (gt / "evaluate_tracking.seqmap.training").write_text("\n".join(lines) + "\n")
  trackers = tracker_data.parent.parent
  cfg = dict(GT_FOLDER=str(gt), TRACKERS_FOLDER=str(trackers),
             TRACKERS_TO_EVAL=[tracker_data.parent.name], TRACKER_SUB_FOLDER=tracker_data.name,
             SPLIT_TO_EVAL="training", CLASSES_TO_EVAL=list(classes), PRINT_CONFIG=False)
  dataset = Kitti2DBox(cfg)
  metrics = [CLEAR({"PRINT_CONFIG": False}), Identity({"PRINT_CONFIG": False}), HOTA()]
  per_seq = {c: {} for c in classes}
  for seq in seqs:
    raw = dataset.get_raw_seq_data(tracker_data.parent.name, seq)
    for c in classes:
      data = dataset.get_preprocessed_seq_data(raw, c)
      per_seq[c][seq] = {}
      for m in metrics:
        per_seq[c][seq].update(m.eval_sequence(data))
  combined = {}
  for c in classes:
    combined[c] = {}
    for m in metrics:
      combined[c].update(m.combine_sequences(per_seq[c]))
  return per_seq, combined


def assert_matches_trackeval(ours: dict, te: dict, where: str):
  assert abs(ours["MOTA"] - 100 * te["MOTA"]) <= 0.1, (where, ours["MOTA"], te["MOTA"])
  assert abs(ours["HOTA"] - 100 * np.mean(te["HOTA"])) <= 0.1, where
  for mine, theirs in (("IDsw", "IDSW"), ("FP", "CLR_FP"), ("FN", "CLR_FN")):
    assert ours[mine] == int(te[theirs]), (where, mine, ours[mine], te[theirs])
  # Beyond the requirement: every other count agrees too, and the other scores closely.
  for mine, theirs in (("TP", "CLR_TP"), ("MT", "MT"), ("PT", "PT"), ("ML", "ML"),
                       ("Frag", "Frag"), ("IDTP", "IDTP"), ("IDFP", "IDFP"), ("IDFN", "IDFN")):
    assert ours[mine] == int(te[theirs]), (where, mine, ours[mine], te[theirs])
  for k in ("MOTP", "IDF1"):
    assert abs(ours[k] - 100 * te[k]) <= 1e-9, (where, k)
  for k in ("HOTA", "DetA", "AssA", "LocA"):
    assert abs(ours[k] - 100 * np.mean(te[k])) <= 1e-9, (where, k)
  np.testing.assert_array_equal(ours["HOTA_TP"], te["HOTA_TP"], err_msg=where)


@needs_kitti
def test_kitti_2d_matches_trackeval_on_perturbed_gt(golden_results, tmp_path):
  per_seq, comb = K.evaluate_kitti_2d(KITTI, GOLDEN_SEQS, golden_results)
  te_seq, te_comb = trackeval_kitti_2d(KITTI, GOLDEN_SEQS, golden_results, K.CLASSES, tmp_path)
  for c in K.CLASSES:
    for seq in GOLDEN_SEQS:
      assert_matches_trackeval(per_seq[c][seq], te_seq[c][seq], f"{c}/{seq}")
    assert_matches_trackeval(comb[c], te_comb[c], f"{c}/combined")
  # The perturbation exercises what it should: errors of every kind, in both classes.
  for c in K.CLASSES:
    r = comb[c]
    assert r["IDsw"] > 5 and r["FP"] > 50 and r["FN"] > 100 and r["Frag"] > 0, (c, r)
    assert 0 < r["MOTA"] < 95 and 30 < r["HOTA"] < 95, (c, r["MOTA"], r["HOTA"])
  print(K.format_kitti_table(per_seq, comb))


# ----------------------------------------------------------------------------- hand-made 2D case

def _label(frame, tid, typ, box, trunc=0, occ=0, loc=(0.0, 1.6, 20.0), dims=(1.5, 1.6, 4.0),
           ry=0.0):
  x1, y1, x2, y2 = box
  return (f"{frame} {tid} {typ} {trunc} {occ} -10 {x1} {y1} {x2} {y2} {dims[0]} {dims[1]} "
          f"{dims[2]} {loc[0]} {loc[1]} {loc[2]} {ry}")


def _kitti_root(tmp: Path, labels: list[str], seq="0000") -> Path:
  root = tmp / "KITTI"
  (root / "tracking" / "training" / "label_02").mkdir(parents=True)
  (root / "tracking" / "training" / "label_02" / f"{seq}.txt").write_text(
      "\n".join(labels) + "\n")
  return root


A, B, C = (100, 150, 200, 250), (300, 150, 400, 250), (500, 150, 600, 250)
D_, E_, F_ = (650, 150, 690, 250), (700, 150, 740, 250), (1000, 150, 1100, 250)
R = (600, 100, 900, 320)  # a DontCare region
G = (620, 260, 700, 310)  # a car inside it
HAND_2D_LABELS = [
    _label(0, 0, "Car", A), _label(0, 1, "Van", B), _label(0, 2, "Car", C, trunc=1),
    _label(0, 3, "Pedestrian", D_), _label(0, 4, "Person", E_), _label(0, 5, "Car", F_, occ=3),
    _label(0, 6, "Car", G), _label(0, -1, "DontCare", R),
    _label(1, 0, "Car", A), _label(1, 7, "Car", (200, 300, 260, 320)),  # small gt: kept
    _label(1, -1, "DontCare", R),
]
HAND_2D_RESULTS = [
    _row(0, 1, "Car", A),  # TP
    _row(0, 2, "Car", B),  # on the Van: removed
    _row(0, 3, "Car", C),  # on the truncated car: removed
    _row(0, 4, "Car", (750, 200, 850, 280)),  # inside the DontCare region, unmatched: removed
    _row(0, 5, "Car", (20, 300, 80, 320)),  # 20 px high, unmatched: removed
    _row(0, 7, "Pedestrian", E_),  # on the sitting person: removed
    _row(0, 8, "Pedestrian", D_),  # TP
    _row(0, 9, "Van", A),  # a Van box is never scored as car
    _row(0, 10, "Car", F_),  # on the occluded car: removed
    _row(0, 11, "Car", (850, 150, 1000, 250)),  # a third inside the region: FP
    _row(0, 14, "Car", G),  # inside the region but matched: TP
    _row(1, 12, "Car", A),  # TP with an id switch (was 1)
]


def test_kitti_2d_hand_made_counts(tmp_path):
  root = _kitti_root(tmp_path, HAND_2D_LABELS)
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text("\n".join(HAND_2D_RESULTS) + "\n")
  per_seq, comb = K.evaluate_kitti_2d(root, ["0000"], res)
  car, ped = per_seq["car"]["0000"], per_seq["pedestrian"]["0000"]
  # Car gt kept: A (frames 0, 1), G, and the small car of frame 1 (TrackEval keeps small gt).
  assert (car["TP"], car["FP"], car["FN"], car["IDsw"]) == (3, 1, 1, 1)
  assert car["MOTA"] == pytest.approx(100 * (3 - 1 - 1) / 4)
  assert car["MOTP"] == pytest.approx(100.0)
  assert (car["MT"], car["PT"], car["ML"]) == (2, 0, 1)
  assert (ped["TP"], ped["FP"], ped["FN"], ped["IDsw"], ped["MOTA"]) == (1, 0, 0, 0, 100.0)
  assert comb["all"]["TP"] == 4 and comb["all"]["FP"] == 1 and comb["all"]["FN"] == 1
  assert comb["all"]["MOTA"] == pytest.approx(100 * (4 - 1 - 1) / 5)
  table = K.format_kitti_table(per_seq, comb)
  assert "| car | 0000 | 25.0 | 100.0 |" in table and "| all | COMBINED | 40.0 |" in table
  # TrackEval scores the same files the same way.
  te_seq, _ = trackeval_kitti_2d(root, ["0000"], res, K.CLASSES, tmp_path / "te")
  for c in K.CLASSES:
    assert_matches_trackeval(per_seq[c]["0000"], te_seq[c]["0000"], c)


def test_kitti_2d_empty_and_missing_results(tmp_path):
  root = _kitti_root(tmp_path, HAND_2D_LABELS)
  res = tmp_path / "res"
  res.mkdir()
  with pytest.warns(UserWarning, match="no result file"):
    per_seq, comb = K.evaluate_kitti_2d(root, ["0000"], res, classes=("car",))
  assert set(comb) == {"car"}  # one class: no "all" row
  assert (comb["car"]["TP"], comb["car"]["FN"], comb["car"]["FP"]) == (0, 4, 0)
  (res / "0000.txt").write_text("")
  per_seq2, _ = K.evaluate_kitti_2d(root, ["0000"], res, classes=("car",))
  assert per_seq2["car"]["0000"]["FN"] == 4
  with pytest.raises(ValueError, match="classes"):
    K.evaluate_kitti_2d(root, ["0000"], res, classes=("cyclist",))
  with pytest.raises(ValueError, match="twice"):
    K.evaluate_kitti_2d(root, ["0000", "0"], res)


def test_sequence_length_from_seqmap(tmp_path):
  root = _kitti_root(tmp_path, HAND_2D_LABELS)
  assert K.sequence_length(root, "0000") == 2  # last labelled frame + 1
  (root / "tracking" / "splits").mkdir()
  (root / "tracking" / "splits" / "val.seqmap").write_text("0000 empty 000000 000005\n")
  assert K.sequence_length(root, "0000") == 5
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text(_row(4, 1, "Car", A) + "\n")  # frame 4 of 5: fine
  _, comb = K.evaluate_kitti_2d(root, ["0000"], res, classes=("car",))
  assert comb["car"]["FP"] == 1


@needs_kitti
def test_sequence_lengths_of_the_real_seqmaps():
  assert K.sequence_length(KITTI, "0001") == 447
  assert K.sequence_length(KITTI, "0019") == 1059


# ----------------------------------------------------------------------------- reader errors

GOOD = _row(0, 1, "Car", A)


@pytest.mark.parametrize("line, match", [
    ("0 1 Car 0 0 -10 1 2 3 4 1 1 1 0 0 0", r"res\.txt:2: expected 17 or 18 columns"),
    (GOOD.replace("Car", "Bus"), r"res\.txt:2: expected an object type .*'Bus'"),
    (GOOD.replace(" -10 ", " abc "), r"res\.txt:2: expected numbers"),
    (GOOD.replace(" -10 ", " nan "), r"res\.txt:2: expected finite numbers"),
    ("0.5" + GOOD[1:], r"res\.txt:2: expected an integer frame number in 0\.\.9"),
    ("10" + GOOD[1:], r"res\.txt:2: expected an integer frame number in 0\.\.9"),
    (GOOD.replace("0 1 Car", "0 -2 Car"), r"res\.txt:2: expected an integer track id >= 0"),
    (_row(0, 2, "Car", (200, 150, 100, 250)), r"res\.txt:2: expected a 2D box with x2 >= x1"),
])
def test_result_reader_errors(tmp_path, line, match):
  p = tmp_path / "res.txt"
  p.write_text(GOOD + "\n" + line + "\n")
  with pytest.raises(DataFormatError, match=match):
    K.read_kitti_results(p, num_frames=10)


def test_result_reader_columns_and_duplicates(tmp_path):
  p = tmp_path / "res.txt"
  p.write_text(GOOD + "\n" + " ".join(GOOD.split()[:17]) + "\n"
               + _row(3, -1, "pedestrian", B) + "\n")
  r = K.read_kitti_results(p)
  assert r.frame.tolist() == [0, 0, 3] and r.ids.tolist() == [1, 1, -1]
  assert r.type.tolist() == ["car", "car", "pedestrian"]  # compared lower-case
  assert r.score[0] == 1.0 and np.isnan(r.score[1])  # 17 columns: no score
  np.testing.assert_allclose(r.box2d[0], A)
  assert r.line.tolist() == [1, 2, 3]
  root = _kitti_root(tmp_path, HAND_2D_LABELS)
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text(GOOD + "\n" + _row(0, 1, "Pedestrian", D_) + "\n"
                                + _row(0, 1, "Car", C) + "\n")
  with pytest.raises(DataFormatError, match=r"0000\.txt:3: expected each track id once per "
                     r"frame among the car rows, but id 1 of frame 0 is also on line 1"):
    K.evaluate_kitti_2d(root, ["0000"], res)
