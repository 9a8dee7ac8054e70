"""Tracker core: Kalman maths, association against oracles, lifecycle, no recompilation."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from mot_jax import boxes as bx
from mot_jax import registry
from mot_jax.config import build_tracker, load_config
from mot_jax.contracts import CostTerm
from mot_jax.errors import ConfigError
from mot_jax.motion import kalman
from mot_jax.tracking import association
from mot_jax.tracking.lifecycle import TrackTable
from mot_jax.tracking.stages import Stage, compile_stages, deepsort_stages
from mot_jax.tracking.state import empty_slots, grow_slots
from mot_jax.tracking.tracker import TrackerConfig, det_bucket


def _kalman(*overrides, motion=None):
  """The kalman config's tracker with ``key=value`` overrides."""
  return build_tracker(load_config("kalman", list(overrides)), motion=motion)


def _term(name, gate=0.7, strict=True, accept=None):
  """A host-only cost term record: the association reads its block, never calls fn."""
  return CostTerm(name, None, fn=None, accept=gate if accept is None else accept, gate=gate,
                  strict=strict)


def _plan(stages, terms, **tracker):
  """(StagePlan, block order) of ``stages`` over host-only ``terms`` (name -> CostTerm)."""
  cfg = TrackerConfig(**tracker)
  ctx = registry.BuildContext(settings={}, tracker=cfg)
  names = {s.matcher for s in stages}
  matchers = {m: registry.get("matcher", m).build(None, ctx) for m in names}
  plan, blocks = compile_stages(tuple(stages), terms, matchers, cfg)
  return plan, [(n, g) for n, _, g in blocks]


def _assoc(plan, order, values, alive, confirmed, tsu, num_high, **kw):
  """plan.associate with blocks given by name ({name or (name, "gate"): [T, D]})."""
  blocks = [values[(n, "gate")] if g else values[n] for n, g in order]
  return plan.associate(blocks, np.asarray(alive), np.asarray(confirmed), np.asarray(tsu),
                        num_high, **kw)


# ---------------------------------------------------------------- boxes
def test_iou_ioa_against_shapely():
  shapely = pytest.importorskip("shapely")
  rng = np.random.default_rng(0)
  a = np.column_stack([rng.uniform(0, 50, (20, 2)), rng.uniform(1, 30, (20, 2))])
  b = np.column_stack([rng.uniform(0, 50, (15, 2)), rng.uniform(1, 30, (15, 2))])
  b[0] = a[0]  # identical
  b[1] = [a[1, 0] + a[1, 2], a[1, 1], 5, 5]  # touching edge-on (centre on the edge)

  def poly(r):
    x0, y0, x1, y1 = bx.cxcywh_to_xyxy(r)
    return shapely.box(x0, y0, x1, y1)

  want_iou = np.array([[poly(p).intersection(poly(q)).area / poly(p).union(poly(q)).area
                        for q in b] for p in a])
  want_ioa = np.array([[poly(p).intersection(poly(q)).area / poly(p).area for q in b]
                       for p in a])
  np.testing.assert_allclose(bx.iou_matrix(a, b, np), want_iou, atol=1e-12)
  np.testing.assert_allclose(bx.ioa_matrix(a, b, np), want_ioa, atol=1e-12)
  np.testing.assert_allclose(np.asarray(bx.iou_matrix(jnp.asarray(a, jnp.float32),
                                                      jnp.asarray(b, jnp.float32))),
                             want_iou, atol=1e-5)


def test_occluded_fraction():
  boxes = jnp.array([[10., 10, 10, 10], [15, 10, 10, 10], [100, 100, 4, 4], [0, 0, 1, 1]])
  valid = jnp.array([True, True, True, False])
  np.testing.assert_allclose(bx.occluded_fraction(boxes, valid), [0.5, 0.5, 0, 0], atol=1e-6)


# ---------------------------------------------------------------- Kalman
def _full_kalman(cfg, boxes):
  """Deep SORT's 8x8 filter in NumPy (the oracle for the block-diagonal form)."""
  sp, sv = cfg.std_weight_position, cfg.std_weight_velocity
  F = np.eye(8)
  F[:4, 4:] = np.eye(4)
  H = np.eye(4, 8)
  def xyah(b):
    return np.array([b[0], b[1], b[2] / b[3], b[3]])
  z = xyah(boxes[0])
  h = z[3]
  mean = np.r_[z, np.zeros(4)]
  cov = np.diag(np.array([2 * sp * h, 2 * sp * h, cfg.std_aspect, 2 * sp * h, 10 * sv * h,
                          10 * sv * h, cfg.std_aspect_velocity, 10 * sv * h])**2)
  preds = []
  for b in boxes[1:]:
    h = mean[3]
    q = np.diag(np.array([sp * h, sp * h, cfg.std_aspect, sp * h, sv * h, sv * h,
                          cfg.std_aspect_velocity, sv * h])**2)
    mean, cov = F @ mean, F @ cov @ F.T + q
    preds.append(mean[:4].copy())
    if b is None:
      continue
    h = mean[3]
    r = np.diag(np.array([sp * h, sp * h, cfg.std_aspect_measurement, sp * h])**2)
    s = H @ cov @ H.T + r
    k = cov @ H.T @ np.linalg.inv(s)
    mean = mean + k @ (xyah(b) - H @ mean)
    cov = cov - k @ s @ k.T
  return np.array(preds), mean, cov


