"""Tests of mot_jax.eval.metrics: hand-made cases, then golden tests against the reference evaluators.

Oracles (test-only):

* TrackEval 1.3.0 (PyPI ``trackeval``), the official MOTChallenge evaluator, used as a library:
  its ``MotChallenge2DBox`` dataset reads the real gt folders and result files, preprocesses
  them, and its CLEAR / Identity / HOTA classes score them. No numpy-2 workaround was needed on
  that code path (it has no ``np.float``/``np.asfarray``); should one appear, patch it here,
  never in site-packages. Ours must agree to 0.1 points on MOTA, IDF1, HOTA and exactly on
  IDsw, FP, FN (in fact every count agrees exactly on these files).
* py-motmetrics 1.4.0. Its ``distances.iou_matrix`` calls ``np.asfarray`` (gone in numpy 2),
  so we feed ``MOTAccumulator.update`` ourselves, with distance 1 - IoU (NaN below IoU 0.5) on
  exactly the frames TrackEval preprocessed (same distractor removal, same kept gt), so that
  only the metric algorithms differ. Where py-motmetrics and TrackEval/ours differ, and why:

  - matching: py-motmetrics first re-uses, greedily, every (gt, hyp) pair from the last frame
    the gt was matched in (however long ago) if it still has IoU >= 0.5, then runs Hungarian on
    the rest; TrackEval runs one Hungarian per frame where only pairs matched in the previous
    evaluated frame get a bonus (maximising continued pairs, then IoU). Different matches now
    and then: IDsw differ by 0-2 per sequence (MPNTrack 139 vs 141, Lif_T 231 vs 229 over
    MOT17 train), FP/FN by 0-1, MOTA by < 0.02 points. IDF1 is identical (same global
    id assignment on the same data).
  - MT/PT/ML: TrackEval counts MT for tracked ratio > 0.8, py-motmetrics >= 0.8, and
    py-motmetrics counts its extra TRANSFER/ASCEND/MIGRATE events as tracked frames, which
    inflates the ratio of gts involved in switches: MT 0-2 higher per sequence (188 vs 190,
    189 vs 193 over MOT17 train), ML/PT move accordingly.
  - Frag: TrackEval counts (times a gt track (re)starts being tracked) - 1; py-motmetrics counts
    tracked->missed transitions between the first and last tracked frame on its event table
    (auxiliary events included): py-motmetrics is higher, 255 vs 260 and 336 vs 354.
  - MOTP: py-motmetrics reports the mean distance 1 - IoU; we report mean IoU in % (compare
    with 100 * (1 - motp)); the small gap comes from the different matches.
"""

from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import find_data_root, require_data
from mot_jax.eval import metrics as M
from mot_jax.data.motchallenge import GroundTruth, TrackRows, read_gt, read_results, read_seqinfo


DATA = find_data_root() or Path("/nonexistent")
MOT17_SEQS = tuple(f"MOT17-{n}-FRCNN" for n in ("02", "04", "05", "10", "13"))
TRACKERS = ("MPNTrack", "Lif_T")


def needs_data(fn):
  """Runs ``fn`` only with the MOT17 data and reference results (conftest.require_data)."""
  @functools.wraps(fn)
  def wrapped(*args, **kwargs):
    require_data("MOT17", "train")
    require_data("reference_results")
    return fn(*args, **kwargs)
  return wrapped


# ----------------------------------------------------------------------------- helpers

def make_gt(rows, cls=None, conf=None):
  """rows: (frame, id, x, y, w, h)."""
  a = np.asarray(rows, np.float64).reshape(-1, 6)
  n = len(a)
  return GroundTruth(frame=a[:, 0].astype(np.int64), ids=a[:, 1].astype(np.int64),
                     boxes=a[:, 2:6].copy(), conf=np.ones(n) if conf is None else
                     np.asarray(conf, np.float64), cls=np.ones(n, np.int64) if cls is None else
                     np.asarray(cls, np.int64), vis=np.ones(n))


