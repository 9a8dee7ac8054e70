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
from pathlib import Path

import numpy as np
import pytest

from conftest import find_data_root, require_data
from mot_jax.data.kitti import read_labels
from mot_jax.errors import DataFormatError
from mot_jax.eval import kitti as K


KITTI = (find_data_root() or Path("/nonexistent")) / "KITTI"


def needs_kitti(fn):
  """Runs ``fn`` only with the KITTI tracking labels (conftest.require_data)."""
  @functools.wraps(fn)
  def wrapped(*args, **kwargs):
    require_data("KITTI", "tracking", "training", "label_02")
    return fn(*args, **kwargs)
  return wrapped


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
  require_data("KITTI", "tracking", "training", "label_02")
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
      dst.symlink_to(Path(K.label_path(kitti_root, seq)).resolve())  # absolute: a relative
      # data root would make a link that points nowhere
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
@pytest.mark.slow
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


# ----------------------------------------------------------------------------- 3D (AB3DMOT)

def reference_iou3d_pairs(a, b):
  """Test-only 3D IoU of box pairs, AB3DMOT's definition in float64 (shapely for the BEV part).

  a, b: [P, 7] (x, y, z, h, w, l, ry), y at the box bottom. BEV footprint: length along the
  box's x, width along its z, rotated by R_y(ry); height overlap of [y - h, y].
  """
  import shapely
  a, b = np.asarray(a, np.float64).reshape(-1, 7), np.asarray(b, np.float64).reshape(-1, 7)

  def footprint(x):
    u = np.stack([x[:, 5], x[:, 5], -x[:, 5], -x[:, 5]], 1) / 2
    v = np.stack([x[:, 4], -x[:, 4], -x[:, 4], x[:, 4]], 1) / 2
    c, s = np.cos(x[:, 6:7]), np.sin(x[:, 6:7])
    return shapely.polygons(np.stack([x[:, 0:1] + c * u + s * v, x[:, 2:3] - s * u + c * v], -1))

  inter = shapely.area(shapely.intersection(footprint(a), footprint(b)))
  height = np.maximum(0.0, np.minimum(a[:, 1], b[:, 1]) - np.maximum(a[:, 1] - a[:, 3],
                                                                    b[:, 1] - b[:, 3]))
  vol = inter * height
  return vol / (a[:, 3] * a[:, 4] * a[:, 5] + b[:, 3] * b[:, 4] * b[:, 5] - vol)


def _boxes3d_available() -> bool:
  try:
    import mot_jax.boxes3d  # noqa: F401
  except ImportError:
    return False
  return True


# The 3D IoU the evaluator runs on: this test file's reference always; mot_jax.boxes3d (the
# evaluator's default) as soon as it exists.
IOU_IMPLS = [pytest.param(reference_iou3d_pairs, id="reference-iou"),
             pytest.param(None, id="boxes3d-iou", marks=pytest.mark.skipif(
                 not _boxes3d_available(), reason="mot_jax.boxes3d not there yet"))]


def test_reference_iou3d_on_simple_pairs():
  box = np.array([0.0, 1.6, 20.0, 1.5, 1.6, 4.0, 0.0])
  shifted = box + np.array([0.4, 0, 0, 0, 0, 0, 0])  # along the length (x when ry = 0)
  lower = box + np.array([0, 0.75, 0, 0, 0, 0, 0])  # half the height below
  turned = box + np.array([0, 0, 0, 0, 0, 0, np.pi / 2])
  got = reference_iou3d_pairs(np.stack([box, box, box, box]),
                              np.stack([box, shifted, lower, turned]))
  np.testing.assert_allclose(got, [1.0, 3.6 / 4.4, 1 / 3, 1.6 * 1.6 / (2 * 6.4 - 2.56)],
                             rtol=1e-12)
  if _boxes3d_available():
    from mot_jax.eval import kitti3d as K3
    np.testing.assert_allclose(K3.iou3d_pairs(np.stack([box] * 4),
                                              np.stack([box, shifted, lower, turned])),
                               got, rtol=1e-9, atol=1e-12)