def _walk(rng, start, n, drift, jitter, missed=()):
  """A box (cx, cy, w, h) drifting by N(drift, jitter) per frame; None at the missed frames."""
  boxes = [np.asarray(start, float)]
  for _ in range(n):
    boxes.append(boxes[-1] + np.r_[rng.normal(drift, jitter, 2), rng.normal(0, jitter / 2, 2)])
  return [None if k in missed else b for k, b in enumerate(boxes)]


def _run_block_filter(model, boxes, size):
  """Our filter through boxes[1:] (None = missed: predict only); (predictions, last state)."""
  st = model.init(model.params, jnp.asarray(boxes[0], jnp.float32), 1.0, size)
  preds = []
  for b in boxes[1:]:
    st, pred, spread = model.predict(model.params, st, size)
    preds.append(np.asarray(pred))
    assert np.all(np.asarray(spread) > 0)
    if b is not None:
      st = model.update(model.params, st, jnp.asarray(b, jnp.float32), 1.0, jnp.asarray(True),
                        size)
  return np.array(preds), st


def test_block_kalman_equals_full_filter():
  cfg = kalman.KalmanConfig()
  model = kalman.make_kalman_motion_model(cfg)
  boxes = _walk(np.random.default_rng(1), [100., 200, 40, 90], 12, 3, 1, missed=(5, 6))
  want_preds, want_mean, _ = _full_kalman(cfg, boxes)
  preds, st = _run_block_filter(model, boxes, jnp.array([1920., 1080.]))
  want_cx = np.column_stack([want_preds[:, 0], want_preds[:, 1],
                             want_preds[:, 2] * want_preds[:, 3], want_preds[:, 3]])
  np.testing.assert_allclose(preds, want_cx, rtol=1e-5, atol=1e-3)
  np.testing.assert_allclose(np.asarray(st[0]), want_mean[:4], rtol=1e-5, atol=1e-3)
  np.testing.assert_allclose(np.asarray(st[1]), want_mean[4:], rtol=1e-4, atol=1e-3)


def _deepsort_gating_distance(cfg, mean, cov, measurements):
  """Deep SORT's KalmanFilter.gating_distance (only_position=False), transcribed: project,
  Cholesky, triangular solve."""
  h = mean[3]
  sp = cfg.std_weight_position
  r = np.diag(np.array([sp * h, sp * h, cfg.std_aspect_measurement, sp * h])**2)
  m, s = mean[:4], cov[:4, :4] + r
  chol = np.linalg.cholesky(s)
  z = scipy.linalg.solve_triangular(chol, (measurements - m).T, lower=True)
  return np.sum(z * z, axis=0)


def test_mahalanobis_gate_equals_deepsort_gating_distance():
  cfg = kalman.KalmanConfig()
  model = kalman.make_kalman_motion_model(cfg)
  rng = np.random.default_rng(3)
  # The last step is a prediction only: the state the gate sees.
  boxes = _walk(rng, [300., 200, 50, 120], 10, 4, 2, missed=(4, 7, 10))
  _, mean, cov = _full_kalman(cfg, boxes)
  size = jnp.array([1920., 1080.])
  preds, st = _run_block_filter(model, boxes, size)
  dets = preds[-1] + rng.normal(0, 12, (40, 4)) * np.array([1, 1, 0.5, 0.5])
  xyah = np.column_stack([dets[:, 0], dets[:, 1], dets[:, 2] / dets[:, 3], dets[:, 3]])
  want = _deepsort_gating_distance(cfg, mean, cov, xyah)
  got = np.asarray(model.mahalanobis(model.params, st, jnp.asarray(dets, jnp.float32), size))
  np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-3)
  inside = want <= 9.4877
  assert 0 < inside.sum() < len(want)  # the test boxes straddle the gate
  assert ((got <= 9.4877) == inside).all()


def test_kalman_jit_vmap_shapes():
  model = kalman.make_kalman_motion_model()
  size = jnp.array([640., 480.])
  b = jnp.tile(jnp.array([[50., 60, 20, 40]]), (7, 1))
  st = jax.jit(jax.vmap(model.init, in_axes=(None, 0, 0, None)))(model.params, b, jnp.ones(7),
                                                                   size)
  st2, pred, spread = jax.jit(jax.vmap(model.predict, in_axes=(None, 0, None)))(model.params, st,
                                                                                size)
  assert st2.shape == st.shape == (7, 5, 4) and pred.shape == spread.shape == (7, 4)
  assert pred.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(spread)))


# ---------------------------------------------------------------- association
def test_min_cost_matching_against_scipy_oracle():
  rng = np.random.default_rng(2)
  for _ in range(50):
    t, d = rng.integers(0, 7, 2)
    cost = rng.uniform(0, 1, (t, d))
    cost[rng.uniform(size=(t, d)) < 0.4] = association.INFTY_COST
    m, ut, ud = association.min_cost_matching(cost, 1.0, np.arange(t), np.arange(d),
                                              rule="max_matches")
    # Oracle: SciPy on the full matrix, then drop gated pairs.
    r, c = linear_sum_assignment(cost) if t and d else (np.zeros(0, int), np.zeros(0, int))
    keep = cost[r, c] < association.INFTY_COST
    assert sorted(map(tuple, m.tolist())) == sorted(zip(r[keep].tolist(), c[keep].tolist()))
    assert set(ut.tolist()) == set(range(t)) - set(m[:, 0].tolist())
    assert set(ud.tolist()) == set(range(d)) - set(m[:, 1].tolist())


def test_gate_eq5():
  cost = np.array([[0.2, 0.3]])
  dist = np.array([[0.5, 0.8]])
  np.testing.assert_array_equal(association.gate_cost_matrix(cost, dist, 0.7, 99.0),
                                [[0.2, 99.0]])