def make_hyp(rows):
  a = np.asarray(rows, np.float64).reshape(-1, 6)
  return TrackRows(frame=a[:, 0].astype(np.int64), ids=a[:, 1].astype(np.int64),
                   boxes=a[:, 2:6].copy(), scores=np.ones(len(a)))


def tracks(n_frames, n_tracks, id_of=lambda t, k: k + 1, shift=0.0):
  """n_tracks people walking right, 100 px apart; id_of(frame, track) gives the label."""
  return [(t, id_of(t, k), 10 + 100 * k + 2 * t + shift, 50, 40, 80)
          for t in range(1, n_frames + 1) for k in range(n_tracks)]


# ----------------------------------------------------------------------------- hand-made cases

def test_box_iou_matches_a_loop_and_counts_exactly_half():
  rng = np.random.default_rng(0)
  a = np.c_[rng.uniform(0, 50, (7, 2)), rng.uniform(1, 40, (7, 2))]
  b = np.c_[rng.uniform(0, 50, (5, 2)), rng.uniform(1, 40, (5, 2))]
  ref = np.zeros((7, 5))
  for i, (x, y, w, h) in enumerate(a):
    for j, (u, v, p, q) in enumerate(b):
      iw = max(0.0, min(x + w, u + p) - max(x, u))
      ih = max(0.0, min(y + h, v + q) - max(y, v))
      ref[i, j] = iw * ih / (w * h + p * q - iw * ih)
  np.testing.assert_allclose(M.box_iou(a, b), ref, rtol=1e-12, atol=1e-15)
  assert M.box_iou(a, np.zeros((0, 4))).shape == (7, 0)
  # IoU exactly 0.5 is a match (TrackEval: >= 0.5 - eps).
  r = M.evaluate_sequence(make_gt([(1, 1, 0, 0, 10, 10)]), make_hyp([(1, 1, 0, 0, 10, 5)]), 1)
  assert (r["TP"], r["FP"], r["FN"]) == (1, 0, 0)


def test_perfect_tracker():
  gt = tracks(20, 3)
  r = M.evaluate_sequence(make_gt(gt), make_hyp(gt), 20)
  for k in ("MOTA", "MOTP", "IDF1", "IDP", "IDR", "HOTA", "DetA", "AssA", "LocA", "recall",
            "precision"):
    assert r[k] == pytest.approx(100.0), k
  assert (r["TP"], r["FP"], r["FN"], r["IDsw"], r["Frag"]) == (60, 0, 0, 0, 0)
  assert (r["MT"], r["PT"], r["ML"]) == (3, 0, 0)
  np.testing.assert_allclose(r["HOTA_alpha"], 100.0)


def test_one_id_switch():
  gt = tracks(10, 1)
  hyp = tracks(10, 1, id_of=lambda t, k: 1 if t <= 5 else 2, shift=1.0)
  r = M.evaluate_sequence(make_gt(gt), make_hyp(hyp), 10)
  assert (r["TP"], r["FP"], r["FN"], r["IDsw"], r["Frag"]) == (10, 0, 0, 1, 0)
  assert r["MOTA"] == pytest.approx(90.0)
  assert (r["IDTP"], r["IDFP"], r["IDFN"]) == (5, 5, 5)
  assert r["IDF1"] == pytest.approx(50.0)
  assert r["DetA"] == pytest.approx(100.0)
  assert r["AssA"] == pytest.approx(50.0)  # each match: 5 / (10 + 5 - 5)
  assert r["HOTA"] == pytest.approx(100 * np.sqrt(0.5))


