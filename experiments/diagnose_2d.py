"""Where one tracker loses IDF1 to another on a sequence: identities, events, predictions.

    python experiments/diagnose_2d.py ../shared/data/MOT17/train/MOT17-10-FRCNN \\
        --a-config lstm --a-set lstm.weights=runs/cv_2d/train/KEY/lstm_2d --a-name LSTM \\
        --b-config kalman --b-name Kalman --out out/diagnose_2d/MOT17-10

Both trackers run on the sequence through their own frame loop (``Tracker.step``, the loop
``Tracker.run`` uses), which also records every live track's prediction into each frame and
its gap (frames since its last match). ``--a-results DIR`` / ``--b-results DIR`` name result
folders (e.g. the CV run's) that the re-run must reproduce row for row (it is an error
otherwise), so the table explains those files.

IDF1 per identity: the evaluator's identity assignment (TrackEval's identity.py: one hyp id per
gt id, maximising IDTP) gives each gt id g a hyp id h*(g); g is *covered* in frame t when
h*(g)'s box overlaps g's at IoU >= 0.5, and IDTP = the covered frames summed over g (checked
against :func:`mot_jax.eval.metrics.evaluate_sequence`). g's IDF1 contribution is
2 IDTP_g / (gt boxes + hyp boxes) in IDF1 points. The identities whose contributions differ
most are listed; for each, the runs of frames where one tracker covers g and the other does
not (a *divergence*), with what the loser had there and a category:

* ``swap``: the loser covers g with another hyp id that also covers another gt id at some
  time in the sequence (identities exchanged or shared, e.g. at a crossing);
* ``second id``: with another hyp id that covers only g (one person, two ids: a new track
  born after the assigned one was lost, or the other way round);
* ``coasting drift``: nothing covers g; the loser's h*(g) took no detection in that frame and
  its prediction misses g (IoU < 0.5): it coasts away from the object;
* ``coasting miss``: the same, but the prediction is still on g (IoU >= 0.5): no detection
  was matched (a detector miss or a failed match) and coasting boxes are not reported;
* ``matched elsewhere``: h*(g) took a detection that does not cover g;
* ``lost``: nothing covers g and no track follows it: h*(g) is not alive (deleted, or not
  born yet) and neither is the last id that covered g before.

Where h*(g) is not alive yet, the last id that covered g stands in for it (the "loser had"
column says which), so an identity that moves to a new id after drifting shows the drift.

Each row also gives, for both trackers, the gap of the track that follows g (h*(g), or the
stand-in above) and the IoU / centre error of its prediction into that frame, and the median gt motion in that frame (px / frame; a moving camera moves
every box). Under each identity, a table lists for the first ``--trace-frames`` frames of each
event (from the frame before it) every detection on the identity (IoU >= 0.3 with its gt box):
its IoU with that box and with the other gt box it overlaps most, and the track id each
tracker gave it (taken or born from; -1 = none), which shows who took the detection the loser
missed. A contact sheet shows the event frames that have images (both trackers' boxes side
by side, the identity's gt box in white).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from mot_jax import errors
from mot_jax.data import motchallenge as mc
from mot_jax.eval import metrics
from mot_jax.errors import InputError

IOU = metrics.IOU_THRESHOLD
CATEGORIES = ("swap", "second id", "coasting drift", "coasting miss", "matched elsewhere",
              "lost")


@dataclasses.dataclass(frozen=True)
class Trace:
  """One tracker's run: its reported rows and every live track's prediction per frame."""
  name: str
  rows: mc.TrackRows  # reported: frame, ids, boxes x, y, w, h (pixels), scores
  pred_frame: np.ndarray  # [P] int64
  pred_id: np.ndarray  # [P] int64 track id
  pred_box: np.ndarray  # [P, 4] x, y, w, h: the prediction into pred_frame
  pred_gap: np.ndarray  # [P] int64 frames since the track's last match (1 = matched last frame)
  pred_matched: np.ndarray  # [P] bool: the track took a detection in pred_frame
  # (frame, track id, row of the frame's detections in det.txt order) of every detection a
  # track took or was born from, [Q] int64 each
  took: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.zeros(0, np.int64),) * 3

  def taken_by(self, frame: int, det: int) -> int:
    """The track id that took (or was born from) row ``det`` of a frame's detections, or -1."""
    f, ids, rows = self.took
    hit = np.flatnonzero((f == frame) & (rows == det))
    return int(ids[hit[0]]) if len(hit) else -1

  def prediction(self, frame: int, track_id: int):
    """(box [4], gap, matched) of a track's prediction into a frame, or None when the track
    was not alive before that frame."""
    hit = np.flatnonzero((self.pred_frame == frame) & (self.pred_id == track_id))
    if not len(hit):
      return None
    i = hit[0]
    return self.pred_box[i], int(self.pred_gap[i]), bool(self.pred_matched[i])