def test_cascade_prefers_recent_tracks():
  # Two tracks compete for one detection; the older one has the lower cost but the recently
  # seen one chooses first.
  cost = np.array([[0.6], [0.1]])
  tsu = np.array([1, 5])
  m, ut, ud = association.matching_cascade(cost, 1.0, tsu, np.arange(2), np.arange(1), 30)
  assert m.tolist() == [[0, 0]] and ut.tolist() == [1] and ud.tolist() == []
  m, _, _ = association.min_cost_matching(cost, 1.0, np.arange(2), np.arange(1))
  assert m.tolist() == [[1, 0]]  # plain Hungarian takes the cheaper one


def test_associate_stage2_tentative():
  iou = np.array([[0.9, 0.0], [0.0, 0.8], [0.0, 0.0]])
  plan, order = _plan(deepsort_stages(), {"iou": _term("iou")})
  m, ud = _assoc(plan, order, {"iou": 1 - iou}, [True, True, False], [True, False, False],
                 [1, 1, 0], 2)
  assert sorted(m.tolist()) == [[0, 0], [1, 1]] and ud.tolist() == []


# ---------------------------------------------------------------- tracker
def _line_frames(n_frames, n_obj=3, miss=()):
  frames = []
  for k in range(n_frames):
    boxes = np.array([[50 + 3 * k + 150 * i, 100 + 40 * i, 30, 60] for i in range(n_obj)], float)
    keep = [i for i in range(n_obj) if (k, i) not in miss]
    frames.append((boxes[keep], np.full(len(keep), 0.9)))
  return frames


def test_lifecycle_confirm_coast_delete():
  cfg = ("tracker.n_init=3", "tracker.max_age=4", "tracker.capacity=8")
  tr = _kalman(*cfg)
  # Object 0 disappears after frame 10 (k=9); objects 1 and 2 stay.
  frames = _line_frames(20, miss={(k, 0) for k in range(10, 20)})
  rows = tr.run(frames, (640, 480)).rows()
  ids_by_frame = {k: set(rows[rows[:, 0] == k, 1].astype(int)) for k in range(1, 21)}
  # Tentative for the first n_init - 1 frames: nothing reported before frame n_init.
  assert ids_by_frame[1] == set() and ids_by_frame[2] == set()
  assert ids_by_frame[3] == {1, 2, 3}
  assert ids_by_frame[10] == {1, 2, 3} and ids_by_frame[11] == {2, 3}
  assert ids_by_frame[20] == {2, 3}  # stable ids, no switches
  # The track of object 0 is deleted after max_age misses: a new object there gets a new id.
  frames2 = _line_frames(20, miss={(k, 0) for k in range(10, 16)})
  rows2 = _kalman(*cfg).run(frames2, (640, 480)).rows()
  late = set(rows2[rows2[:, 0] >= 19, 1].astype(int))
  assert 1 not in late and len(late) == 3


def test_reidentify_within_max_age():
  frames = _line_frames(30, miss={(k, 0) for k in range(10, 15)})
  rows = _kalman("tracker.max_age=30", "tracker.capacity=8").run(frames, (640, 480)).rows()
  assert set(rows[rows[:, 0] == 30, 1].astype(int)) == {1, 2, 3}


def test_capacity_grows_never_drops():
  cfg = ("tracker.n_init=1", "tracker.capacity=4", "tracker.min_det_bucket=4")
  rng = np.random.default_rng(0)
  xy = rng.uniform(0, 2000, (40, 2))
  frames = [(np.column_stack([xy + k, np.full((40, 2), 20.0)]), np.full(40, 0.9))
            for k in range(5)]
  rows = _kalman(*cfg).run(frames, (2100, 2100)).rows()
  for k in range(1, 6):
    assert (rows[:, 0] == k).sum() == 40
  assert len(np.unique(rows[:, 1])) == 40


def test_det_bucket():
  assert [det_bucket(n, 32) for n in (0, 1, 17, 32, 33, 300)] == [32, 32, 32, 32, 64, 512]


@pytest.mark.parametrize("motion", ["kalman", "lstm"])
def test_no_recompilation_in_steady_state(motion):
  """Frames with 0, 1, 17 and 300 detections: one compile per (slot capacity, detection
  capacity) reached, no more, however many tracks are live (counted by tracing)."""
  tr = build_tracker(load_config(motion, ["tracker.capacity=512", "tracker.n_init=2"]))
  rng = np.random.default_rng(0)

  def frame(n):
    xy = rng.uniform(0, 1800, (n, 2))
    return np.column_stack([xy, rng.uniform(20, 60, (n, 2))]), rng.uniform(0.6, 1, n)

  counts = [0, 1, 17, 300, 17, 1, 0, 300, 0, 17]
  tr.run([frame(n) for n in counts], (1920, 1080))  # compiles D = 32, then D = 512
  assert tr.compile_count == 2
  tr.run([frame(n) for n in counts[::-1] + counts], (1920, 1080))
  assert tr.compile_count == 2


def test_no_implicit_device_to_host_transfers():
  """The host loop reads device values only through its one explicit device_get per frame.

  (Host-to-device, the loop passes its two packed NumPy inputs straight to the jitted step:
  jit's argument path is about 70 us per frame cheaper than a separate device_put, see
  tracker.py.)
  """
  tr = _kalman("tracker.capacity=8")
  frames = _line_frames(6)
  tr.run(frames, (640, 480))
  with jax.transfer_guard_device_to_host("disallow"):
    rows = tr.run(frames, (640, 480))
  assert len(rows) > 0