def test_recall_thresholds_as_ab3dmot():
  from mot_jax.eval import kitti3d as K3
  # Fewer gt than sample points: every score is a threshold; the first (recall 0) is dropped.
  thr, rec = K3.recall_thresholds([0.6, 0.9, 0.7, 0.9, 0.8, 0.7], num_gt=7)
  assert thr == [0.9, 0.8, 0.7, 0.7, 0.6]
  np.testing.assert_allclose(rec, [0.025, 0.05, 0.075, 0.1, 0.125])
  # 200 matches of 410 gt (recall 0.488): target k/40 goes to the first score whose recall
  # (i + 1) / 410 is at least as near to it as the next one's; the last score always takes the
  # next target, here 20/40 = 0.5 although recall stays below 0.5. The indices are what
  # AB3DMOT's getThresholds returns on this input (ties such as k = 2 at i = 19 / 20 fall as
  # its float arithmetic has them).
  scores = np.linspace(1, 0.01, 200)
  thr, rec = K3.recall_thresholds(scores, num_gt=410)
  np.testing.assert_allclose(rec, np.arange(1, 21) / 40)
  want = [9, 20, 30, 40, 50, 60, 71, 81, 91, 101, 112, 122, 132, 143, 153, 163, 173, 184, 194,
          199]
  assert thr == scores[want].tolist()


def test_trajectory_rules_as_ab3dmot():
  from mot_jax.eval.kitti3d import _trajectory_stats as stats
  f = [False] * 6
  assert stats([1, 1, 2, 2, 2, 2], f) == (1, 1, "MT")  # switch: an id switch and a fragment
  assert stats([1, 1, -1, 2, 2, 2], f) == (0, 1, "MT")  # a change across a miss: no switch
  assert stats([1, -1, -1, -1, 2, 2], f) == (0, 1, "PT")  # 3 of 6 tracked
  assert stats([1, -1, 1, 1, 1, 1], f) == (0, 1, "MT")  # a gap: fragment only
  assert stats([-1] * 6, f) == (0, 0, "ML")
  assert stats([1, 2], [True, True]) == (0, 0, None)  # ignored throughout: not counted
  # An ignored entry resets the last id (no switch), but the last entry differs from the one
  # before it: the script's end-of-trajectory fragment.
  assert stats([1, 2, 3], [False, True, False]) == (0, 1, "MT")
  assert stats([1, -1, -1, -1, -1], [True] + [False] * 4) == (0, 0, "PT")  # the first entry
  # counts as tracked even when ignored: 1 / (5 - 1) = 0.25


def _box3(x, z, y=1.6, dims=(1.5, 1.6, 4.0)):
  return dict(loc=(x, y, z), dims=dims)


CAR0, VAN1, CAR2, CAR8 = _box3(0, 20), _box3(5, 20), _box3(-5, 20), _box3(0, 30)
PED3 = _box3(3, 10, dims=(1.7, 0.6, 0.8))
PER4 = _box3(-3, 10, dims=(1.7, 0.6, 0.8))
CYC5 = _box3(0, 40, dims=(1.7, 0.6, 1.8))
R3 = (900, 100, 1100, 300)  # DontCare region
HAND_3D_LABELS = (
    [_label(f, 0, "Car", A, **CAR0) for f in range(4)]
    + [_label(f, 1, "Van", B, **VAN1) for f in (0, 1)]
    + [_label(0, 2, "Car", C, occ=3, **CAR2), _label(3, 8, "Car", A, **CAR8)]
    + [_label(f, 3, "Pedestrian", D_, **PED3) for f in (0, 1)]
    + [_label(0, 4, "Person", E_, **PER4)]
    + [_label(f, 5, "Cyclist", F_, **CYC5) for f in (0, 1)]
    + [_label(f, -1, "DontCare", R3) for f in range(4)])


def _trk(frame, tid, typ, box2d, b3, score, dx=0.0):
  x, y, z = b3["loc"]
  return _row(frame, tid, typ, box2d, b3["dims"], (x + dx, y, z), 0.0, score)