def trace_tracker(name: str, config: str, overrides, seq: mc.Sequence) -> Trace:
  """Runs a tracker config over a sequence frame by frame, recording its predictions."""
  import jax
  from mot_jax.config import build_tracker, load_config
  tracker = build_tracker(load_config(config, list(overrides)))
  state = tracker.init((seq.info.im_width, seq.info.im_height))
  rows, preds, taken = [], [], []
  for k, (boxes, scores, classes, image) in enumerate(
      seq.iter_frames(images=tracker.needs_images), start=1):
    before = state.table
    alive = before.alive.copy()
    ids, tsu = before.track_id[alive].copy(), before.time_since_update[alive].copy()
    state, tracks = tracker.step(state, boxes, scores, classes, image)
    # The call that took frame k predicted every slot into frame k (slots keep their index).
    pred = np.asarray(jax.device_get(state.slots.pred))[:len(alive)][alive]
    after = state.table
    took = (after.time_since_update[:len(alive)][alive] == 0) & \
        (after.track_id[:len(alive)][alive] == ids)
    preds.append((np.full(len(ids), k), ids, tracker.geometry.to_user(pred), tsu + 1, took))
    # Frame k's association indexes, per slot, the matchable detections (score at least the
    # threshold) in their det.txt order: map it back to the frame's rows.
    matchable = np.flatnonzero(np.asarray(scores) >= tracker.cfg.det_score_threshold)
    slot = np.flatnonzero(state.pending.det_index >= 0)
    taken.append((np.full(len(slot), k), after.track_id[slot],
                  matchable[state.pending.det_index[slot]]))
    rows.append((np.full(len(tracks.ids), k), tracks.ids, tracks.boxes, tracks.scores))
  cat = lambda parts, i, shape: (np.concatenate([p[i] for p in parts]) if parts
                                 else np.zeros(shape))
  res = mc.TrackRows(frame=cat(rows, 0, 0).astype(np.int64), ids=cat(rows, 1, 0).astype(np.int64),
                     boxes=cat(rows, 2, (0, 4)).astype(np.float64).reshape(-1, 4),
                     scores=cat(rows, 3, 0).astype(np.float64), path=f"<{name}>")
  return Trace(name, res, cat(preds, 0, 0).astype(np.int64), cat(preds, 1, 0).astype(np.int64),
               cat(preds, 2, (0, 4)).astype(np.float64).reshape(-1, 4),
               cat(preds, 3, 0).astype(np.int64), cat(preds, 4, 0).astype(bool),
               tuple(cat(taken, i, 0).astype(np.int64) for i in range(3)))


def check_same_rows(trace: Trace, path: Path, num_frames: int) -> None:
  """Raises unless a result file holds exactly the trace's rows (to the file's 2 decimals)."""
  got = mc.read_results(path, num_frames)
  a = np.lexsort((trace.rows.ids, trace.rows.frame))
  b = np.lexsort((got.ids, got.frame))
  same = (len(a) == len(b) and np.array_equal(trace.rows.frame[a], got.frame[b]) and
          np.array_equal(trace.rows.ids[a], got.ids[b]) and
          np.allclose(trace.rows.boxes[a], got.boxes[b], atol=0.006))
  if not same:
    raise InputError(f"{path}: the {trace.name} config does not reproduce this result file "
                     f"({len(got.frame)} rows there, {len(trace.rows.frame)} from the re-run); "
                     "pass the config and --set values it was made with")