def test_grow_keeps_slots():
  model = kalman.make_kalman_motion_model()
  size = jnp.array([100., 100.])
  st = empty_slots(model, {}, 4, 8, (16., 16., 8., 16.), size)
  st = st.replace(pred=st.pred.at[1].set(jnp.array([1., 2., 3., 4.])))
  g = grow_slots(st, model, {}, 8, (16., 16., 8., 16.), size)
  assert g.capacity == 8 and g.det_capacity == 8
  np.testing.assert_array_equal(np.asarray(g.pred[1]), [1, 2, 3, 4])
  for leaf in jax.tree.leaves((g.motion, g.pred)):
    assert leaf.shape[0] == 8
  table = TrackTable.empty(4)
  table = table._replace(alive=np.array([False, True, False, False]),
                         track_id=np.array([-1, 7, -1, -1]))
  t2 = table.grow(8)
  assert t2.alive.tolist() == [False, True] + [False] * 6 and t2.track_id[1] == 7


def test_tracker_on_synthetic_scene(synthetic_seq):
  from mot_jax.eval import metrics
  from mot_jax.data import motchallenge as mc
  seq = mc.load_sequence(synthetic_seq, need_gt=True)
  res = _kalman().run(seq.iter_frames(), (seq.info.im_width, seq.info.im_height))
  hyp = mc.TrackRows(frame=res.frame, ids=res.ids, boxes=res.boxes, scores=res.scores)
  res = metrics.evaluate_sequence(seq.gt, hyp, seq.info.seq_length)
  # The simulated detector misses occluded people, so MOTA is bounded well below 100; a broken
  # tracker (no association, id churn) lands far below these floors.
  assert res["MOTA"] > 40 and res["IDF1"] > 45, res


def test_iou_within_reach():
  rng = np.random.default_rng(5)
  a = np.column_stack([rng.uniform(0, 40, (6, 2)), rng.uniform(5, 20, (6, 2))])
  b = np.column_stack([rng.uniform(0, 40, (5, 2)), rng.uniform(5, 20, (5, 2))])
  np.testing.assert_allclose(bx.iou_within_reach(a, b, np.zeros((6, 2)), np), bx.iou_matrix(a, b, np))
  reach = rng.uniform(0, 6, (6, 2))
  got = bx.iou_within_reach(a, b, reach, np)
  # Oracle: the best IoU over a fine grid of shifts inside the reach box.
  for i in range(6):
    sx, sy = np.meshgrid(np.linspace(-reach[i, 0], reach[i, 0], 61),
                         np.linspace(-reach[i, 1], reach[i, 1], 61))
    moved = np.column_stack([a[i, 0] + sx.ravel(), a[i, 1] + sy.ravel(),
                             np.full(sx.size, a[i, 2]), np.full(sx.size, a[i, 3])])
    best = bx.iou_matrix(moved, b, np).max(axis=0)
    assert np.all(got[i] >= best - 1e-9)
    assert np.all(got[i] <= best + 0.02)


def test_spread_gate_admits_more():
  """iou.spread_scale > 0: the gate reads the IoU with the prediction moved by its spread (a
  block of its own), and the IoU distance is accepted up to 1."""
  iou = np.array([[0.2]])
  args = ([True], [True], [1], 1)
  plan, order = _plan(deepsort_stages(), {"iou": _term("iou")})
  assert order == [("iou", False)]
  m, _ = _assoc(plan, order, {"iou": 1 - iou}, *args)
  assert len(m) == 0
  reach = dataclasses.replace(_term("iou", accept=1.0), gate_fn=lambda *a: None)
  plan, order = _plan(deepsort_stages(), {"iou": reach})
  assert order == [("iou", False), ("iou", True)]
  m, _ = _assoc(plan, order, {"iou": 1 - iou, ("iou", "gate"): 1 - np.array([[0.5]])}, *args)
  assert m.tolist() == [[0, 0]]
  # Built from the config: the spread gate is one more block of the step.
  assert _kalman("iou.spread_scale=2")._num_blocks == 2 and _kalman()._num_blocks == 1


def test_fused_output_box():
  """"fused" reports the detection where the prediction is vague, the prediction where it is
  sharp."""
  frames = [(np.array([[100.0, 100, 20, 40]]), np.array([0.9])),
            (np.array([[110.0, 100, 20, 40]]), np.array([0.9]))]
  fused = ("tracker.n_init=1", "output=fused")
  rows = _kalman(*fused, "fused.det_noise=1e-4").run(frames, (640, 480)).rows()
  np.testing.assert_allclose(rows[rows[:, 0] == 2, 2:6], [[110, 100, 20, 40]], atol=1e-2)
  rows = _kalman(*fused, "fused.det_noise=1e4").run(frames, (640, 480)).rows()
  np.testing.assert_allclose(rows[rows[:, 0] == 2, 2:6], [[100, 100, 20, 40]], atol=1e-2)


# ---------------------------------------------------------------- Deep SORT's matching rule
def _deepsort_min_cost_matching(cost, max_distance, track_indices, detection_indices):
  """A direct transcription of deep_sort/linear_assignment.py::min_cost_matching (the oracle)."""
  if len(detection_indices) == 0 or len(track_indices) == 0:
    return [], list(track_indices), list(detection_indices)
  cost_matrix = cost[np.ix_(track_indices, detection_indices)].copy()
  cost_matrix[cost_matrix > max_distance] = max_distance + 1e-5
  row_indices, col_indices = linear_sum_assignment(cost_matrix)
  matches, unmatched_tracks, unmatched_detections = [], [], []
  for col, detection_idx in enumerate(detection_indices):
    if col not in col_indices:
      unmatched_detections.append(detection_idx)
  for row, track_idx in enumerate(track_indices):
    if row not in row_indices:
      unmatched_tracks.append(track_idx)
  for row, col in zip(row_indices, col_indices):
    track_idx, detection_idx = track_indices[row], detection_indices[col]
    if cost_matrix[row, col] > max_distance:
      unmatched_tracks.append(track_idx)
      unmatched_detections.append(detection_idx)
    else:
      matches.append((track_idx, detection_idx))
  return matches, unmatched_tracks, unmatched_detections