def test_swap_of_two_tracks_counts_two_switches_and_a_gap_counts_a_fragment():
  gt = tracks(10, 2)
  hyp = tracks(10, 2, id_of=lambda t, k: (k if t <= 4 else 1 - k) + 1)
  hyp = [row for row in hyp if not (row[0] == 8 and row[1] == 1)]  # a one-frame gap
  r = M.evaluate_sequence(make_gt(gt), make_hyp(hyp), 10)
  assert r["IDsw"] == 2
  assert (r["FN"], r["FP"], r["Frag"]) == (1, 0, 1)


def test_empty_hypothesis():
  gt = tracks(8, 3)
  r = M.evaluate_sequence(make_gt(gt), make_hyp(np.zeros((0, 6))), 8)
  assert (r["FN"], r["FP"], r["TP"], r["IDsw"]) == (len(gt), 0, 0, 0)
  assert (r["MT"], r["PT"], r["ML"]) == (0, 0, 3)
  assert r["MOTA"] == 0.0 and r["IDF1"] == 0.0 and r["HOTA"] == 0.0


def test_false_positives_only():
  hyp = tracks(5, 2)
  r = M.evaluate_sequence(make_gt(np.zeros((0, 6))), make_hyp(hyp), 5)
  assert (r["FP"], r["FN"], r["TP"]) == (10, 0, 0)
  assert r["IDF1"] == 0.0 and r["HOTA"] == 0.0
  # With gt that never overlaps: every box is both a miss and a false positive.
  gt = tracks(5, 1, shift=500.0)
  r = M.evaluate_sequence(make_gt(gt), make_hyp(hyp), 5)
  assert (r["FP"], r["FN"], r["TP"]) == (10, 5, 0)
  assert r["MOTA"] == pytest.approx(-200.0)


def test_gt_and_hypothesis_in_different_frames():
  r = M.evaluate_sequence(make_gt(tracks(3, 2)), make_hyp(tracks(6, 1)[3:]), 6)
  assert (r["TP"], r["FP"], r["FN"], r["IDTP"]) == (0, 3, 6, 0)
  assert r["HOTA"] == 0.0 and r["IDF1"] == 0.0


def test_mot17_distractors_and_zero_marked_gt():
  # frame 1: a pedestrian, a static person (7, distractor), a car (3), a conf-0 pedestrian.
  gt = make_gt([(1, 1, 0, 0, 40, 80), (1, 2, 100, 0, 40, 80), (1, 3, 200, 0, 40, 80),
                (1, 4, 300, 0, 40, 80)], cls=[1, 7, 3, 1], conf=[1, 0, 0, 0])
  hyp = make_hyp([(1, 1, 1, 0, 40, 80), (1, 2, 101, 0, 40, 80), (1, 3, 201, 0, 40, 80),
                  (1, 4, 301, 0, 40, 80)])
  r = M.evaluate_sequence(gt, hyp, 1)
  assert r["benchmark"] == "MOT17"
  # The box on the static person is removed; the ones on the car and the conf-0 pedestrian
  # are false positives (those gt rows are dropped, not distractors).
  assert (r["TP"], r["FP"], r["FN"], r["num_gt_dets"], r["num_hyp_dets"]) == (1, 2, 0, 1, 3)
  # MOT20 also treats class 6 (non_mot_vehicle) as a distractor.
  gt6 = make_gt([(1, 1, 0, 0, 40, 80)], cls=[6], conf=[0])
  assert M.evaluate_sequence(gt6, make_hyp([(1, 9, 0, 0, 40, 80)]), 1,
                             benchmark="MOT20")["FP"] == 0
  assert M.evaluate_sequence(gt6, make_hyp([(1, 9, 0, 0, 40, 80)]), 1,
                             benchmark="MOT17")["FP"] == 1