FAR = [_box3(-15, 40), _box3(15, 45), _box3(-10, 50), _box3(10, 55)]
HAND_3D_RESULTS = [
    _trk(0, 10, "Car", A, CAR0, 0.9), _trk(1, 10, "Car", A, CAR0, 0.9),  # TP, TP
    _trk(2, 11, "Car", A, CAR0, 0.8, dx=0.4),  # TP at IoU 9/11, an id switch
    _trk(0, 12, "Car", B, VAN1, 0.7), _trk(1, 12, "Car", B, VAN1, 0.7),  # on the Van: ignored
    _trk(0, 13, "Car", C, CAR2, 0.6),  # on the occluded car: ignored
    _trk(0, 14, "Car", (950, 150, 1050, 250), FAR[0], 0.95),  # in DontCare: no FP
    _trk(1, 15, "Car", (100, 200, 150, 220), FAR[1], 0.95),  # 20 px high: no FP
    _trk(2, 16, "Car", (100, 100, 200, 200), FAR[2], 0.95),  # FP
    _trk(3, 17, "Van", (200, 100, 300, 200), FAR[3], 0.95),  # a Van box: no FP
    _trk(3, 18, "Car", A, CAR8, 0.5),  # TP on car 8 ...
    _trk(3, 19, "Van", A, CAR8, 0.95, dx=0.4),  # ... which this Van box matches when 18 is cut
    _trk(0, 20, "Pedestrian", D_, PED3, 0.9), _trk(1, 20, "Pedestrian", D_, PED3, 0.9),
    _trk(0, 21, "Pedestrian", E_, PER4, 0.9),  # on the sitting Person: AB3DMOT never loads it
]


@pytest.mark.parametrize("iou3d", IOU_IMPLS)
def test_kitti_3d_hand_made_counts(tmp_path, iou3d):
  """Hand-computed (the numbers follow AB3DMOT's rules in mot_jax/eval/kitti3d.py).

  Car, no threshold: matches 10, 10, 11 (car 0), 12, 12 (Van: ignored TPs), 13 (occluded:
  ignored TP), 18 (car 8); TP scores 0.9 0.9 0.8 0.7 0.7 0.6 0.5 of 8 gt (TP + FN) give the
  thresholds 0.9 0.8 0.7 0.7 0.6 0.5 at recalls 1/40 .. 6/40. n_gt = 5 (car 0 four times, car
  8). At 0.9 the kept Van box 19 matches car 8; 14 (DontCare), 15 (tiny), 17 (Van) are no FPs,
  16 is: TP 3, FN 2, FP 1, MOTA 1 - 3/5 = 0.4. At 0.8 track 11 comes in (+1 TP, -1 FN, one
  switch): MOTA 0.4. At 0.7 and 0.6 the ignored TPs change only MOTP. At 0.5 track 18 takes car
  8 and box 19, matched in an earlier pass, stays "valid" (the script's sticky flag): an FP, so
  MOTA 1 - 4/5 = 0.2. sMOTA is 1 at all six; sAMOTA = 6/40, AMOTA = (5 * 0.4 + 0.2) / 40. The
  best threshold is 0.9.
  """
  from mot_jax.eval import kitti3d as K3
  root = _kitti_root(tmp_path, HAND_3D_LABELS)
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text("\n".join(HAND_3D_RESULTS) + "\n")
  out = K3.evaluate_kitti_3d(root, ["0000"], res, iou3d=iou3d)
  car, ped, cyc = out["car"], out["pedestrian"], out["cyclist"]
  q = 9 / 11  # IoU of the boxes shifted by 0.4 m along their 4 m length
  assert car["thresholds"] == pytest.approx([0.9, 0.8, 0.7, 0.7, 0.6, 0.5])
  np.testing.assert_allclose(car["curve_MOTA"], [40, 40, 40, 40, 40, 20], atol=1e-9)
  np.testing.assert_allclose(car["curve_sMOTA"], [100] * 6, atol=1e-9)
  motps = [(2 + q) / 3, (2 + 2 * q) / 4, (4 + 2 * q) / 6, (4 + 2 * q) / 6, (5 + 2 * q) / 7,
           (6 + q) / 7]
  np.testing.assert_allclose(car["curve_MOTP"], 100 * np.array(motps), atol=1e-9)
  assert car["sAMOTA"] == pytest.approx(100 * 6 / 40)
  assert car["AMOTA"] == pytest.approx(100 * 2.2 / 40)
  assert car["AMOTP"] == pytest.approx(100 * sum(motps) / 40)
  assert car["best_threshold"] == pytest.approx(0.9)
  assert (car["TP"], car["FP"], car["FN"], car["IDsw"], car["Frag"]) == (3, 1, 2, 0, 0)
  assert (car["ignored_TP"], car["ignored_FN"], car["num_gt"]) == (0, 3, 5)
  assert (car["MT"], car["PT"], car["ML"]) == (1, 1, 0)
  assert car["MOTA"] == pytest.approx(40.0) and car["MOTP"] == pytest.approx(100 * (2 + q) / 3)
  # Pedestrian: the box on the sitting Person is an FP (AB3DMOT loads no "Person").
  assert (ped["TP"], ped["FP"], ped["FN"], ped["MOTA"]) == (2, 1, 0, pytest.approx(50.0))
  assert (ped["sAMOTA"], ped["AMOTA"]) == (pytest.approx(2.5), pytest.approx(1.25))
  # Cyclist: gt but no tracker box.
  assert (cyc["TP"], cyc["FN"], cyc["ML"], cyc["MOTA"], cyc["sAMOTA"]) == (0, 2, 1, 0.0, 0.0)
  table = K3.format_kitti3d_table(out)
  assert "| car | 15.00 | 5.50 |" in table