@dataclasses.dataclass(frozen=True)
class IdentityView:
  """One tracker's identity assignment on a sequence, per gt id and frame."""
  gt_ids: np.ndarray  # [G] original gt ids (evaluated rows only)
  main: np.ndarray  # [G] h*(g): the assigned hyp id, -1 if none
  idtp: np.ndarray  # [G] covered frames
  n_gt: int  # evaluated gt boxes
  n_hyp: int  # hyp boxes left after distractor removal
  # Per evaluated gt row (the same rows for both trackers): frame, gt id, box, covered by
  # h*(g), and the best-overlapping hyp id (IoU >= 0.5, -1 if none) with its IoU.
  frame: np.ndarray
  gid: np.ndarray
  box: np.ndarray
  covered: np.ndarray
  best_id: np.ndarray
  best_iou: np.ndarray
  first_frame: dict  # hyp id -> first frame it appears (after distractor removal)
  covers: dict  # hyp id -> sorted (frame, gt id) it overlaps best at IoU >= 0.5

  def contribution(self) -> np.ndarray:
    """IDF1 points each gt id contributes: 200 IDTP_g / (gt boxes + hyp boxes)."""
    return 200.0 * self.idtp / max(1, self.n_gt + self.n_hyp)


def evaluated_rows(gt: mc.GroundTruth, hyp: mc.TrackRows, num_frames: int, benchmark: str):
  """The gt rows the evaluator scores and the hyp rows it keeps (TrackEval preprocessing).

  MOT17: hyp boxes matched (Hungarian, IoU >= 0.5, over all gt classes) to a distractor are
  dropped; gt keeps class 1 with conf != 0. MOT15: gt keeps flag != 0, hyp is untouched.
  (As :func:`mot_jax.eval.metrics._preprocess`; :func:`identity_view` checks the IDTP.)
  """
  mot15 = benchmark == "MOT15"
  g_keep = np.trunc(np.asarray(gt.conf, np.float64)) != 0
  if not mot15:
    g_keep &= np.asarray(gt.cls) == metrics.PEDESTRIAN
  h_keep = np.ones(len(hyp.frame), bool)
  if not mot15:
    distractor = np.isin(gt.cls, metrics.DISTRACTOR_CLASSES)
    for t in np.unique(hyp.frame):
      gi, hi = np.flatnonzero(gt.frame == t), np.flatnonzero(hyp.frame == t)
      if not len(gi):
        continue
      sim = metrics.box_iou(gt.boxes[gi], hyp.boxes[hi])
      score = np.where(sim < IOU - np.finfo(float).eps, 0.0, sim)
      r, c = linear_sum_assignment(-score)
      ok = score[r, c] > np.finfo(float).eps
      h_keep[hi[c[ok][distractor[gi[r[ok]]]]]] = False
  g_keep &= (gt.frame >= 1) & (gt.frame <= num_frames)
  return g_keep, h_keep


def identity_view(gt: mc.GroundTruth, hyp: mc.TrackRows, num_frames: int,
                  benchmark: str = "auto") -> IdentityView:
  """The identity assignment and per-frame coverage of one tracker (see module docstring)."""
  bench = metrics._resolve_benchmark(gt, benchmark)
  g_keep, h_keep = evaluated_rows(gt, hyp, num_frames, bench)
  gf, gid, gbox = gt.frame[g_keep], gt.ids[g_keep], np.asarray(gt.boxes, float)[g_keep]
  hf, hid, hbox = hyp.frame[h_keep], hyp.ids[h_keep], np.asarray(hyp.boxes, float)[h_keep]
  g_uniq, g_lab = np.unique(gid, return_inverse=True)
  h_uniq, h_lab = np.unique(hid, return_inverse=True)
  G, T = len(g_uniq), len(h_uniq)
  potential = np.zeros((G, T))
  best_id = np.full(len(gf), -1, np.int64)
  best_iou = np.zeros(len(gf))
  ious = {}  # gt row -> (hyp labels, IoU) of its frame
  for t in np.unique(gf):
    gi, hi = np.flatnonzero(gf == t), np.flatnonzero(hf == t)
    if not len(hi):
      continue
    sim = metrics.box_iou(gbox[gi], hbox[hi])
    r, c = np.nonzero(sim >= IOU)
    np.add.at(potential, (g_lab[gi[r]], h_lab[hi[c]]), 1)
    j = np.argmax(sim, axis=1)
    top = sim[np.arange(len(gi)), j]
    best_id[gi] = np.where(top >= IOU, hid[hi[j]], -1)
    best_iou[gi] = top
    for n, row in enumerate(gi):
      ious[row] = (h_lab[hi], sim[n])
  gt_count = np.bincount(g_lab, minlength=G).astype(float)
  hyp_count = np.bincount(h_lab, minlength=T).astype(float)
  main = np.full(G, -1, np.int64)
  idtp = np.zeros(G)
  if G and T:  # the evaluator's own identity assignment
    rows, cols, _, _ = metrics.identity_assignment(gt_count, hyp_count, potential)
    for r, c in zip(rows, cols):
      if r < G and c < T:
        main[r] = h_uniq[c]
        idtp[r] = potential[r, c]
  ref = metrics.evaluate_sequence(gt, hyp, num_frames, benchmark=bench)["IDTP"]
  if int(idtp.sum()) != int(ref):
    raise AssertionError(f"identity view IDTP {int(idtp.sum())} != the evaluator's {ref}")
  main_of_row = main[g_lab]
  covered = np.zeros(len(gf), bool)
  for row, (labs, sim) in ious.items():
    if main_of_row[row] >= 0:
      hit = h_uniq[labs] == main_of_row[row]
      covered[row] = bool(np.any(sim[hit] >= IOU))
  first = {int(h): int(hf[hid == h].min()) for h in h_uniq}
  covers = {}
  for row in np.flatnonzero(best_id >= 0):
    covers.setdefault(int(best_id[row]), []).append((int(gf[row]), int(gid[row])))
  return IdentityView(g_uniq, main, idtp, len(gf), len(hf), gf, gid, gbox, covered, best_id,
                      best_iou, first, {k: sorted(v) for k, v in covers.items()})