def _deepsort_cascade(cost, max_distance, cascade_depth, tsu, track_indices, detection_indices):
  """Transcription of deep_sort's matching_cascade (levels 1..depth by time since update)."""
  unmatched_detections = list(detection_indices)
  matches = []
  for level in range(cascade_depth):
    if not unmatched_detections:
      break
    level_tracks = [k for k in track_indices if tsu[k] == 1 + level]
    if not level_tracks:
      continue
    m, _, unmatched_detections = _deepsort_min_cost_matching(cost, max_distance, level_tracks,
                                                             unmatched_detections)
    matches += m
  unmatched_tracks = sorted(set(track_indices) - {k for k, _ in matches})
  return matches, unmatched_tracks, unmatched_detections


def test_deepsort_rule_against_transcription():
  rng = np.random.default_rng(7)
  for trial in range(300):
    t, d = rng.integers(0, 9, 2)
    cost = rng.uniform(0, 1, (t, d))
    gated = rng.uniform(size=(t, d)) < rng.uniform(0, 0.7)
    cost[gated] = association.INFTY_COST
    rows, cols = np.arange(t), np.arange(d)
    m, ut, ud = association.min_cost_matching(cost, 0.7, rows, cols, rule="deepsort")
    wm, wut, wud = _deepsort_min_cost_matching(cost, 0.7, list(rows), list(cols))
    assert sorted(map(tuple, m.tolist())) == sorted(wm), trial
    assert sorted(ut.tolist()) == sorted(wut) and sorted(ud.tolist()) == sorted(wud), trial
    tsu = rng.integers(1, 5, t)
    m, ut, ud = association.matching_cascade(cost, 0.7, tsu, rows, cols, 30, rule="deepsort")
    wm, wut, wud = _deepsort_cascade(cost, 0.7, 30, tsu, list(rows), list(cols))
    assert sorted(map(tuple, m.tolist())) == sorted(wm), trial
    assert sorted(ut.tolist()) == wut and sorted(ud.tolist()) == sorted(wud), trial


def test_matching_rules_on_the_issue_example():
  """IoU [[0.9, 0.4], [0.4, 0]], gate 0.7: Deep SORT takes one good match, max_matches two
  poor ones."""
  iou = np.array([[0.9, 0.4], [0.4, 0.0]])
  args = ({"iou": 1 - iou}, [True, True], [True, True], [1, 1], 2)
  plan, order = _plan(deepsort_stages(), {"iou": _term("iou")}, matching="deepsort")
  m, ud = _assoc(plan, order, *args)
  assert m.tolist() == [[0, 0]] and ud.tolist() == [1]
  plan, order = _plan(deepsort_stages(), {"iou": _term("iou")}, matching="max_matches")
  m, ud = _assoc(plan, order, *args)
  assert sorted(m.tolist()) == [[0, 1], [1, 0]] and ud.tolist() == []


def test_class_aware_association():
  iou = np.array([[0.9, 0.8], [0.8, 0.9]])
  plan, order = _plan(deepsort_stages(matcher="hungarian"), {"iou": _term("iou")})
  args = ({"iou": 1 - iou}, [True, True], [True, True], [1, 1], 2)
  m, _ = _assoc(plan, order, *args, track_classes=np.array([1, 2]),
                det_classes=np.array([2, 1]))
  assert sorted(m.tolist()) == [[0, 1], [1, 0]]  # each takes the worse box of its own class
  m, _ = _assoc(plan, order, *args)
  assert sorted(m.tolist()) == [[0, 0], [1, 1]]


def test_mahalanobis_gate_replaces_the_iou_gate_for_the_appearance_stage():
  """Deep SORT: stage 1 matches on appearance wherever the Mahalanobis gate admits the pair,
  whatever the IoU; stage 2 (tentative and once-missed tracks) keeps the IoU gate."""
  iou = np.array([[0.1, 0.0], [0.0, 0.9]])  # track 0 drifted off its detection
  app = np.array([[0.1, 0.9], [0.9, 0.1]])
  terms = {"iou": _term("iou"), "app": _term("app", gate=0.2, strict=False),
           "maha": _term("maha", gate=9.0, strict=False)}
  args = ([True, True], [True, True], [5, 1], 2)
  plan, order = _plan(deepsort_stages("app", ("iou",)), terms)
  m, ud = _assoc(plan, order, {"iou": 1 - iou, "app": app}, *args)  # eq. 5 blocks (0, 0)
  assert m.tolist() == [[1, 1]] and ud.tolist() == [0]
  plan, order = _plan(deepsort_stages("app", ("maha",)), terms)
  inside = np.array([[1.0, 20.0], [20.0, 1.0]])
  m, ud = _assoc(plan, order, {"iou": 1 - iou, "app": app, "maha": inside}, *args)
  assert sorted(m.tolist()) == [[0, 0], [1, 1]] and ud.tolist() == []
  # Outside the Mahalanobis gate stage 1 cannot match; a once-missed track still matches on
  # IoU in stage 2, a track missed for longer does not.
  m, ud = _assoc(plan, order, {"iou": 1 - iou, "app": app, "maha": 21 - inside}, *args)
  assert m.tolist() == [[1, 1]] and ud.tolist() == [0]