@needs_kitti
@pytest.mark.parametrize("iou3d", IOU_IMPLS)
@pytest.mark.slow
def test_kitti_3d_gt_as_tracker_is_perfect(tmp_path, iou3d):
  from mot_jax.eval import kitti3d as K3
  seqs = ("0012", "0013")
  res = tmp_path / "res"
  res.mkdir()
  for seq in seqs:
    lab = read_labels(K.label_path(KITTI, seq))
    rows = [_row(lab.frame[r], lab.ids[r], lab.type[r], lab.box2d[r], lab.dims[r], lab.loc[r],
                 lab.rot_y[r], 1.0) for r in range(len(lab.ids)) if lab.type[r] != "DontCare"]
    (res / f"{seq}.txt").write_text("\n".join(rows) + "\n")
  out = K3.evaluate_kitti_3d(KITTI, seqs, res, iou3d=iou3d)
  for c, r in out.items():
    assert r["TP"] > 100 and r["FP"] == 0 and r["FN"] == 0 and r["IDsw"] == 0, c
    for k in ("sAMOTA", "AMOTA", "MOTA", "sMOTA"):
      assert r[k] == pytest.approx(100.0), (c, k)
    assert r["AMOTP"] == pytest.approx(100.0, abs=1e-4), c  # IoU of a box with itself
    assert len(r["thresholds"]) == 40, c


# AB3DMOT's own scripts/KITTI/evaluate.py (commit 61f3bd72, "3D 0.25", run with its classes
# step by step as its evaluate() does) on the perturbed files of GOLDEN_SEQS that
# perturbed_dir() writes. Full-precision values it computed (percentages here).
AB3DMOT_GOLDEN = {
    "car": dict(sAMOTA=68.49851361452338, AMOTA=33.15279021187705, AMOTP=76.3666083997795,
                MOTA=73.58997314234557, MOTP=85.00510363426848, TP=3730, FP=427, FN=442,
                IDsw=16, Frag=326, ignored_TP=821, ignored_FN=105, num_gt=3351),
    "pedestrian": dict(sAMOTA=28.821436779093148, AMOTA=13.696473551637279,
                       AMOTP=62.76663932783636, MOTA=32.7455919395466, MOTP=75.81672492938479,
                       TP=980, FP=557, FN=241, IDsw=3, Frag=139, ignored_TP=30, ignored_FN=6,
                       num_gt=1191),
    "cyclist": dict(sAMOTA=60.33155482184564, AMOTA=29.496268656716417,
                    AMOTP=58.986046268895095, MOTA=78.35820895522389, MOTP=78.65824923142384,
                    TP=227, FP=8, FN=48, IDsw=2, Frag=35, ignored_TP=7, ignored_FN=3,
                    num_gt=268),
}