def _centre(box):
  return np.asarray(box[:2]) + np.asarray(box[2:4]) / 2


def camera_motion(gt_frame, gt_id, gt_box) -> dict[int, float]:
  """Median centre displacement (px) of the gt boxes present in frames t - 1 and t, per t."""
  out = {}
  key = {(int(f), int(i)): _centre(b) for f, i, b in zip(gt_frame, gt_id, gt_box)}
  for (f, i), c in key.items():
    prev = key.get((f - 1, i))
    if prev is not None:
      out.setdefault(f, []).append(float(np.linalg.norm(c - prev)))
  return {f: float(np.median(v)) for f, v in out.items()}


def followed_track(view: IdentityView, trace: Trace, g: int, frame: int):
  """(track id, its prediction into ``frame`` or None) of the track that follows gt id g:
  h*(g) where it is alive, else the last id that covered g before ``frame``."""
  main = int(view.main[np.flatnonzero(view.gt_ids == g)[0]])
  pred = trace.prediction(frame, main) if main >= 0 else None
  if pred is not None:
    return main, pred
  earlier = np.flatnonzero((view.gid == g) & (view.frame < frame) & (view.best_id >= 0))
  if not len(earlier):
    return main, None
  track = int(view.best_id[earlier[np.argmax(view.frame[earlier])]])
  return track, trace.prediction(frame, track)


def classify(view: IdentityView, trace: Trace, g: int, frame: int, row: int) -> tuple[str, str]:
  """(category, what the loser had) for gt id g in a frame where the loser does not cover g."""
  gi = int(np.flatnonzero(view.gt_ids == g)[0])
  main = int(view.main[gi])
  other = int(view.best_id[row])
  if other >= 0 and other != main:
    others = sorted({gg for _, gg in view.covers.get(other, []) if gg != g})
    born = view.first_frame.get(other)
    if others:
      return "swap", f"id {other} (born {born}; also covers gt {', '.join(map(str, others[:3]))})"
    return "second id", f"id {other} (born {born}; covers only this identity)"
  track, pred = followed_track(view, trace, g, frame)
  if pred is None:
    if track != main:
      return "lost", f"id {main} not alive; id {track}, which covered g before, deleted"
    return "lost", f"id {main} not alive" if main >= 0 else "no id"
  box, gap, matched = pred
  iou = float(metrics.box_iou(view.box[row][None], box[None])[0, 0])
  which = f"id {track}" + ("" if track == main else " (covered g before)")
  if matched:
    return "matched elsewhere", f"{which} took another detection (pred IoU {iou:.2f})"
  if iou < IOU:
    return "coasting drift", f"{which} coasting, gap {gap}, pred IoU {iou:.2f}"
  return "coasting miss", f"{which} coasting on target (gap {gap}, pred IoU {iou:.2f})"


