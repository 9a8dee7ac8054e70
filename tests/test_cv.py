"""Cross-validation by sequence (the sweep of experiments/sweeps/cv_2d.py, run by
experiments/cv_2d.py) and the two-tracker diagnostic
(experiments/diagnose_2d.py), on tiny synthetic sequences."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))

import cv_2d  # noqa: E402  (experiments/cv_2d.py: the CV sweep with the lever flags)

from mot_jax.sweep import tables, train  # noqa: E402
from mot_jax.sweep import run as sweep_run  # noqa: E402
from mot_jax.sweep.sources import SeqRef  # noqa: E402

TINY = ["data.kitti_train_seqmap=''", "model.hidden_size=8", "model.head_hidden=4",
        "batch_size=16", "eval_windows=16", "model.num_anchors=3", "log_every=1"]


def _seqs(*names):
  return [SeqRef("mot", n, f"/nowhere/{n}", "MOT17" if n.startswith("MOT17") else "MOT15")
          for n in names]


def _sweep_of(seqs, folds):
  from mot_jax.sweep import Entry, Sweep
  return Sweep(name="t", entries=(Entry("k"),), sequences=tuple(s.name for s in seqs),
               folds=folds, seed=0)


def test_leave_one_out_folds_hold_out_each_sequence_once():
  seqs = _seqs("MOT17-02-FRCNN", "MOT17-10-FRCNN", "KITTI-13", "KITTI-17", "TUD-Campus")
  folds = sweep_run.make_folds(_sweep_of(seqs, "loso"), seqs)
  assert [f.name for f in folds] == [s.name for s in seqs]
  assert [f.test for f in folds] == [(s.name,) for s in seqs]
  assert all(len(f.select) == 4 and f.name not in f.select for f in folds)
  assert train.kitti_twin(seqs[3]) == "0017" and train.kitti_twin(seqs[4]) is None


def test_k_folds_partition_the_sequences_and_depend_on_the_seed():
  import dataclasses as dc
  seqs = _seqs(*[f"S{i}" for i in range(7)])
  folds = sweep_run.make_folds(_sweep_of(seqs, 3), seqs)
  names = [n for f in folds for n in f.test]
  assert sorted(names) == sorted(s.name for s in seqs) and len(folds) == 3
  assert sorted(len(f.test) for f in folds) == [2, 2, 3]
  other = sweep_run.make_folds(dc.replace(_sweep_of(seqs, 3), seed=1), seqs)
  assert [f.name for f in other] != [f.name for f in folds]
  from mot_jax.errors import ConfigError
  with pytest.raises(ConfigError, match="folds"):
    sweep_run.make_folds(_sweep_of(seqs, 8), seqs)
  with pytest.raises(ConfigError, match="folds"):
    _sweep_of(seqs, 1)


@pytest.mark.slow
def test_fold_config_trains_on_the_others_and_keys_by_content(tmp_path):
  from mot_jax import config_utils
  from mot_jax.data import kitti as kitti_io
  seqs = _seqs("MOT17-02-FRCNN", "MOT17-10-FRCNN", "KITTI-17", "TUD-Campus")
  base = config_utils.apply_overrides(config_utils.load_config_file(
      str(ROOT / "experiments" / "configs" / "lstm_2d.py")), ["num_steps=10"])
  root = tmp_path / "data"
  (root / "KITTI" / "tracking" / "splits").mkdir(parents=True)
  (root / "KITTI" / "tracking" / "splits" / "train.seqmap").write_text(
      "0000 empty 000000 000010\n0017 empty 000000 000010\n0020 empty 000000 000010\n")
  by = {s.name: s for s in seqs}
  held = [by["KITTI-17"]]
  rest = [s for s in seqs if s.name != "KITTI-17"]
  cfg, keyed = train.fold_config(base, rest, held, root, tmp_path / "w")
  d = cfg.data
  assert d.mot17_train == ("MOT17-02-FRCNN", "MOT17-10-FRCNN") and d.mot17_val == ()
  assert d.mot15_train == ("TUD-Campus",) and d.mot15_val == ("KITTI-17",)
  assert d.kitti_val_seqmap == ""
  # Its KITTI twin 0017 leaves the training set: a seqmap of the others.
  seqmap = Path(d.kitti_train_seqmap)
  assert seqmap.is_absolute() and kitti_io.read_seqmap(seqmap) == ["0000", "0020"]
  key = train.job_key("motion2d", keyed, root)
  # The key depends on the content (steps, sequences), not on where the seqmap was written.
  _, keyed_elsewhere = train.fold_config(base, rest, held, root, tmp_path / "other")
  assert train.job_key("motion2d", keyed_elsewhere, root) == key
  cfg10, keyed10 = train.fold_config(base, [s for s in seqs if s.name != "MOT17-10-FRCNN"],
                                     [by["MOT17-10-FRCNN"]], root, tmp_path / "w")
  assert cfg10.data.kitti_train_seqmap == base.data.kitti_train_seqmap
  assert train.job_key("motion2d", keyed10, root) != key
  _, keyed_steps = train.fold_config(dataclasses.replace(base, num_steps=11), rest, held, root,
                                     tmp_path / "w")
  assert train.job_key("motion2d", keyed_steps, root) != key


def test_weights_variant_copies_the_weights_with_a_changed_config(tmp_path):
  import jax
  from mot_jax.motion import lstm
  cfg = lstm.LSTMConfig(hidden_size=8, head_hidden=4)
  params = lstm.init_params(cfg, jax.random.key(0))
  run_dir = tmp_path / "train" / "abc"
  lstm.save_weights(run_dir / "lstm_2d", params, cfg)
  assert train.weights_variant("motion2d", run_dir, [], tmp_path) == run_dir / "lstm_2d"
  path = train.weights_variant("motion2d", run_dir, ["coast_mode='velocity'", "coast_after=3"],
                               tmp_path)
  assert path.parent.name.startswith("abc-") and path.parent.parent == tmp_path / "variants"
  _, got = lstm.load_weights(path)
  assert got == dataclasses.replace(cfg, coast_mode="velocity", coast_after=3)
  assert path.with_suffix(".msgpack").read_bytes() == (run_dir / "lstm_2d.msgpack").read_bytes()
  other = train.weights_variant("motion2d", run_dir, ["coast_mode='freeze'"], tmp_path)
  assert other != path
  with pytest.raises(Exception, match="coast_mode"):
    train.weights_variant("motion2d", run_dir, ["coast_mode='bogus'"], tmp_path)


def _fake_result(idtp, idfp, idfn, idsw, htp=10.0):
  """A metrics dict with the counts combine() sums (HOTA from one TP/FN/FP triple)."""
  from mot_jax.eval import metrics
  r = {k: 0 for k in metrics.COUNT_KEYS}
  r.update(IDTP=idtp, IDFP=idfp, IDFN=idfn, IDsw=idsw, TP=idtp, FN=idfn, FP=idfp,
           MOTP_sum=0.0)
  a = len(metrics.ALPHAS)
  for k in metrics.ALPHA_COUNT_KEYS:
    r[k] = np.zeros(a)
  r["HOTA_TP"], r["HOTA_FN"], r["HOTA_FP"] = np.full(a, htp), np.full(a, 5.0), np.full(a, 5.0)
  r["AssA_sum"] = np.full(a, 0.5 * htp)
  return {"metrics": metrics.combine([r])}


METRICS = ("HOTA", "IDF1", "IDsw")


def _boot(row, ref, num):
  return tables.paired_bootstrap("mot", [[c] for c in row], [[c] for c in ref], METRICS, num, 0)


def test_paired_bootstrap_interval():
  kalman = [_fake_result(50 + i, 10, 10, 5) for i in range(6)]
  for m, v in _boot(kalman, kalman, 200).items():
    assert v == (0.0, 0.0, 0.0), m
  # The LSTM has one more IDsw in every fold: the difference is exactly +6 pooled, and every
  # resample of 6 folds also sums to +6.
  lstm = [_fake_result(50 + i, 10, 10, 6) for i in range(6)]
  assert _boot(lstm, kalman, 200)["IDsw"] == (6.0, 6.0, 6.0)
  # Mixed signs: the interval brackets the pooled difference and is not a point.
  lstm = [_fake_result(50 + i + (4 if i % 2 else -4), 10, 10, 5) for i in range(6)]
  res = _boot(lstm, kalman, 500)
  d, lo, hi = res["IDF1"]
  assert lo < d < hi and lo < 0 < hi
  assert _boot(lstm, kalman, 500) == res
  assert tables.wins("mot", [[c] for c in lstm], [[c] for c in kalman], "IDF1") == 3


@pytest.fixture(scope="module")
def syn_root(tmp_path_factory):
  from mot_jax import synthetic
  root = tmp_path_factory.mktemp("cvdata")
  for i, bench in enumerate(["MOT17", "MOT15"]):
    synthetic.generate_sequence(root / bench / "train",
                                synthetic.SceneConfig(seed=i, num_frames=30, num_objects=6),
                                name=f"syn-{i}", write_images=False)
  return root


@pytest.mark.slow
def test_cv_sweep_trains_per_fold_resumes_and_reports(syn_root, tmp_path, monkeypatch):
  work = tmp_path / "cv"
  sweep = dataclasses.replace(cv_2d.cv_sweep(steps=2, train_overrides=TINY), bootstrap=50)
  res = sweep_run.run_sweep(sweep, work, tmp_path / "out", data_root=syn_root, progress=False)
  assert [f["fold"] for f in res["folds"] if f["family"] == "lstm"] == ["syn-0", "syn-1"]
  assert {p["set"] for p in res["pooled"]} == {"all", "MOT17", "MOT15"}
  rows = {(p["set"], p["row"]): p for p in res["pooled"]}
  d, lo, hi = rows[("all", "lstm")]["diff"]["HOTA"]
  assert lo <= d <= hi and 0 <= rows[("all", "lstm")]["metrics"]["HOTA"] <= 100
  # Each fold's model trained without its held-out sequence, tracked with its own weights.
  jobs = sorted((work / "train").iterdir())
  assert len(jobs) == 2
  for job in jobs:
    saved = json.loads((job / "config.json").read_text())
    trained_on = saved["data"]["mot17_train"] + saved["data"]["mot15_train"]
    held = saved["data"]["mot17_val"] + saved["data"]["mot15_val"]
    assert len(trained_on) == 1 and len(held) == 1 and trained_on != held
  md = (tmp_path / "out" / "sweep.md").read_text()
  assert "| all | lstm | 2 |" in md and "| syn-0 | lstm |" in md

  # A rerun trains and tracks nothing and gives the same numbers.
  from mot_jax.sweep import cells
  from mot_jax.training import train_motion

  def fail(*a, **k):
    raise AssertionError("a finished cell or job was redone")

  monkeypatch.setattr(train_motion, "train_and_evaluate", fail)
  monkeypatch.setitem(cells.FUNCTIONS, "track", fail)
  again = sweep_run.run_sweep(sweep, work, tmp_path / "out", data_root=syn_root,
                              progress=False)
  assert again["pooled"] == res["pooled"]
  # A tracker override is a new cell (tracking only, not training).
  monkeypatch.setitem(cells.FUNCTIONS, "track", cells.track_cell)
  more = cv_2d.cv_sweep(steps=2, train_overrides=TINY, lstm_overrides=["tracker.max_age=5"])
  sweep_run.run_sweep(dataclasses.replace(more, bootstrap=50), work, tmp_path / "out2",
                      data_root=syn_root, progress=False)


# ----------------------------------------------------------------------------- diagnose_2d

import diagnose_2d  # noqa: E402


@pytest.fixture(scope="module")
def syn_seq(tmp_path_factory):
  from mot_jax import synthetic
  from mot_jax.data import motchallenge as mc
  root = tmp_path_factory.mktemp("diag")
  path = synthetic.generate_sequence(root, synthetic.SceneConfig(seed=3, num_frames=40),
                                     name="syn-d")
  return mc.load_sequence(path, need_gt=True)


def _trace(name, frame, ids, boxes):
  from mot_jax.data import motchallenge as mc
  rows = mc.TrackRows(frame=np.asarray(frame, np.int64), ids=np.asarray(ids, np.int64),
                      boxes=np.asarray(boxes, np.float64), scores=np.ones(len(frame)),
                      path=name)
  z = np.zeros(0, np.int64)
  return diagnose_2d.Trace(name, rows, z, z, np.zeros((0, 4)), z, np.zeros(0, bool))


def _two_long_ids(gt, start):
  counts = {i: int(np.sum((gt.ids == i) & (gt.frame >= start))) for i in np.unique(gt.ids)}
  a, b = sorted(counts, key=lambda i: -counts[i])[:2]
  return int(a), int(b)


@pytest.mark.slow
def test_identity_view_and_events_for_a_swap_a_second_id_and_a_lost_track(syn_seq):
  gt, n = syn_seq.gt, syn_seq.info.seq_length
  perfect = _trace("gt", gt.frame, gt.ids, gt.boxes)
  view = diagnose_2d.identity_view(gt, perfect.rows, n)
  assert view.idtp.sum() == view.n_gt and view.covered.all()
  np.testing.assert_array_equal(view.main, view.gt_ids)
  g1, g2 = _two_long_ids(gt, 21)
  # Swap: from frame 21 on, g1 and g2 exchange ids.
  ids = gt.ids.copy()
  late = gt.frame >= 21
  ids[late & (gt.ids == g1)], ids[late & (gt.ids == g2)] = g2, g1
  res = diagnose_2d.diagnose(syn_seq, perfect, _trace("swapped", gt.frame, ids, gt.boxes), top=2)
  assert res["idf1"]["gt"] == 100.0 and res["idf1"]["swapped"] < 100.0
  assert {i["gt_id"] for i in res["identities"]} == {g1, g2}
  for ident in res["identities"]:
    assert ident["idtp"][0] > ident["idtp"][1]
    events = ident["events"]
    assert events and {e["category"] for e in events} == {"swap"}
    assert {e["loser"] for e in events} == {"swapped"}
    # The events span the frames the swapped tracker does not cover (the IDTP difference:
    # the reference covers all), all of them frames where its id is not the assigned one (a
    # few such frames still count as covered where the two people overlap at IoU >= 0.5).
    g = ident["gt_id"]
    wrong = np.sum((gt.ids == g) & (ids != ident["main"][1]))
    assert sum(e["frames"] for e in events) == ident["idtp"][0] - ident["idtp"][1] <= wrong
  assert set(res["counts"]) == {"swapped: swap"}
  # A second id: g1's rows from frame 21 on carry a new id (born at 21).
  ids = gt.ids.copy()
  ids[late & (gt.ids == g1)] = 999
  res = diagnose_2d.diagnose(syn_seq, perfect, _trace("reborn", gt.frame, ids, gt.boxes), top=1)
  (ident,) = res["identities"]
  assert ident["gt_id"] == g1
  assert {e["category"] for e in ident["events"]} == {"second id"}
  assert sum(e["frames"] for e in ident["events"]) == ident["idtp"][0] - ident["idtp"][1]
  # Lost: g1's rows after frame 20 are gone (and the trace has no live track for it).
  keep = ~(late & (gt.ids == g1))
  res = diagnose_2d.diagnose(syn_seq, perfect,
                             _trace("lost", gt.frame[keep], gt.ids[keep], gt.boxes[keep]), top=1)
  (ident,) = res["identities"]
  assert {e["category"] for e in ident["events"]} == {"lost"}
  assert sum(e["frames"] for e in ident["events"]) == np.sum(late & (gt.ids == g1))
  assert "| lost: lost |" in diagnose_2d.format_report(res)


def test_divergences_split_runs_at_winner_changes():
  def view(covered, frames=np.arange(1, 8)):
    return diagnose_2d.IdentityView(
        np.array([1]), np.array([1]), np.array([0]), 0, 0, np.asarray(frames),
        np.ones(7, np.int64), np.zeros((7, 4)), np.asarray(covered, bool), np.full(7, -1),
        np.zeros(7), {}, {})
  a = view([1, 0, 0, 1, 1, 1, 0])
  b = view([1, 1, 1, 0, 0, 1, 1])
  assert diagnose_2d.divergences(a, b, 1) == [(1, 2, 1), (3, 4, 0), (6, 6, 1)]
  # A gap in the identity's frames (2 -> 4) splits a run.
  frames = [1, 2, 4, 5, 6, 7, 8]
  a, b = view([1, 0, 0, 1, 1, 1, 0], frames), view([1, 1, 1, 0, 0, 1, 1], frames)
  assert diagnose_2d.divergences(a, b, 1) == [(1, 1, 1), (2, 2, 1), (3, 4, 0), (6, 6, 1)]


@pytest.mark.slow
def test_trace_matches_tracker_run_and_records_predictions(syn_seq, tmp_path):
  from mot_jax import runner
  from mot_jax.data import motchallenge as mc
  t = diagnose_2d.trace_tracker("Kalman", "kalman", [], syn_seq)
  runner.track_many([syn_seq.root], tmp_path / "k", "kalman", progress=False)
  path = tmp_path / "k" / f"{syn_seq.name}.txt"
  diagnose_2d.check_same_rows(t, path, syn_seq.info.seq_length)  # the same rows as mot-jax track
  # Predictions exist for every reported track that was alive before its frame, with gaps.
  assert len(t.pred_frame) >= len(t.rows.frame) - len(np.unique(t.rows.ids)) * 3
  assert t.pred_gap.min() >= 1 and t.pred_matched.any() and not t.pred_matched.all()
  k = int(t.rows.frame[len(t.rows.frame) // 2])
  tid = int(t.rows.ids[len(t.rows.frame) // 2])
  box, gap, _ = t.prediction(k, tid)
  assert box.shape == (4,) and np.isfinite(box).all()
  reported = t.rows.boxes[(t.rows.frame == k) & (t.rows.ids == tid)][0]
  assert diagnose_2d.metrics.box_iou(box[None], reported[None])[0, 0] > 0.3
  lines = path.read_text().splitlines()
  path.write_text("\n".join(lines[:-1]) + "\n")
  with pytest.raises(ValueError, match="does not reproduce"):
    diagnose_2d.check_same_rows(t, path, syn_seq.info.seq_length)
  res = diagnose_2d.diagnose(syn_seq, t, t, top=2)
  assert all(not i["events"] for i in res["identities"])
  del mc


@pytest.mark.slow
def test_trace_records_which_detection_each_track_took(syn_seq):
  # Reporting the detection itself (output=detection; the association is the same), each
  # reported row's box is the det.txt row its track took or was born from: the trace must name
  # that row for that track, and no row twice in a frame.
  t = diagnose_2d.trace_tracker("K", "kalman", ["output=detection"], syn_seq)
  frames, ids, rows = t.took
  assert len(frames) >= len(t.rows.frame)
  for f in np.unique(frames):
    assert len(set(rows[frames == f].tolist())) == int(np.sum(frames == f))
  det = syn_seq.det
  checked = 0
  for f, tid, box in zip(t.rows.frame, t.rows.ids, t.rows.boxes):
    fd = np.flatnonzero(det.frame == f)
    j = np.flatnonzero(np.abs(det.boxes[fd] - box).max(axis=1) < 1e-3)
    assert len(j) >= 1
    assert t.taken_by(int(f), int(j[0])) == tid
    checked += 1
  assert checked > 50
  # detections_near lists the detections on an identity with the ids each tracker gave them.
  g = int(np.bincount(syn_seq.gt.ids).argmax())
  near = diagnose_2d.detections_near(syn_seq, t, t, g, 1, 40)
  assert near and all(d["iou_g"] >= 0.3 and d["a_id"] == d["b_id"] for d in near)
  assert any(d["a_id"] >= 0 for d in near)


@pytest.mark.slow
def test_diagnose_command_writes_report_and_sheet(syn_seq, tmp_path, capsys):
  out = tmp_path / "out"
  rc = diagnose_2d.main([str(syn_seq.root), "--a-config", "kalman", "--a-name", "K1",
                         "--a-set", "tracker.max_age=3", "--b-config", "kalman",
                         "--top", "3", "--out", str(out)])
  assert rc in (0, None)
  report = (out / "report.md").read_text()
  assert report.startswith("# syn-d: K1 vs Kalman")
  data = json.loads((out / "report.json").read_text())
  assert len(data["identities"]) == 3
  if any(i["events"] for i in data["identities"]):
    assert (out / "sheet.jpg").stat().st_size > 1000