@needs_kitti
@pytest.mark.parametrize("iou3d", IOU_IMPLS)
@pytest.mark.slow
def test_kitti_3d_matches_ab3dmot_on_perturbed_gt(golden_results, iou3d):
  from mot_jax.eval import kitti3d as K3
  out = K3.evaluate_kitti_3d(KITTI, GOLDEN_SEQS, golden_results, iou3d=iou3d)
  for c, want in AB3DMOT_GOLDEN.items():
    for k, v in want.items():
      if isinstance(v, int):
        assert out[c][k] == v, (c, k, out[c][k], v)
      else:
        assert out[c][k] == pytest.approx(v, abs=1e-9), (c, k, out[c][k], v)


def test_kitti_3d_input_errors(tmp_path):
  from mot_jax.eval import kitti3d as K3
  root = _kitti_root(tmp_path, HAND_3D_LABELS)
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text(HAND_3D_RESULTS[0] + "\n"
                                + _row(1, 10, "Car", A, dims=(-1, -1, -1)) + "\n")
  with pytest.raises(DataFormatError, match=r"0000\.txt:2: expected positive 3D dimensions"):
    K3.evaluate_kitti_3d(root, ["0000"], res, iou3d=reference_iou3d_pairs)
  with pytest.raises(ValueError, match="classes"):
    K3.evaluate_kitti_3d(root, ["0000"], res, classes=("truck",), iou3d=reference_iou3d_pairs)


@needs_kitti
@pytest.mark.slow
def test_kitti_2d_matches_trackeval_on_all_val_sequences(tmp_path):
  from mot_jax.data.kitti import read_seqmap
  seqs = read_seqmap(KITTI / "tracking" / "splits" / "val.seqmap")
  out = tmp_path / "trackers" / "pert" / "data"
  out.mkdir(parents=True)
  for i, seq in enumerate(seqs):
    labels = read_labels(K.label_path(KITTI, seq))
    (out / f"{seq}.txt").write_text("\n".join(perturb(labels, seed=200 + i)) + "\n")
  per_seq, comb = K.evaluate_kitti_2d(KITTI, seqs, out)
  te_seq, te_comb = trackeval_kitti_2d(KITTI, seqs, out, K.CLASSES, tmp_path)
  for c in K.CLASSES:
    for seq in seqs:
      assert_matches_trackeval(per_seq[c][seq], te_seq[c][seq], f"{c}/{seq}")
    assert_matches_trackeval(comb[c], te_comb[c], f"{c}/combined")
  assert comb["pedestrian"]["IDsw"] > 20 and comb["car"]["IDsw"] > 20


def test_kitti_3d_a_sequence_without_boxes(tmp_path):
  """Pooled sequences where one has no tracker box at all (its gt all missed) beside one that
  has: that sequence's gt count as misses, nothing crashes."""
  from mot_jax.eval import kitti3d as K3
  root = _kitti_root(tmp_path, HAND_3D_LABELS)
  (root / "tracking" / "training" / "label_02" / "0001.txt").write_text(
      "\n".join(HAND_3D_LABELS) + "\n")
  res = tmp_path / "res"
  res.mkdir()
  (res / "0000.txt").write_text("\n".join(HAND_3D_RESULTS) + "\n")
  (res / "0001.txt").write_text("")
  one = K3.evaluate_kitti_3d(root, ["0000"], res)["pedestrian"]
  both = K3.evaluate_kitti_3d(root, ["0000", "0001"], res)["pedestrian"]
  assert both["TP"] == one["TP"] and both["FP"] == one["FP"]
  assert both["FN"] == one["FN"] + one["TP"] + one["FN"]