def divergences(a: IdentityView, b: IdentityView, g: int) -> list[tuple[int, int, int]]:
  """Runs of consecutive frames of gt id g in which exactly one tracker covers g.

  Returns:
    [(first row, last row, winner: 0 = a covers g, 1 = b)] (rows index the views' gt rows).
  """
  rows = np.flatnonzero(a.gid == g)
  rows = rows[np.argsort(a.frame[rows], kind="stable")]
  runs: list[list[int]] = []
  prev = None
  for r in rows:
    if a.covered[r] != b.covered[r]:
      winner = 0 if a.covered[r] else 1
      if (runs and prev is not None and runs[-1][1] == prev and runs[-1][2] == winner and
          a.frame[r] == a.frame[prev] + 1):
        runs[-1][1] = int(r)
      else:
        runs.append([int(r), int(r), winner])
    prev = r
  return [tuple(x) for x in runs]


def detections_near(seq: mc.Sequence, ta: Trace, tb: Trace, g: int, first: int, last: int,
                    min_iou: float = 0.3) -> list[dict]:
  """Per frame of [first, last]: each detection overlapping gt id g's box (IoU >= min_iou),
  its IoU with g and with the other gt box it overlaps most, and the track id each tracker gave
  it (-1: none; a tracker that skips the detection for its score shows -1 too)."""
  out = []
  gt = seq.gt
  if seq.det is None:
    return out
  for f in range(max(first, 1), last + 1):
    gi = np.flatnonzero((gt.frame == f) & (gt.ids == g))
    di = np.flatnonzero(seq.det.frame == f)
    if not len(gi) or not len(di):
      continue
    others = np.flatnonzero((gt.frame == f) & (gt.ids != g))
    for j, d in enumerate(di):
      iou_g = float(metrics.box_iou(seq.det.boxes[d][None], gt.boxes[gi])[0, 0])
      if iou_g < min_iou:
        continue
      row = {"frame": f, "det": j, "score": float(seq.det.scores[d]), "iou_g": iou_g,
             "other_gt": None, "other_iou": 0.0,
             "a_id": ta.taken_by(f, j), "b_id": tb.taken_by(f, j)}
      if len(others):
        ious = metrics.box_iou(seq.det.boxes[d][None], gt.boxes[others])[0]
        o = int(np.argmax(ious))
        row.update(other_gt=int(gt.ids[others[o]]), other_iou=float(ious[o]))
      out.append(row)
  return out


def diagnose(seq: mc.Sequence, ta: Trace, tb: Trace, top: int = 5,
             trace_frames: int = 10) -> dict:
  """Per-identity IDF1 differences and their divergence events (see the module docstring)."""
  n = seq.info.seq_length
  va, vb = identity_view(seq.gt, ta.rows, n), identity_view(seq.gt, tb.rows, n)
  assert np.array_equal(va.gt_ids, vb.gt_ids) and np.array_equal(va.frame, vb.frame)
  ca, cb = va.contribution(), vb.contribution()
  cam = camera_motion(va.frame, va.gid, va.box)
  order = np.argsort(-np.abs(ca - cb), kind="stable")[:top]
  ids, all_events = [], []
  for gi in order:
    g = int(va.gt_ids[gi])
    events = []
    for s, e, winner in divergences(va, vb, g):
      loser_view, loser = (vb, tb) if winner == 0 else (va, ta)
      frame = int(va.frame[s])
      cat, had = classify(loser_view, loser, g, frame, s)
      ev = {"gt_id": g, "first": frame, "last": int(va.frame[e]),
            "frames": int(va.frame[e]) - frame + 1, "loser": loser.name, "category": cat,
            "loser_had": had, "camera_px": cam.get(frame)}
      for name, view, trace in (("a", va, ta), ("b", vb, tb)):
        _, pred = followed_track(view, trace, g, frame)
        if pred is None:
          ev.update({f"{name}_gap": None, f"{name}_iou": None, f"{name}_err_px": None})
        else:
          box, gap, _ = pred
          ev.update({f"{name}_gap": gap,
                     f"{name}_iou": float(metrics.box_iou(va.box[s][None], box[None])[0, 0]),
                     f"{name}_err_px": float(np.linalg.norm(_centre(box) - _centre(va.box[s])))})
      ev["detections"] = detections_near(seq, ta, tb, g, frame - 1, min(int(va.frame[e]),
                                                                       frame + trace_frames - 2))
      events.append(ev)
    all_events += events
    ids.append({"gt_id": g, "frames": int(np.sum(va.gid == g)),
                "idtp": (int(va.idtp[gi]), int(vb.idtp[gi])),
                "main": (int(va.main[gi]), int(vb.main[gi])),
                "contribution": (float(ca[gi]), float(cb[gi])), "events": events})
  counts = Counter((e["loser"], e["category"]) for e in all_events)
  frames = Counter()
  for e in all_events:
    frames[(e["loser"], e["category"])] += e["frames"]
  idf1 = {t.name: metrics.evaluate_sequence(seq.gt, t.rows, n)["IDF1"] for t in (ta, tb)}
  return {"sequence": seq.name, "names": (ta.name, tb.name), "idf1": idf1, "identities": ids,
          "counts": {f"{l}: {c}": v for (l, c), v in sorted(counts.items())},
          "frames": {f"{l}: {c}": v for (l, c), v in sorted(frames.items())}}


