"""Cross-validation by sequence (experiments/cv_2d.py) and the two-tracker diagnostic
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

import cv_2d  # noqa: E402

TINY = ["data.kitti_train_seqmap=''", "model.hidden_size=8", "model.head_hidden=4",
        "batch_size=16", "eval_windows=16", "model.num_anchors=3", "log_every=1"]


def _seqs(*names):
  out = []
  for n in names:
    bench = "MOT15" if not n.startswith("MOT17") else "MOT17"
    out.append(cv_2d.MotSequence(bench, n, Path("/nowhere") / bench / "train" / n))
  return out


def test_leave_one_out_folds_hold_out_each_sequence_once_with_its_kitti_twin():
  seqs = _seqs("MOT17-02-FRCNN", "MOT17-10-FRCNN", "KITTI-13", "KITTI-17", "TUD-Campus")
  folds = cv_2d.make_folds(seqs)
  assert [f.name for f in folds] == [s.name for s in seqs]
  assert [len(f.held_out) for f in folds] == [1] * 5
  twins = {f.name: f.kitti_excluded for f in folds}
  assert twins["KITTI-17"] == ("0017",) and twins["KITTI-13"] == ("0013",)
  assert twins["TUD-Campus"] == () and twins["MOT17-10-FRCNN"] == ()


def test_k_folds_partition_the_sequences_and_depend_on_the_seed():
  seqs = _seqs(*[f"S{i}" for i in range(7)])
  folds = cv_2d.make_folds(seqs, 3, seed=0)
  names = [s.name for f in folds for s in f.held_out]
  assert sorted(names) == sorted(s.name for s in seqs) and len(folds) == 3
  assert sorted(len(f.held_out) for f in folds) == [2, 2, 3]
  other = cv_2d.make_folds(seqs, 3, seed=1)
  assert [f.name for f in other] != [f.name for f in folds]
  for bad in (1, -1, 8):
    with pytest.raises(ValueError, match="--folds"):
      cv_2d.make_folds(seqs, bad)


@pytest.mark.slow
def test_fold_config_trains_on_the_others_and_keys_by_content(tmp_path):
  from mot_jax import config_utils
  seqs = _seqs("MOT17-02-FRCNN", "MOT17-10-FRCNN", "KITTI-17", "TUD-Campus")
  base = config_utils.apply_overrides(config_utils.load_config_file(cv_2d.DEFAULT_CONFIG),
                                      ["num_steps=10"])
  folds = {f.name: f for f in cv_2d.make_folds(seqs)}
  kitti = ["0000", "0017", "0020"]
  cfg, key = cv_2d.fold_train_config(base, folds["KITTI-17"], seqs, kitti, tmp_path)
  d = cfg.data
  assert d.mot17_train == ("MOT17-02-FRCNN", "MOT17-10-FRCNN") and d.mot17_val == ()
  assert d.mot15_train == ("TUD-Campus",) and d.mot15_val == ("KITTI-17",)
  assert d.kitti_val_seqmap == ""
  # Its KITTI twin 0017 leaves the training set: a seqmap of the others.
  seqmap = Path(d.kitti_train_seqmap)
  assert seqmap.is_absolute() and seqmap.is_relative_to(tmp_path)
  from mot_jax.data import kitti as kitti_io
  assert kitti_io.read_seqmap(seqmap) == ["0000", "0020"]
  # The key depends on the content (steps, sequences), not on where the seqmap was written.
  _, key_elsewhere = cv_2d.fold_train_config(base, folds["KITTI-17"], seqs, kitti,
                                             tmp_path / "other")
  assert key_elsewhere == key
  cfg10, key10 = cv_2d.fold_train_config(base, folds["MOT17-10-FRCNN"], seqs, kitti, tmp_path)
  assert cfg10.data.kitti_train_seqmap == base.data.kitti_train_seqmap and key10 != key
  _, key_steps = cv_2d.fold_train_config(dataclasses.replace(base, num_steps=11),
                                         folds["KITTI-17"], seqs, kitti, tmp_path)
  assert key_steps != key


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
  return metrics.combine([r])


@pytest.mark.slow
def test_keys_added_later_leave_the_cache_key_alone_at_their_defaults(tmp_path):
  from mot_jax import config_utils
  seqs = _seqs("MOT17-02-FRCNN", "TUD-Campus")
  # Every later key at the value it had before it existed (the training default is now
  # delta_norm="box" and observe="filtered", which are part of the key).
  base = config_utils.apply_overrides(config_utils.load_config_file(cv_2d.DEFAULT_CONFIG),
                                      ["num_steps=10", "model.delta_norm='image'",
                                       "model.observe='detection'"])
  fold = cv_2d.make_folds(seqs)[0]
  cfg, key = cv_2d.fold_train_config(base, fold, seqs, ["0000"], tmp_path)
  # The key is the hash of the config without the later keys (as computed before they existed).
  keyed = config_utils.to_dict(cfg)
  keyed["data"]["kitti_train_seqmap"] = ["0000"]
  for group, keys in cv_2d.KEYS_ADDED_LATER.items():
    for k in keys:
      del keyed[group][k]
  assert key == cv_2d.hash_of(keyed)
  box = config_utils.apply_overrides(base, ["model.delta_norm='box'"])
  box_cfg, box_key = cv_2d.fold_train_config(box, fold, seqs, ["0000"], tmp_path)
  keyed = config_utils.to_dict(box_cfg)
  keyed["data"]["kitti_train_seqmap"] = ["0000"]
  for group, keys in cv_2d.KEYS_ADDED_LATER.items():
    for k in keys:
      if not (group, k) == ("model", "delta_norm"):
        del keyed[group][k]
  assert box_key != key and box_key == cv_2d.hash_of(keyed)
  moved = config_utils.apply_overrides(base, ["model.coast_mode='velocity'"])
  assert cv_2d.fold_train_config(moved, fold, seqs, ["0000"], tmp_path)[1] != key


@pytest.mark.slow
def test_model_variant_copies_the_weights_with_a_changed_config(tmp_path):
  import jax
  from mot_jax.motion import lstm
  cfg = lstm.LSTMConfig(hidden_size=8, head_hidden=4)
  params = lstm.init_params(cfg, jax.random.key(0))
  lstm.save_weights(tmp_path / "fold" / "lstm_2d", params, cfg)
  same = cv_2d.model_variant(tmp_path / "fold" / "lstm_2d", "abc", [], tmp_path)
  assert same == (tmp_path / "fold" / "lstm_2d", "abc")
  path, key = cv_2d.model_variant(tmp_path / "fold" / "lstm_2d", "abc",
                                  ["coast_mode='velocity'", "coast_after=3"], tmp_path)
  assert key.startswith("abc-") and path.parent.parent == tmp_path / "variants"
  got_params, got = lstm.load_weights(path)
  assert got == dataclasses.replace(cfg, coast_mode="velocity", coast_after=3)
  assert path.with_suffix(".msgpack").read_bytes() == \
      (tmp_path / "fold" / "lstm_2d.msgpack").read_bytes()
  other = cv_2d.model_variant(tmp_path / "fold" / "lstm_2d", "abc", ["coast_mode='freeze'"],
                              tmp_path)[1]
  assert other != key
  with pytest.raises(Exception, match="coast_mode"):
    cv_2d.model_variant(tmp_path / "fold" / "lstm_2d", "abc", ["coast_mode='bogus'"],
                        tmp_path)


def test_paired_bootstrap_interval():
  kalman = [_fake_result(50 + i, 10, 10, 5) for i in range(6)]
  same = cv_2d.paired_bootstrap(kalman, kalman, num=200, seed=0)
  for m in cv_2d.METRICS:
    assert same[m] == (0.0, 0.0, 0.0)
  # The LSTM has one more IDsw in every fold: the difference is exactly +6 pooled, and every
  # resample of 6 folds also sums to +6.
  lstm = [_fake_result(50 + i, 10, 10, 6) for i in range(6)]
  res = cv_2d.paired_bootstrap(lstm, kalman, num=200, seed=0)
  assert res["IDsw"] == (6.0, 6.0, 6.0)
  # Mixed signs: the interval brackets the pooled difference and is not a point.
  lstm = [_fake_result(50 + i + (4 if i % 2 else -4), 10, 10, 5) for i in range(6)]
  res = cv_2d.paired_bootstrap(lstm, kalman, num=500, seed=0)
  d, lo, hi = res["IDF1"]
  assert lo < d < hi and lo < 0 < hi
  assert cv_2d.paired_bootstrap(lstm, kalman, num=500, seed=0) == res
  with pytest.raises(ValueError, match="same non-empty"):
    cv_2d.paired_bootstrap(lstm[:2], kalman, num=10)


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
def test_cv_runs_resumes_and_reports(syn_root, tmp_path, monkeypatch):
  work = tmp_path / "cv"
  res = cv_2d.run_cv(syn_root, work, steps=2, train_overrides=TINY, bootstrap=50)
  assert [r["name"] for r in res["folds"]] == ["syn-0", "syn-1"]
  assert set(res["pooled"]) == {"all", "MOT17", "MOT15"}
  for r in res["folds"]:
    assert set(r["next_frame"]) == {"mot17" if r["name"] == "syn-0" else "mot15"}
    for tracker in ("lstm", "kalman"):
      assert 0 <= r[tracker]["HOTA"] <= 100 and r[tracker]["IDsw"] >= 0
  d, lo, hi = res["pooled"]["all"]["HOTA"]
  assert lo <= d <= hi
  assert res["pooled"]["all"]["lstm"]["num_gt_dets"] == sum(
      r["lstm"]["num_gt_dets"] for r in res["folds"])
  # Each fold's model trained without its held-out sequence.
  for r in res["folds"]:
    saved = json.loads((work / "train" / r["train_key"] / "config.json").read_text())
    trained_on = saved["data"]["mot17_train"] + saved["data"]["mot15_train"]
    assert r["name"] not in trained_on and len(trained_on) == 1
  table = cv_2d.format_report(res)
  assert "| syn-0 |" in table and "| all | 2 |" in table

  # A rerun trains and tracks nothing and gives the same numbers.
  from mot_jax import runner
  from mot_jax.training import train_motion

  def fail(*a, **k):
    raise AssertionError("a finished fold was redone")

  monkeypatch.setattr(train_motion, "train_and_evaluate", fail)
  monkeypatch.setattr(runner, "track_many", fail)
  again = cv_2d.run_cv(syn_root, work, steps=2, train_overrides=TINY, bootstrap=50)
  assert again["pooled"]["all"]["HOTA"] == res["pooled"]["all"]["HOTA"]
  # A tracker override is a new cache entry (tracking only, not training).
  with pytest.raises(AssertionError, match="redone"):
    cv_2d.run_cv(syn_root, work, steps=2, train_overrides=TINY, bootstrap=50,
                 lstm_overrides=["tracker.max_age=5"], only=["syn-1"])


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
  # Reporting the detection itself (output_box=detection; the association is the same), each
  # reported row's box is the det.txt row its track took or was born from: the trace must name
  # that row for that track, and no row twice in a frame.
  t = diagnose_2d.trace_tracker("K", "kalman", ["tracker.output_box=detection"], syn_seq)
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