def test_mot15_flag_zero_rows_are_dropped_and_not_distractors():
  gt = make_gt([(1, 1, 0, 0, 40, 80), (1, 2, 100, 0, 40, 80)], conf=[1, 0])
  hyp = make_hyp([(1, 1, 1, 0, 40, 80), (1, 2, 101, 0, 40, 80)])
  r = M.evaluate_sequence(gt, hyp, 1)
  assert r["benchmark"] == "MOT15"
  assert (r["TP"], r["FP"], r["FN"]) == (1, 1, 0)
  # With every gt class 1, MOT17 preprocessing gives the very same numbers.
  r17 = M.evaluate_sequence(gt, hyp, 1, benchmark="MOT17")
  assert {k: r17[k] for k in M.COUNT_KEYS} == {k: r[k] for k in M.COUNT_KEYS}


def test_combine_sums_counts_and_recomputes_hota_per_alpha():
  gt_a, gt_b = tracks(10, 1), tracks(30, 3)
  ra = M.evaluate_sequence(make_gt(gt_a), make_hyp(gt_a), 10)  # perfect, 10 dets
  rb = M.evaluate_sequence(make_gt(gt_b), make_hyp(np.zeros((0, 6))), 30)  # empty, 90 dets
  c = M.combine({"a": ra, "b": rb})
  assert (c["TP"], c["FN"], c["FP"], c["MT"], c["ML"]) == (10, 90, 0, 1, 3)
  assert c["MOTA"] == pytest.approx(10.0)
  assert c["DetA"] == pytest.approx(10.0) and c["AssA"] == pytest.approx(100.0)
  assert c["HOTA"] == pytest.approx(100 * np.sqrt(0.1))  # not the mean (50) of 100 and 0
  one = M.combine([ra])
  for k in ("MOTA", "IDF1", "HOTA", "LocA", "MOTP"):
    assert one[k] == pytest.approx(ra[k])


def test_rejects_duplicate_ids_and_out_of_range_frames():
  gt = make_gt(tracks(3, 1))
  with pytest.raises(ValueError, match="unique"):
    M.evaluate_sequence(gt, make_hyp([(1, 1, 0, 0, 5, 5), (1, 1, 9, 9, 5, 5)]), 3)
  with pytest.raises(ValueError, match="frames"):
    M.evaluate_sequence(gt, make_hyp([(4, 1, 0, 0, 5, 5)]), 3)


def _write_seq(root: Path, name: str, gt_rows, n_frames: int) -> Path:
  seq = root / name
  (seq / "gt").mkdir(parents=True)
  (seq / "seqinfo.ini").write_text(f"[Sequence]\nname={name}\nimDir=img1\nframeRate=25\n"
                                   f"seqLength={n_frames}\nimWidth=640\nimHeight=480\n"
                                   "imExt=.jpg\n")
  (seq / "gt" / "gt.txt").write_text("".join(
      f"{f},{i},{x},{y},{w},{h},1,1,1\n" for f, i, x, y, w, h in gt_rows))
  return seq


def test_evaluate_folders_missing_result_and_table(tmp_path):
  rows_a, rows_b = tracks(6, 2), tracks(4, 1)
  seq_a = _write_seq(tmp_path / "gt", "SEQ-A", rows_a, 6)
  seq_b = _write_seq(tmp_path / "gt", "SEQ-B", rows_b, 4)
  res = tmp_path / "res"
  res.mkdir()
  (res / "SEQ-A.txt").write_text("".join(f"{f},{i},{x},{y},{w},{h},1,-1,-1,-1\n"
                                         for f, i, x, y, w, h in rows_a))
  with pytest.warns(UserWarning, match="SEQ-B"):
    per_seq, comb = M.evaluate_folders([seq_a, seq_b], res, allow_missing=True)
  assert per_seq["SEQ-A"]["MOTA"] == pytest.approx(100.0)
  assert per_seq["SEQ-B"]["FN"] == len(rows_b) and per_seq["SEQ-B"]["FP"] == 0
  assert comb["FN"] == len(rows_b) and comb["TP"] == len(rows_a)
  table = M.format_table(per_seq, comb)
  lines = table.strip().splitlines()
  assert lines[0] == ("| Sequence | MOTA | MOTP | IDF1 | HOTA | MT | ML | IDsw | FP | FN | "
                      "Frag |")
  assert lines[2].startswith("| SEQ-A | 100.0 | 100.0 | 100.0 | 100.0 | 2 | 0 | 0 | 0 | 0 | 0")
  assert lines[-1].startswith("| COMBINED | 75.0 | 100.0 |")  # 12 of 16 gt boxes
  assert "TrackEval 1.3.0" in M.EVALUATOR_NAME