def test_stage2_age_lets_iou_match_tracks_the_appearance_cost_rejects():
  """A confirmed track last matched 4 frames ago sits on a detection (IoU 0.9) that its
  appearance cost rejects: Deep SORT's stage 2 (tracks matched in the previous frame) leaves it
  unmatched; stages.iou.max_since_update 4 matches it on IoU. A track unmatched for longer
  still does not."""
  iou = np.array([[0.9, 0.0], [0.0, 0.85]])
  app = np.array([[0.9, 0.9], [0.9, 0.9]])  # every pair rejected (max cost 0.5)
  terms = {"iou": _term("iou"), "app": _term("app", gate=0.5, strict=False)}
  args = ({"iou": 1 - iou, "app": app}, [True, True], [True, True], [4, 5], 2)
  plan, order = _plan(deepsort_stages("app", ("iou",), recent=1), terms)
  m, ud = _assoc(plan, order, *args)
  assert m.tolist() == [] and ud.tolist() == [0, 1]
  plan, order = _plan(deepsort_stages("app", ("iou",), recent=4), terms)
  m, ud = _assoc(plan, order, *args)
  assert m.tolist() == [[0, 0]] and ud.tolist() == [1]
  with pytest.raises(ConfigError, match="max_since_update"):
    Stage("iou", max_since_update=-1)


def test_low_score_stage_matches_only_what_the_high_stages_left_and_never_births():
  """A third stage on the low band: a track whose detection scored low keeps it; a low
  detection nobody takes starts no track."""
  iou = np.array([[0.9, 0.0, 0.0], [0.0, 0.0, 0.8]])
  stages = deepsort_stages() + (Stage("low", detections="low", matcher="hungarian"),)
  plan, order = _plan(stages, {"iou": _term("iou")}, low_score_threshold=0.1)
  # columns: 0 high, 1 and 2 low (the loop puts high rows first)
  m, ud = _assoc(plan, order, {"iou": 1 - iou}, [True, True], [True, True], [1, 1], 1,
                 num_low=2)
  assert sorted(m.tolist()) == [[0, 0], [1, 2]] and ud.tolist() == []
  plan, order = _plan(deepsort_stages(), {"iou": _term("iou")})
  m, ud = _assoc(plan, order, {"iou": 1 - iou}, [True, True], [True, True], [1, 1], 1,
                 num_low=2)
  assert m.tolist() == [[0, 0]] and ud.tolist() == []


def test_stage_config_errors():
  with pytest.raises(ConfigError, match="Mahalanobis distance"):
    from mot_jax.motion import lstm as lstm_mod
    no_filter = dataclasses.replace(lstm_mod.LSTMConfig(hidden_size=8, head_hidden=4),
                                    coast_mode="velocity", observe="detection")
    bare = lstm_mod.make_lstm_motion_model(lstm_mod.init_params(no_filter, jax.random.key(0)),
                                           no_filter)
    _kalman("stages.cascade.gates=mahalanobis", "output=detection", motion=bare)
  # The committed LSTM carries its filter: it has the distance.
  build_tracker(load_config("lstm", ["stages.cascade.gates=mahalanobis"]))
  with pytest.raises(ConfigError, match="no cost part named 'cosine'"):
    load_config("kalman", ["stages.cascade.cost=cosine"])
  with pytest.raises(ConfigError, match="gating_constant"):
    _kalman("stages.cascade.max_cost=2e5")
  with pytest.raises(ConfigError, match="has no stage 'second'"):
    load_config("kalman", ["stages.second.cost=iou"])
  with pytest.raises(ConfigError, match="every stage is disabled"):
    load_config("kalman", ["stages.cascade.enabled=false", "stages.iou.enabled=false"])
  with pytest.raises(ConfigError, match="expected terms like"):
    load_config("kalman", ["stages.cascade.cost=iou*2"])


def test_lifecycle_function():
  from mot_jax.tracking import lifecycle
  t = TrackTable.empty(3)
  none = np.zeros(0, np.int64)
  t, emit = lifecycle.advance(lifecycle.tick(t), none, np.array([0, 1]), np.array([1, 2]),
                              np.array([0, 0]), n_init=2, max_age=1)
  assert t.alive.tolist() == [True, True, False] and not emit.any()
  assert t.track_id.tolist() == [1, 2, -1] and t.hits.tolist() == [1, 1, 0]
  # Frame 2: slot 0 matched (confirmed at 2 hits), slot 1 missed (tentative: deleted).
  t, emit = lifecycle.advance(lifecycle.tick(t), np.array([0]), none, none, none, n_init=2,
                              max_age=1)
  assert emit.tolist() == [True, False, False] and t.alive.tolist() == [True, False, False]
  assert t.track_id.tolist() == [1, -1, -1]
  # A confirmed track survives max_age misses, then goes.
  for alive in ([True, False, False], [False, False, False]):
    t, emit = lifecycle.advance(lifecycle.tick(t), none, none, none, none, n_init=2, max_age=1)
    assert t.alive.tolist() == alive and not emit.any()
  # SORT's rule: a tentative track coasts through a miss instead of being deleted.
  t, _ = lifecycle.advance(lifecycle.tick(TrackTable.empty(2)), none, np.array([1]),
                           np.array([7]), np.array([3]), n_init=3, max_age=2)
  t, emit = lifecycle.advance(lifecycle.tick(t), none, none, none, none, n_init=3, max_age=2,
                              delete_tentative_on_miss=False)
  assert t.alive.tolist() == [False, True] and t.cls.tolist() == [0, 3] and not emit.any()
  assert t.time_since_update[1] == 1 and t.age[1] == 1


