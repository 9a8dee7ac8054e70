"""OC-SORT's observation-centric parts (issue 21, item 2): OCR (the ``iou_last`` term and the
``ocr`` stage), OCM (the ``ocm`` term) and ORU (``motion=oru``), on constructed inputs."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import synthetic
from mot_jax.config import build_tracker, load_config
from mot_jax.contracts import Observation
from mot_jax.costs import ocm as ocm_term
from mot_jax.costs.observations import direction_extras, previous_centre
from mot_jax.errors import ConfigError
from mot_jax.motion import kalman
from mot_jax.motion import kalman_xyxy as kx
from mot_jax.motion import oru
from test_every_key import SCENE  # the crowded scene every key must act on

OCR = "experiments/configs/kalman_ocr.py"
OCM = "stages.cascade.cost=iou+0.2*ocm"


# ------------------------------------------------------------------------------------- OCR

def _stop_behind_occluder():
  """One pedestrian (40 x 80 px) walking right at 10 px a frame for 12 frames, unseen for 6,
  then detected again where it was last seen (it stopped): the filter's prediction has walked
  on by ~70 px, more than a box width."""
  frames = []
  for k in range(12):
    frames.append((np.array([[100.0 + 10 * k, 200.0, 40.0, 80.0]]), np.array([0.9])))
  frames += [(np.zeros((0, 4)), np.zeros(0))] * 6
  last = frames[11][0]
  frames += [(last.copy(), np.array([0.9]))] * 4
  return frames


def _ids(cfg, frames):
  tracker = build_tracker(cfg)
  state = tracker.init((640, 480))
  out = []
  for boxes, scores in frames:
    state, tracks = tracker.step(state, boxes, scores)
    out.append(tracks.ids.tolist())
  return out


def test_ocr_recovers_the_identity_the_prediction_lost():
  frames = _stop_behind_occluder()
  plain = _ids(load_config("kalman"), frames)
  ocr = _ids(load_config(OCR), frames)
  assert plain[:12] == ocr[:12] and plain[11] == [1]
  # IoU on the prediction fails: a new track (id 2), reported once confirmed
  assert plain[18] == [] and plain[-1] == [2]
  # the last observation's IoU recovers track 1 in the frame it reappears
  assert ocr[18:] == [[1]] * 4


def test_iou_last_reads_the_last_observed_box():
  frames = _stop_behind_occluder()[:16]
  tracker = build_tracker(load_config(OCR))
  state = tracker.init((640, 480))
  for boxes, scores in frames:
    state, _ = tracker.step(state, boxes, scores)
  slot = int(np.flatnonzero(state.table.track_id == 1)[0])
  np.testing.assert_allclose(np.asarray(state.slots.extras["iou_last"]["box"][slot]),
                             [230.0, 240.0, 40.0, 80.0])  # frame 12's box, (cx, cy, w, h)
  assert abs(float(state.slots.pred[slot, 0]) - 230.0) > 30  # the prediction walked on (4 frames)


# ------------------------------------------------------------------------------------- OCM

# Far targets: OC-SORT's direction is v / (|v| + 1e-6), and at |v| = 1000 px the 1e-6 is below
# float32's resolution, so the cosine of two parallel directions is exactly +-1 (near 1 arccos
# turns a rounding error of the cosine into a much larger one of the angle).
@pytest.mark.parametrize("target, angle", [((1000.0, 0.0), 0.0), ((0.0, 1000.0), 90.0),
                                           ((-1000.0, 0.0), 180.0), ((500.0, 500.0), 45.0)])
def test_ocm_cost_is_score_times_angle_over_pi(target, angle):
  cost = ocm_term.angle_cost(jnp.array([[1.0, 0.0]]), jnp.array([[0.0, 0.0]]),
                             jnp.array([target]), jnp.array([0.8]))
  np.testing.assert_allclose(np.asarray(cost), [[0.8 * angle / 180.0]], atol=1e-5)


def test_ocm_arccos_equals_numpys():
  x = np.concatenate([np.linspace(-1, 1, 20001), [-1.0, -0.5, 0.0, 0.5, 1.0]]).astype(np.float32)
  np.testing.assert_allclose(np.asarray(ocm_term.arccos(jnp.asarray(x))),
                             np.arccos(x.astype(np.float64)), atol=1e-6)


def test_ocm_without_a_direction_is_ninety_degrees():
  cost = ocm_term.angle_cost(jnp.zeros((1, 2)), jnp.zeros((1, 2)),
                             jnp.array([[3.0, 4.0], [-7.0, 1.0]]), jnp.array([1.0, 0.5]))
  np.testing.assert_allclose(np.asarray(cost), [[0.5, 0.25]], atol=1e-6)


def _observe(ex, extras, centre, matched, birth=False):
  box = jnp.array([centre[0], centre[1], 10.0, 20.0], jnp.float32)
  obs = Observation(box=box, score=jnp.float32(0.9), features={}, occlusion=jnp.float32(0))
  return ex.update({}, extras, obs, jnp.bool_(matched), jnp.bool_(birth))


def test_ocm_direction_starts_delta_t_frames_back():
  """OC-SORT's velocity: from the observation delta_t frames before the new one (the oldest of
  the last delta_t frames that has one, else the last observation) to the new one."""
  ex = direction_extras(3)
  e = _observe(ex, ex.init({}), (0.0, 0.0), False, birth=True)  # frame 0
  e = _observe(ex, e, (1.0, 0.0), True)  # frame 1: from frame 0
  np.testing.assert_allclose(np.asarray(e["direction"]), [1.0, 0.0], atol=1e-5)
  e = _observe(ex, e, (2.0, 0.0), True)  # frame 2
  e = _observe(ex, e, (3.0, 0.0), True)  # frame 3
  e = _observe(ex, e, (3.0, 3.0), True)  # frame 4: from frame 1 (3 back) to (3, 3)
  np.testing.assert_allclose(np.asarray(e["direction"]), np.array([2.0, 3.0]) / np.sqrt(13),
                             atol=1e-5)
  # the next association starts a detection's direction at frame 2 (3 frames before frame 5)
  np.testing.assert_allclose(np.asarray(previous_centre(e)), [2.0, 0.0])
  for _ in range(3):  # coasting: the window empties, the direction stays
    e = _observe(ex, e, (99.0, 99.0), False)
  np.testing.assert_allclose(np.asarray(previous_centre(e)), [3.0, 3.0])  # the last one
  np.testing.assert_allclose(np.asarray(e["direction"]), np.array([2.0, 3.0]) / np.sqrt(13),
                             atol=1e-5)


def test_ocm_changes_an_ambiguous_assignment():
  """Two tracks cross: their predictions overlap both detections equally, and only the
  direction tells them apart."""
  def frame(k):
    a = (100.0 + 10 * k, 200.0)  # walks right
    b = (300.0 - 10 * k, 200.0)  # walks left
    return np.array([[a[0], a[1], 40, 80], [b[0], b[1], 40, 80]], float), np.array([0.9, 0.9])

  cfg = load_config("kalman", [OCM])
  tracker = build_tracker(cfg)
  state = tracker.init((640, 480))
  for k in range(6):
    state, _ = tracker.step(state, *frame(k))
  slots = np.flatnonzero(state.table.alive)
  np.testing.assert_allclose(np.abs(np.asarray(state.slots.extras["ocm"]["direction"])[slots]),
                             [[1, 0], [1, 0]], atol=1e-4)


# ------------------------------------------------------------------------------------- ORU

def _dense_xyxy(q=0.01, r=0.1, p0=1.0):
  f = np.block([[np.eye(4), np.eye(4)], [np.zeros((4, 4)), np.eye(4)]])
  h = np.hstack([np.eye(4), np.zeros((4, 4))])

  def predict(x, p):
    return f @ x, f @ p @ f.T + q * np.eye(8)

  def update(x, p, z):
    s = h @ p @ h.T + r * np.eye(4)
    k = p @ h.T @ np.linalg.inv(s)
    return x + k @ (z - h @ x), (np.eye(8) - k @ h) @ p

  def init(z):
    return np.concatenate([z, np.zeros(4)]), np.eye(8) * p0

  return init, predict, update


def _xyxy(b):
  b = np.asarray(b, np.float64)
  return np.concatenate([b[:2] - b[2:] / 2, b[:2] + b[2:] / 2])


BOXES = np.array([[100.0, 200.0, 40.0, 80.0], [108.0, 201.0, 41.0, 81.0],
                  [116.0, 202.5, 41.0, 82.0], [160.0, 210.0, 50.0, 90.0]])


def _run_model(model, pattern):
  """Two slots through init, then per frame predict + update (vmapped, jitted), slot 0 with
  ``pattern`` (True: matched to the frame's box), slot 1 matched every frame."""
  params = model.params
  step_predict = jax.jit(jax.vmap(model.predict, in_axes=(None, 0, None)))
  step_update = jax.jit(jax.vmap(model.update, in_axes=(None, 0, 0, 0, 0, None)))
  s = jax.vmap(model.init, in_axes=(None, 0, 0, None))(
      params, jnp.asarray(np.stack([BOXES[0]] * 2), jnp.float32), jnp.ones(2), None)
  for k, seen in enumerate(pattern, start=1):
    s, _, _ = step_predict(params, s, None)
    box = jnp.asarray(np.stack([BOXES[k]] * 2), jnp.float32)
    s = step_update(params, s, box, jnp.ones(2), jnp.array([seen, True]), None)
  return s


def test_oru_re_updates_over_the_virtual_trajectory():
  """Seen at frames 0, 1, missed at 2, seen at 3 (g = 1): from the state after frame 1, predict
  + update on the box halfway between frames 1 and 3, then predict + update on frame 3's box;
  the 8x8 filter transcribed in NumPy is the reference."""
  model = oru.observation_centric(kx.make_kalman_xyxy_motion_model())
  s = _run_model(model, [True, False, True])
  init, predict, update = _dense_xyxy()
  x, p = init(_xyxy(BOXES[0]))
  x, p = update(*predict(x, p), _xyxy(BOXES[1]))
  for i in (1, 2):
    virtual = BOXES[1] + (BOXES[3] - BOXES[1]) * i / 2
    x, p = update(*predict(x, p), _xyxy(virtual))
  got = kx._kf._unpack(s["kf"][0])
  np.testing.assert_allclose(np.asarray(got["pos"]), x[:4], rtol=1e-5)
  np.testing.assert_allclose(np.asarray(got["vel"]), x[4:], rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(np.asarray(got["p_pp"]), np.diag(p)[:4], rtol=1e-5)
  np.testing.assert_allclose(np.asarray(got["p_vv"]), np.diag(p)[4:], rtol=1e-5)
  np.testing.assert_array_equal(np.asarray(s["frozen"][0]), np.asarray(s["kf"][0]))
  np.testing.assert_allclose(np.asarray(s["last"][0]), BOXES[3])
  assert int(s["since"][0]) == 0
  # The plain filter's one update from the long prediction differs (what ORU replaces).
  x2, p2 = init(_xyxy(BOXES[0]))
  x2, p2 = update(*predict(x2, p2), _xyxy(BOXES[1]))
  x2, p2 = update(*predict(*predict(x2, p2)), _xyxy(BOXES[3]))
  assert np.abs(x2 - x).max() > 1e-3


def test_oru_without_a_gap_is_the_filter():
  for base in (kx.make_kalman_xyxy_motion_model(), kalman.make_kalman_motion_model()):
    s = _run_model(oru.observation_centric(base), [True, True, True])
    ref = _run_model(base, [True, True, True])
    np.testing.assert_array_equal(np.asarray(s["kf"]), np.asarray(ref))


def test_oru_on_deep_sorts_filter_replays_its_own_steps():
  """Deep SORT's filter (noise proportional to the height): the re-update is its own predict
  and update over the interpolated (cx, cy, w, h) boxes."""
  base = kalman.make_kalman_motion_model()
  s = _run_model(oru.observation_centric(base), [True, False, True])
  params = base.params
  x = base.init(params, jnp.asarray(BOXES[0], jnp.float32), 1.0, None)
  x = base.update(params, base.predict(params, x, None)[0], jnp.asarray(BOXES[1], jnp.float32),
                  1.0, True, None)
  for i in (1, 2):
    virtual = jnp.asarray(BOXES[1] + (BOXES[3] - BOXES[1]) * i / 2, jnp.float32)
    x = base.update(params, base.predict(params, x, None)[0], virtual, 1.0, True, None)
  np.testing.assert_allclose(np.asarray(s["kf"][0]), np.asarray(x), rtol=1e-5, atol=1e-5)


# ------------------------------------------------------------------------- keys: read or refused

@pytest.mark.parametrize("config, override, why", [
    ("kalman", "iou_last.gate=0.5", "iou_last"),
    ("kalman", "ocm.delta_t=4", "ocm"),
    ("kalman", "oru.base=kalman_xyxy", "oru"),
    ("kalman", "stages.ocr.enabled=false", "no stage 'ocr'"),
])
def test_settings_of_parts_not_used_are_refused(config, override, why):
  with pytest.raises(ConfigError, match=why):
    load_config(config, [override])


def test_oru_refuses_the_other_filters_settings_and_camera_motion():
  with pytest.raises(ConfigError, match="kalman_xyxy"):
    load_config("kalman", ["motion=oru", "kalman_xyxy.std_position=1.0"])
  with pytest.raises(ConfigError, match="not read"):
    load_config("kalman", ["motion=oru", "cmc.method=detections"])
  with pytest.raises(ConfigError, match="oru.base"):
    load_config("kalman", ["motion=oru", "oru.base=lstm"])
  with pytest.raises(ConfigError, match="ocm.delta_t"):
    load_config("kalman", [OCM, "ocm.delta_t=0"])



@pytest.fixture(scope="module")
def crowd():
  return synthetic.simulate(SCENE).detection_frames()


def _rows(cfg, frames):
  tracker = build_tracker(cfg)
  state = tracker.init((SCENE.width, SCENE.height))
  out = []
  for boxes, scores in frames:
    state, tracks = tracker.step(state, boxes, scores)
    out.append(np.round(tracks.rows(), 3))
  return out


def _same(a, b):
  return len(a) == len(b) and all(x.shape == y.shape and np.array_equal(x, y)
                                  for x, y in zip(a, b))


ALL = [OCM, "motion=oru"]


@pytest.mark.parametrize("config, base, change", [
    ("kalman", [], [OCM]),  # OCM on
    ("kalman", [], ["motion=oru"]),  # ORU on
    ("kalman", [], ["motion=oru", "oru.base=kalman_xyxy"]),
    (OCR, ALL, ["iou_last.gate=0.3"]),
    (OCR, ALL, ["ocm.delta_t=1"]),
    (OCR, ALL, ["oru.base=kalman_xyxy"]),
    (OCR, ALL, ["stages.ocr.enabled=false"]),  # OCR off
])
def test_every_new_key_changes_the_tracks(crowd, config, base, change):
  before = _rows(load_config(config, base), crowd)
  after = _rows(load_config(config, base + change), crowd)
  assert not _same(before, after), change


def test_the_parts_compile_once_per_capacity(crowd):
  """All three parts on: the step compiles once per (T, D) seen, and a second sequence through
  the same tracker compiles nothing (fixed-capacity memory, the ORU loop's bound is data)."""
  tracker = build_tracker(load_config(OCR, ALL))
  shapes = set()
  for run in range(2):
    state = tracker.init((SCENE.width, SCENE.height))
    for boxes, scores in crowd:
      t = state.slots.capacity
      state, _ = tracker.step(state, boxes, scores)
      shapes.add((t, state.slots.det_capacity))
    if run == 0:
      first = tracker.compile_count
  assert tracker.compile_count == first == len(shapes)