# ----------------------------------------------------------------------------- oracles

def _trackeval_eval(gt_folder, trackers_folder, tracker, seqs, benchmark):
  """TrackEval per-sequence + combined results, and its preprocessed data per sequence."""
  trackeval = pytest.importorskip("trackeval")
  from trackeval.datasets import MotChallenge2DBox
  from trackeval.metrics import CLEAR, HOTA, Identity
  cfg = dict(GT_FOLDER=str(gt_folder), TRACKERS_FOLDER=str(trackers_folder),
             BENCHMARK=benchmark, SPLIT_TO_EVAL="train", SKIP_SPLIT_FOL=True,
             SEQ_INFO={s: None for s in seqs}, TRACKERS_TO_EVAL=[tracker],
             TRACKER_SUB_FOLDER="", PRINT_CONFIG=False)
  dataset = MotChallenge2DBox(cfg)
  metrics = [CLEAR({"PRINT_CONFIG": False}), Identity({"PRINT_CONFIG": False}), HOTA()]
  per_seq, prep = {}, {}
  for seq in seqs:
    data = dataset.get_preprocessed_seq_data(dataset.get_raw_seq_data(tracker, seq),
                                             "pedestrian")
    prep[seq] = data
    per_seq[seq] = {}
    for m in metrics:
      per_seq[seq].update(m.eval_sequence(data))
  combined = {}
  for m in metrics:
    combined.update(m.combine_sequences(per_seq))
  del trackeval
  return per_seq, combined, prep


@functools.lru_cache(maxsize=None)
def mot17_trackeval(tracker):
  return _trackeval_eval(DATA / "MOT17" / "train", DATA / "reference_results" / "MOT17",
                         tracker, MOT17_SEQS, "MOT17")


@functools.lru_cache(maxsize=None)
def mot17_ours(tracker):
  return M.evaluate_folders([DATA / "MOT17" / "train" / s for s in MOT17_SEQS],
                            DATA / "reference_results" / "MOT17" / tracker)


@functools.lru_cache(maxsize=None)
def tud_trackeval():
  return _trackeval_eval(DATA / "MOT15" / "train", DATA / "reference_results" / "MOT15",
                         "motmetrics_test", ("TUD-Campus",), "MOT15")


@functools.lru_cache(maxsize=None)
def tud_ours():
  return M.evaluate_folders([DATA / "MOT15" / "train" / "TUD-Campus"],
                            DATA / "reference_results" / "MOT15" / "motmetrics_test")


def assert_matches_trackeval(ours: dict, te: dict, where: str):
  for k in ("MOTA", "IDF1"):
    assert abs(ours[k] - 100 * te[k]) <= 0.1, (where, k, ours[k], 100 * te[k])
  assert abs(ours["HOTA"] - 100 * np.mean(te["HOTA"])) <= 0.1, where
  for mine, theirs in (("IDsw", "IDSW"), ("FP", "CLR_FP"), ("FN", "CLR_FN")):
    assert ours[mine] == int(te[theirs]), (where, mine, ours[mine], te[theirs])
  # Beyond the requirement: every other count agrees too, and the other scores closely.
  for mine, theirs in (("TP", "CLR_TP"), ("MT", "MT"), ("PT", "PT"), ("ML", "ML"),
                       ("Frag", "Frag"), ("IDTP", "IDTP"), ("IDFP", "IDFP"), ("IDFN", "IDFN")):
    assert ours[mine] == int(te[theirs]), (where, mine, ours[mine], te[theirs])
  assert abs(ours["MOTP"] - 100 * te["MOTP"]) <= 0.01, where
  for k in ("DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr"):
    assert abs(ours[k] - 100 * np.mean(te[k])) <= 0.01, (where, k)
  np.testing.assert_array_equal(ours["HOTA_TP"], te["HOTA_TP"], err_msg=where)