def format_report(res: dict) -> str:
  a, b = res["names"]
  fmt = lambda v, f: "-" if v is None else format(v, f)
  lines = [f"# {res['sequence']}: {a} vs {b}", "",
           f"IDF1 {a} {res['idf1'][a]:.1f}, {b} {res['idf1'][b]:.1f} (evaluator: "
           f"{metrics.EVALUATOR_NAME}). Identities whose IDF1 contribution differs most; "
           "events = runs of frames where exactly one tracker covers the identity with its "
           "assigned id. gap, IoU, err: the track following the identity at the event's "
           "first frame (its assigned id, else the last id that covered it): frames since its "
           "last match, and its prediction into that frame against the gt box (IoU, centre "
           "error); camera = median gt motion (px/frame).", ""]
  for ident in res["identities"]:
    ca, cb = ident["contribution"]
    lines += [f"## gt id {ident['gt_id']} ({ident['frames']} frames): IDTP {a} "
              f"{ident['idtp'][0]} (id {ident['main'][0]}), {b} {ident['idtp'][1]} (id "
              f"{ident['main'][1]}); IDF1 contribution {ca:.2f} vs {cb:.2f} ({ca - cb:+.2f})", "",
              f"| frames | n | loser | category | loser had | gap {a} | gap {b} | IoU {a} | "
              f"IoU {b} | err {a} (px) | err {b} (px) | camera |",
              "|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for e in ident["events"]:
      lines.append(f"| {e['first']}-{e['last']} | {e['frames']} | {e['loser']} | "
                   f"{e['category']} | {e['loser_had']} | {fmt(e['a_gap'], 'd')} | "
                   f"{fmt(e['b_gap'], 'd')} | {fmt(e['a_iou'], '.2f')} | "
                   f"{fmt(e['b_iou'], '.2f')} | {fmt(e['a_err_px'], '.1f')} | "
                   f"{fmt(e['b_err_px'], '.1f')} | {fmt(e['camera_px'], '.1f')} |")
    lines.append("")
    for e in ident["events"]:
      if not e.get("detections"):
        continue
      lines += [f"Detections on gt {ident['gt_id']} around frames {e['first']}-{e['last']} "
                f"(IoU >= 0.3 with its box; the track id each tracker gave the detection, -1 = "
                f"none):", "",
                f"| frame | det | score | IoU gt {ident['gt_id']} | most-overlapped other gt | "
                f"{a} took it as | {b} took it as |", "|---:|---:|---:|---:|---|---:|---:|"]
      for d in e["detections"]:
        other = "-" if d["other_gt"] is None else f"gt {d['other_gt']} ({d['other_iou']:.2f})"
        lines.append(f"| {d['frame']} | {d['det']} | {d['score']:.2f} | {d['iou_g']:.2f} | "
                     f"{other} | {d['a_id']} | {d['b_id']} |")
      lines.append("")
  lines += ["## Events by loser and category (count, frames)", "",
            "| loser: category | events | frames |", "|---|---:|---:|"]
  for k, v in res["counts"].items():
    lines.append(f"| {k} | {v} | {res['frames'][k]} |")
  return "\n".join(lines) + "\n"


def contact_sheet(seq: mc.Sequence, ta: Trace, tb: Trace, res: dict, out_path: Path,
                  max_frames: int = 8, width: int = 1600) -> Path | None:
  """Event frames that have images: a's boxes | b's boxes, the identity's gt box in white."""
  import cv2
  from mot_jax.visualize import draw_tracks
  source = mc.FrameSource(seq.root, seq.info)
  picks = []
  for ident in res["identities"]:
    for e in ident["events"]:
      if source.has_frame(e["first"]) and (e["first"], ident["gt_id"]) not in picks:
        picks.append((e["first"], ident["gt_id"]))
  picks = picks[:max_frames]
  if not picks:
    source.close()
    return None
  tiles = []
  try:
    for frame, g in picks:
      img = source.read(frame)
      gt_rows = (seq.gt.frame == frame) & (seq.gt.ids == g)
      pair = []
      for t in (ta, tb):
        sel = t.rows.frame == frame
        rows = np.column_stack([t.rows.frame[sel], t.rows.ids[sel], t.rows.boxes[sel]])
        tile = draw_tracks(img, rows)
        for x, y, w, h in seq.gt.boxes[gt_rows]:
          cv2.rectangle(tile, (int(x), int(y)), (int(x + w), int(y + h)), (255, 255, 255), 3)
        cv2.putText(tile, f"{t.name} #{frame} gt {g}", (8, 30), cv2.FONT_HERSHEY_SIMPLEX, 1.0,
                    (255, 255, 255), 2, cv2.LINE_AA)
        pair.append(tile)
      tiles.append(np.concatenate(pair, axis=1))
  finally:
    source.close()
  h0, w0 = tiles[0].shape[:2]
  tile_w = min(w0, width)
  tile_h = int(round(h0 * tile_w / w0))
  sheet = np.concatenate([cv2.resize(t, (tile_w, tile_h), interpolation=cv2.INTER_AREA)
                          for t in tiles], axis=0)
  ok, buf = cv2.imencode(".jpg", sheet)
  if not ok:
    raise errors.RunError(f"JPEG encoding failed for {out_path}")
  mc.write_atomic(out_path, buf.tobytes())
  return out_path


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("seq_dir", help="a MOTChallenge sequence folder (with gt)")
  for side, default in (("a", "lstm"), ("b", "kalman")):
    parser.add_argument(f"--{side}-config", default=default, help=f"tracker {side} config")
    parser.add_argument(f"--{side}-set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"tracker {side} override (repeatable)")
    parser.add_argument(f"--{side}-name", default=default.upper() if side == "a" else "Kalman")
    parser.add_argument(f"--{side}-results", default=None,
                        help="result folder the re-run must reproduce")
  parser.add_argument("--top", type=int, default=5, help="identities to list")
  parser.add_argument("--trace-frames", type=int, default=10, help="frames of each event (from "
                      "the one before it) whose detections near the identity are listed")
  parser.add_argument("--out", default="out/diagnose_2d", help="folder for report.md, .json, "
                      "sheet.jpg")
  parser.add_argument("--debug", action="store_true", help="print tracebacks on errors")
  args = parser.parse_args(argv)

  def go():
    from mot_jax import runner
    if args.top < 1:
      raise InputError(f"--top must be >= 1, got {args.top}")
    if args.trace_frames < 0:
      raise InputError(f"--trace-frames must be >= 0, got {args.trace_frames}")
    out = runner.check_output_folder(args.out)
    seq = mc.load_sequence(args.seq_dir, need_gt=True)
    traces = []
    for side in ("a", "b"):
      t = trace_tracker(getattr(args, f"{side}_name"), getattr(args, f"{side}_config"),
                        getattr(args, f"{side}_set"), seq)
      results = getattr(args, f"{side}_results")
      if results:
        check_same_rows(t, runner.result_file(results, seq.root, seq.info),
                        seq.info.seq_length)
      traces.append(t)
    res = diagnose(seq, *traces, top=args.top, trace_frames=args.trace_frames)
    report = format_report(res)
    out.mkdir(parents=True, exist_ok=True)
    mc.write_atomic(out / "report.md", report)
    mc.write_atomic(out / "report.json", json.dumps(runner.to_jsonable(res), indent=1) + "\n")
    sheet = contact_sheet(seq, *traces, res, out / "sheet.jpg")
    print(report)
    print(f"contact sheet: {sheet}" if sheet else "contact sheet: no event frame has an image")

  return errors.run_reported(Path(__file__).name, go, debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