STAGE_LISTS = {
    "deepsort": deepsort_stages(),
    "deepsort, stage 2 as published": (Stage("cascade", matcher="cascade"),
                                       Stage("iou", tracks="all", max_since_update=1)),
    "deepsort, hungarian": deepsort_stages(matcher="hungarian"),
    "appearance": deepsort_stages("app", ("iou",), recent=2),
    "mixed + low": deepsort_stages("0.5*iou+0.5*app", ("iou", "app"))
    + (Stage("low", detections="low", cost="iou", gates=("iou",)),),
    "greedy + low": (Stage("main", tracks="all", cost="iou", gates=("iou",), matcher="greedy"),
                     Stage("low", detections="low", cost="app", gates=("iou",),
                           matcher="greedy")),
    "three": (Stage("a", cost="app", gates=("maha",), matcher="cascade"),
              Stage("b", tracks="all", max_since_update=1, cost="iou", gates=("iou",)),
              Stage("c", tracks="tentative", detections="all", cost="app",
                    gates=("app",), max_cost=0.3)),
}


@pytest.mark.parametrize("name", sorted(STAGE_LISTS))
def test_association_shortcuts_equal_the_full_rules(name):
  """The exact shortcuts of StagePlan.associate (pairs alone in their row and column of the
  union of the stages' admissible cells matched directly, one detection wanted by several
  single-candidate tracks given to the first stage's cheapest, only the competing rest sent
  through the matchers) give what every stage's matcher gives on the whole matrix, for both
  rules, sparse and dense matrices, several stage lists and cost terms."""
  rng = np.random.default_rng(11)
  terms = {"iou": _term("iou"), "app": _term("app", gate=0.4, strict=False),
           "maha": _term("maha", gate=0.6, strict=False)}
  shortcut_only = 0
  for trial in range(400):
    t, d = rng.integers(1, 12), rng.integers(0, 12)
    low = int(rng.integers(0, d + 1))
    density = rng.choice([0.15, 0.3, 0.6])
    iou = rng.uniform(0, 1, (t, d)) * (rng.uniform(size=(t, d)) < density)
    values = {"iou": 1 - iou, "app": rng.uniform(0, 1, (t, d)),
              "maha": rng.uniform(0, 1, (t, d))}
    plan, order = _plan(STAGE_LISTS[name], terms, max_age=int(rng.integers(0, 4)),
                        matching=str(rng.choice(["deepsort", "max_matches"])))
    args = (values, rng.uniform(size=t) < 0.8, rng.uniform(size=t) < 0.6,
            rng.integers(1, 5, t), d - low)
    fast = _assoc(plan, order, *args, num_low=low)
    full = _assoc(plan, order, *args, num_low=low, shortcuts=False)
    assert sorted(map(tuple, fast[0].tolist())) == sorted(map(tuple, full[0].tolist())), trial
    assert fast[1].tolist() == full[1].tolist(), trial  # births take ids in this order
    shortcut_only += len(fast[0]) > 0
  assert shortcut_only > 100


@pytest.mark.parametrize("matcher", ["cascade", "hungarian"])
def test_iou_stages_equal_deepsort_stage_2_as_published(matcher):
  """On one IoU cost, Deep SORT's second stage (tentative tracks and confirmed ones matched in
  the previous frame) matches exactly what a stage of the tentative tracks alone matches: a
  confirmed track the first stage left has no admissible detection left."""
  rng = np.random.default_rng(5)
  terms = {"iou": _term("iou")}
  published = (Stage("cascade", matcher=matcher),
               Stage("iou", tracks="all", max_since_update=1))
  for trial in range(400):
    t, d = rng.integers(1, 12), rng.integers(0, 12)
    iou = rng.uniform(0, 1, (t, d)) * (rng.uniform(size=(t, d)) < rng.choice([0.2, 0.5]))
    kw = dict(max_age=int(rng.integers(1, 4)),
              matching=str(rng.choice(["deepsort", "max_matches"])))
    args = ({"iou": 1 - iou}, rng.uniform(size=t) < 0.8, rng.uniform(size=t) < 0.6,
            rng.integers(1, 5, t), d)
    got = [_assoc(*_plan(stages, terms, **kw), *args, shortcuts=False)
           for stages in (deepsort_stages(matcher=matcher), published)]
    assert sorted(map(tuple, got[0][0].tolist())) == sorted(map(tuple, got[1][0].tolist()))
    assert got[0][1].tolist() == got[1][1].tolist(), trial


def test_gate_above_one_only_for_terms_whose_distance_reaches_it():
  with pytest.raises(ConfigError, match="iou.gate"):
    load_config("kalman", ["iou.gate=1.5"])
  with pytest.raises(ConfigError, match="iou3d.gate"):
    load_config("kalman3d", ["iou3d.gate=1.5"])
  load_config("kalman3d", ["per_class.car.stages.main.cost=giou3d",
                           "per_class.car.giou3d.gate=1.5"])  # 1 - GIoU reaches 2


def test_infinite_float_overrides_round_trip():
  """`mot-jax config show kalman_deepsort` prints kalman.min_height=-inf; --set takes it back."""
  assert load_config("kalman", ["kalman.min_height=-inf"]).settings(
      "kalman").min_height == float("-inf")
  assert load_config("kalman_deepsort").settings("kalman").min_height == float("-inf")
  with pytest.raises(ConfigError, match="kalman.min_height"):
    load_config("kalman", ["kalman.min_height=inf"])