# TrackEval 1.3.0 on the reference outputs (MOT17 train, 5 FRCNN sequences, combined).
# Pinned so the golden numbers stay checked where trackeval is not installed.
PINNED_MOT17 = {
    "MPNTrack": dict(MOTA=62.796, IDF1=70.660, HOTA=61.235, IDsw=139, FP=1667, FN=34481,
                     MT=188),
    "Lif_T": dict(MOTA=65.066, IDF1=71.407, HOTA=62.385, IDsw=231, FP=734, FN=33108, MT=189),
}


@needs_data
@pytest.mark.parametrize("tracker", TRACKERS)
@pytest.mark.slow
def test_mot17_pinned_trackeval_numbers(tracker):
  _, comb = mot17_ours(tracker)
  for k, v in PINNED_MOT17[tracker].items():
    if isinstance(v, int):
      assert comb[k] == v, k
    else:
      assert abs(comb[k] - v) < 0.001, k


@needs_data
@pytest.mark.parametrize("tracker", TRACKERS)
@pytest.mark.slow
def test_mot17_against_trackeval(tracker):
  te_seq, te_comb, _ = mot17_trackeval(tracker)
  per_seq, comb = mot17_ours(tracker)
  assert sorted(per_seq) == sorted(MOT17_SEQS)
  for seq in MOT17_SEQS:
    assert per_seq[seq]["benchmark"] == "MOT17"
    assert_matches_trackeval(per_seq[seq], te_seq[seq], f"{tracker}/{seq}")
  assert_matches_trackeval(comb, te_comb, f"{tracker}/combined")


@needs_data
def test_mot15_tud_campus_against_trackeval_and_published_motmetrics():
  te_seq, te_comb, _ = tud_trackeval()
  per_seq, comb = tud_ours()
  r = per_seq["TUD-Campus"]
  assert r["benchmark"] == "MOT15"
  assert_matches_trackeval(r, te_seq["TUD-Campus"], "TUD-Campus")
  assert_matches_trackeval(comb, te_comb, "TUD-Campus combined")
  # py-motmetrics' own test (tests/test_metrics.py::test_motchallenge_files) pins this file:
  # IDF1 .557659, MT 1, PT 6, ML 1, FP 13, FN 150, IDsw 7, Frag 7, MOTA .526462.
  assert (r["FP"], r["FN"], r["IDsw"], r["MT"], r["PT"], r["ML"]) == (13, 150, 7, 1, 6, 1)
  assert r["MOTA"] == pytest.approx(52.6462, abs=1e-3)
  assert r["IDF1"] == pytest.approx(55.7659, abs=1e-3)


@needs_data
@pytest.mark.slow
def test_mot15_ignored_rows_against_trackeval(tmp_path):
  """MOT15 flag-0 rows: a synthetic tracker that also boxes the ignored people (KITTI-17)."""
  seq = "KITTI-17"
  seq_dir = DATA / "MOT15" / "train" / seq
  info = read_seqinfo(seq_dir)
  gt = read_gt(seq_dir / "gt" / "gt.txt", info.seq_length)
  assert np.sum(gt.conf == 0) > 50  # the point of this sequence
  rng = np.random.default_rng(0)
  keep = rng.random(len(gt.frame)) > 0.1
  ids = np.where((gt.ids % 3 == 0) & (gt.frame > info.seq_length // 2), gt.ids + 1000, gt.ids)
  boxes = gt.boxes + rng.normal(0, 4, gt.boxes.shape)
  boxes[:, 2:] = np.maximum(boxes[:, 2:], 2)
  out = tmp_path / "trackers" / "synth"
  out.mkdir(parents=True)
  (out / f"{seq}.txt").write_text("".join(
      f"{f},{i},{b[0]:.3f},{b[1]:.3f},{b[2]:.3f},{b[3]:.3f},1,-1,-1,-1\n"
      for f, i, b in zip(gt.frame[keep], ids[keep], boxes[keep])))
  te_seq, _, _ = _trackeval_eval(DATA / "MOT15" / "train", tmp_path / "trackers", "synth",
                                 (seq,), "MOT15")
  per_seq, _ = M.evaluate_folders([seq_dir], out)
  assert per_seq[seq]["benchmark"] == "MOT15"
  assert_matches_trackeval(per_seq[seq], te_seq[seq], seq)
  # The boxes on ignored (flag-0) people are false positives, as in TrackEval.
  assert per_seq[seq]["FP"] >= 0.8 * np.sum(keep & (gt.conf == 0))


def _motmetrics_summary(prep: dict, names):
  mm = pytest.importorskip("motmetrics")
  accs = []
  for name in names:
    data = prep[name]
    acc = mm.MOTAccumulator(auto_id=True)
    for g, h, sim in zip(data["gt_ids"], data["tracker_ids"], data["similarity_scores"]):
      dist = 1.0 - np.asarray(sim, np.float64)
      dist[np.asarray(sim) < 0.5] = np.nan
      acc.update(g, h, dist)
    accs.append(acc)
  mh = mm.metrics.create()
  return mh.compute_many(accs, names=list(names), metrics=mm.metrics.motchallenge_metrics,
                         generate_overall=True)


@needs_data
@pytest.mark.parametrize("tracker", TRACKERS)
@pytest.mark.slow
def test_mot17_against_motmetrics(tracker):
  """Bounded differences to py-motmetrics (reasons in the module docstring)."""
  _, _, prep = mot17_trackeval(tracker)
  summary = _motmetrics_summary(prep, MOT17_SEQS)
  per_seq, comb = mot17_ours(tracker)
  rows = [(s, per_seq[s], 2, 3, 1) for s in MOT17_SEQS] + [("OVERALL", comb, 5, 8, 3)]
  for name, ours, max_idsw, max_mt, max_fpfn in rows:
    m = summary.loc[name]
    assert ours["IDF1"] == pytest.approx(100 * m["idf1"], abs=1e-6), name
    assert abs(ours["MOTA"] - 100 * m["mota"]) < 0.05, name
    assert abs(ours["IDsw"] - m["num_switches"]) <= max_idsw, name
    assert abs(ours["MT"] - m["mostly_tracked"]) <= max_mt, name
    assert abs(ours["ML"] - m["mostly_lost"]) <= max_mt, name
    assert abs(ours["FP"] - m["num_false_positives"]) <= max_fpfn, name
    assert abs(ours["FN"] - m["num_misses"]) <= max_fpfn, name
    assert abs(ours["Frag"] - m["num_fragmentations"]) <= 0.25 * ours["Frag"] + 2, name
    assert abs(ours["MOTP"] - 100 * (1 - m["motp"])) < 0.5, name


@needs_data
@pytest.mark.slow
def test_tud_campus_against_motmetrics():
  _, _, prep = tud_trackeval()
  m = _motmetrics_summary(prep, ("TUD-Campus",)).loc["TUD-Campus"]
  r = tud_ours()[0]["TUD-Campus"]
  assert (r["FP"], r["FN"], r["IDsw"]) == (m["num_false_positives"], m["num_misses"],
                                          m["num_switches"])
  assert r["MOTA"] == pytest.approx(100 * m["mota"], abs=1e-6)
  assert r["IDF1"] == pytest.approx(100 * m["idf1"], abs=1e-6)