def test_greedy_matching_is_ab3dmots_greedy_match():
  """Against a transcription of AB3DMOT's rule (every cell in ascending cost, taken when its
  row and column are free, pairs above the threshold rejected after the pass)."""
  from mot_jax.tracking.association import greedy_matching
  rng = np.random.default_rng(4)
  for trial in range(300):
    t, d = rng.integers(0, 9), rng.integers(0, 9)
    cost = rng.uniform(0, 2, (t, d))
    thr = float(rng.uniform(0.2, 1.5))
    ref, rows, cols = [], set(), set()
    for k in np.argsort(cost.reshape(-1), kind="stable"):
      i, j = divmod(int(k), d)
      if i not in rows and j not in cols:
        rows.add(i)
        cols.add(j)
        if cost[i, j] <= thr:
          ref.append((i, j))
    m, ut, ud = greedy_matching(cost, thr, np.arange(t), np.arange(d))
    assert sorted(map(tuple, m.tolist())) == sorted(ref), trial
    assert sorted(ut.tolist() + m[:, 0].tolist()) == list(range(t))
    assert sorted(ud.tolist() + m[:, 1].tolist()) == list(range(d))


def test_centre3d_cost_is_the_distance_of_the_centres():
  from mot_jax.costs.centre3d import centre_distance
  a = np.array([[0.0, 1.0, 10.0, 1.5, 1.6, 3.9, 0.3]], np.float32)
  b = np.array([[3.0, 1.0, 14.0, 1.7, 0.6, 0.8, 2.0], [0.0, 1.0, 10.0, 9.0, 9.0, 9.0, 1.0]],
               np.float32)
  np.testing.assert_allclose(np.asarray(centre_distance(a, b)), [[5.0, 0.0]], atol=1e-6)
  with pytest.raises(ConfigError, match=r"centre3d.gate must be in \(0, 100\] metres"):
    load_config("ab3dmot", ["per_class.cyclist.centre3d.gate=0"])


def test_report_tentative_at_start_reports_them_in_the_first_n_init_frames():
  """AB3DMOT's frame_count <= min_hits: the first n_init frames report tentative tracks."""
  frames = [(np.array([[100.0 + 2 * k, 50.0, 30.0, 60.0]]), np.array([0.9])) for k in range(6)]
  def ids_per_frame(overrides):
    res = build_tracker(load_config("kalman", overrides)).run(frames, (640, 480))
    return [int(np.sum(res.frame == k + 1)) for k in range(6)]
  assert ids_per_frame([]) == [0, 0, 1, 1, 1, 1]
  assert ids_per_frame(["tracker.report_tentative_at_start=true"]) == [1, 1, 1, 1, 1, 1]
  with pytest.raises(ConfigError, match="report_tentative_at_start is not read: tracker.n_init=1"):
    load_config("kalman", ["tracker.n_init=1", "tracker.report_tentative_at_start=true"])


def test_coasting_score_decays_and_confident_detections_confirm_at_once():
  # Object 0 scores 0.95, objects 1 and 2 score 0.6; object 0 is missed in frames 6 and 7.
  def frames():
    for k, (boxes, _) in enumerate(_line_frames(10, miss={(5, 0), (6, 0)})):
      scores = np.full(len(boxes), 0.6)
      if k not in (5, 6):
        scores[0] = 0.95
      yield boxes, scores
  tr = _kalman("tracker.n_init=3", "tracker.max_age=4", "tracker.capacity=8",
               "tracker.output_max_misses=2", "tracker.coast_score_decay=0.5",
               "tracker.confirm_score=0.9")
  state = tr.init((640, 480))
  reported = []
  for boxes, scores in frames():
    state, tracks = tr.step(state, boxes, scores)
    reported.append(dict(zip(tracks.ids.tolist(), tracks.scores.tolist())))
  # The confident object is confirmed at birth; the others need their 3 hits.
  assert list(reported[0]) == [1] and sorted(reported[2]) == [1, 2, 3]
  # While missed it reports its last score x 0.5 per missed frame, then its new score.
  assert reported[4][1] == pytest.approx(0.95)
  assert reported[5][1] == pytest.approx(0.95 * 0.5)
  assert reported[6][1] == pytest.approx(0.95 * 0.25)
  assert reported[7][1] == pytest.approx(0.95) and reported[7][2] == pytest.approx(0.6)
  # The default reports a missed track with the score 0, and confirms by hits only.
  state = (tr := _kalman("tracker.n_init=3", "tracker.max_age=4", "tracker.capacity=8",
                         "tracker.output_max_misses=2")).init((640, 480))
  reported = []
  for boxes, scores in frames():
    state, tracks = tr.step(state, boxes, scores)
    reported.append(dict(zip(tracks.ids.tolist(), tracks.scores.tolist())))
  assert reported[0] == {} and reported[5][1] == 0.0


def test_unread_lifecycle_keys_are_refused():
  with pytest.raises(ConfigError, match="coast_score_decay.*output_max_misses=0"):
    load_config("kalman", ["tracker.coast_score_decay=0.5"])
  with pytest.raises(ConfigError, match="confirm_score.*n_init=1"):
    load_config("kalman", ["tracker.n_init=1", "tracker.confirm_score=0.9"])
  with pytest.raises(ConfigError, match="confirm_score must be None or a score"):
    load_config("kalman", ["tracker.confirm_score=2"])
