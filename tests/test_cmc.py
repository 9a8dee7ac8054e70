"""Camera-motion compensation (mot_jax/tracking/cmc.py, the Kalman filter's warp): the warp of a
track's state and covariance against the 8x8 computation, both estimators against known
motions, a jerky panning and zooming synthetic camera on which plain Kalman loses identities
and CMC keeps them (detections and frames), the per-sequence cache, and the refusals."""

from __future__ import annotations

import dataclasses

import cv2
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import synthetic
from mot_jax.config import active_keys, build_tracker, load_config
from mot_jax.data import motchallenge as mc
from mot_jax.errors import ConfigError, InputError
from mot_jax.eval import metrics
from mot_jax.motion import kalman
from mot_jax.synthetic.camera import CameraConfig, render_camera_frames, simulate_camera
from mot_jax.tracking import cmc
from mot_jax.tracking.types import Frame

FRAMES = 40
WORLD = synthetic.SceneConfig(seed=3, num_frames=FRAMES, num_objects=80, width=720, height=405,
                              min_height=40.0, max_height=120.0, walk_speed=(0.5, 1.0),
                              initial_fraction=0.8, crossing_fraction=0.4, jitter_sigma=0.04,
                              false_positives_per_frame=1.0)


def _similarity(s, theta, tx, ty):
  c, n = s * np.cos(theta), s * np.sin(theta)
  return np.array([[c, -n, tx], [n, c, ty]])


# ------------------------------------------------------------------------------ the warp

def test_kalman_warp_is_the_8x8_similarity_of_state_and_covariance():
  """x' = T x + (t, 0), P' = T P T^T with T = blockdiag(A, 1, s, A, 1, s), A = s R: by hand on
  the full 8x8 filter (Deep SORT's order cx, cy, a, h, vcx, vcy, va, vh), against the warp on
  the four 2x2 blocks the filter carries."""
  params = kalman.filter_params(kalman.KalmanConfig())
  state = kalman.init(params, jnp.array([300.0, 200.0, 40.0, 100.0]), 0.9, None)
  for box in ([305.0, 198.0, 41.0, 102.0], [311.0, 195.0, 40.0, 103.0]):  # correlations
    state, _, _ = kalman.predict(params, state, None)
    state = kalman.update(params, state, jnp.array(box), 0.9, True, None)
  m = _similarity(1.07, 0.03, 12.5, -4.0)
  got = np.asarray(kalman.warp(params, state, jnp.asarray(m, jnp.float32)), np.float64)

  x = np.asarray(state, np.float64)
  mean = np.concatenate([x[0], x[1]])
  cov = np.zeros((8, 8))
  for i in range(4):
    cov[i, i], cov[i + 4, i + 4] = x[2, i], x[4, i]
    cov[i, i + 4] = cov[i + 4, i] = x[3, i]
  s = 1.07
  t8 = np.zeros((8, 8))
  for o in (0, 4):
    t8[o:o + 2, o:o + 2] = m[:, :2]
    t8[o + 2, o + 2], t8[o + 3, o + 3] = 1.0, s
  mean_w = t8 @ mean
  mean_w[:2] += m[:, 2]
  cov_w = t8 @ cov @ t8.T
  np.testing.assert_allclose(got[0], mean_w[:4], rtol=1e-5)
  np.testing.assert_allclose(got[1], mean_w[4:], rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(got[2], np.diag(cov_w)[:4], rtol=1e-5)
  np.testing.assert_allclose(got[3], np.diag(cov_w[:4, 4:]), rtol=1e-5)
  np.testing.assert_allclose(got[4], np.diag(cov_w)[4:], rtol=1e-5)
  # The block layout holds it exactly: cx and cy stay uncorrelated (the filter keeps their
  # blocks equal, which a similarity maps to equal blocks).
  assert x[2, 0] == x[2, 1] and x[3, 0] == x[3, 1] and x[4, 0] == x[4, 1]
  off = cov_w.copy()
  for i in range(4):
    off[i, i] = off[i + 4, i + 4] = off[i, i + 4] = off[i + 4, i] = 0.0
  np.testing.assert_allclose(off, 0.0, atol=1e-6 * np.abs(cov_w).max())
  # The identity leaves the state as it was.
  same = kalman.warp(params, state, jnp.asarray(cmc.IDENTITY))
  np.testing.assert_array_equal(np.asarray(same), np.asarray(state))


# ------------------------------------------------------------------------------ estimators

def test_detection_estimator_recovers_a_translation_and_scale_among_outliers():
  rng = np.random.default_rng(0)
  n = 14
  xy = rng.uniform([50, 100], [1800, 900], (n, 2))
  h = rng.uniform(60, 250, n)
  prev = np.column_stack([xy, 0.4 * h, h])
  true = _similarity(1.03, 0.0, 40.0, -12.0)
  c = prev[:, :2] + prev[:, 2:] / 2
  c2 = c @ true[:, :2].T + true[:, 2] + rng.normal(0, 1.0, (n, 2))
  wh2 = prev[:, 2:] * 1.03 * np.exp(rng.normal(0, 0.01, (n, 1)))
  cur = np.column_stack([c2 - wh2 / 2, wh2])
  # Two tracks were missed this frame, two detections are new people, three are clutter
  # placed beside real boxes (the candidates RANSAC must reject).
  cur = np.concatenate([cur[2:], rng.uniform([0, 0, 40, 100], [1800, 900, 80, 200], (2, 4)),
                        cur[2:5] + [25.0, 10.0, 0.0, 0.0]])
  m, agree = cmc.estimate_from_boxes(prev, rng.permutation(cur), 1920, cmc.CMCConfig())
  assert agree >= n - 2 - 1
  assert abs(np.sqrt(np.linalg.det(m[:, :2])) - 1.03) < 0.005
  np.testing.assert_allclose(m[:, 2], true[:, 2], atol=4.0)  # translation at the origin
  np.testing.assert_allclose(m[:, :2] @ [960, 540] + m[:, 2], true[:, :2] @ [960, 540]
                             + true[:, 2], atol=1.5)  # at the image centre
  # Too few boxes, or nothing that lines up: the identity.
  few, _ = cmc.estimate_from_boxes(prev[:3], cur[:3], 1920, cmc.CMCConfig())
  np.testing.assert_array_equal(few, cmc.IDENTITY)
  far = prev + [900.0, 0.0, 0.0, 0.0]  # beyond max_shift of every box
  none, agree = cmc.estimate_from_boxes(prev, far, 1920, cmc.CMCConfig())
  assert agree == 0 and np.array_equal(none, cmc.IDENTITY)


def test_frame_estimator_recovers_a_known_similarity_with_moving_boxes():
  rng = np.random.default_rng(1)
  base = cv2.resize(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), (640, 480),
                    interpolation=cv2.INTER_CUBIC)
  base = cv2.GaussianBlur(base, (3, 3), 0)
  true = _similarity(1.02, 0.01, -9.0, 5.0)
  nxt = cv2.warpAffine(base, true, (640, 480), borderMode=cv2.BORDER_REFLECT)
  # A "person" that moves against the camera: masked out by its box.
  boxes = np.array([[300.0, 200.0, 60.0, 150.0]])
  nxt[200:350, 330:390] = 255 - nxt[200:350, 330:390]
  cfg = cmc.CMCConfig(method="frames")
  m, inliers = cmc.estimate_from_frames(cmc.grey_frame(base, 2), boxes + [0, 0, 40, 0],
                                        cmc.grey_frame(nxt, 2), cfg)
  assert inliers >= 50
  for p in ([320, 240], [50, 50], [600, 430]):
    np.testing.assert_allclose(m[:, :2] @ p + m[:, 2], true[:, :2] @ p + true[:, 2], atol=1.0)


# ------------------------------------------------------------------------------ the scene

@pytest.fixture(scope="module")
def camera_scene():
  scene = simulate_camera(WORLD, CameraConfig(seed=1))
  return scene, list(render_camera_frames(scene))


def _score(scene, res):
  hyp = mc.TrackRows(frame=res.frame, ids=res.ids, boxes=res.boxes, scores=res.scores)
  return metrics.evaluate_sequence(scene.ground_truth(), hyp, scene.num_frames,
                                   benchmark="MOT15")


def _run(scene, overrides=(), images=None, warps=None):
  tracker = build_tracker(load_config("kalman", list(overrides)))
  frames = [Frame(b, s, None, None if images is None else images[k],
                  None if warps is None else warps[k])
            for k, (b, s) in enumerate(scene.frames())]
  return tracker, tracker.run(frames, scene.size)


def test_panning_zooming_camera_plain_kalman_loses_identities_cmc_keeps_them(camera_scene):
  """Measured (this scene, 40 frames, ~20 people in view, pan jumps of up to 14 px a frame):
  IDF1 plain Kalman 35.9, with the true warps 48.6, estimated from the detections 47.7, from
  the frames 48.6; IDsw 19 / 3 / 4 / 3.

  The detection estimator runs here with a RANSAC tolerance of 0.15 track heights, not its
  default 0.05 (what leave-one-sequence-out chose on the real sequences, where a wrong fit on
  a fixed camera costs more than a missed one): this scene zooms by up to 2 % and its people
  walk 2-4 % of their height a frame, and its detector jitters boxes by 4 %, so 5 % admits too
  few tracks to fit (measured: IDF1 36.4, IDsw 18, about plain Kalman's)."""
  scene, images = camera_scene
  assert len(scene.gt_frame) / FRAMES > 15  # a crowd to line up
  shift = np.abs(scene.warps[:, :, 2]).max()
  assert shift > 8  # pixels per frame: a jerky pan, not a drift
  plain = _score(scene, _run(scene)[1])
  oracle = _score(scene, _run(scene, ["cmc.method=detections"], warps=scene.warps)[1])
  by_dets = _score(scene, _run(scene, ["cmc.method=detections",
                                       "cmc.inlier_threshold=0.15"])[1])
  by_frames = _score(scene, _run(scene, ["cmc.method=frames"], images=images)[1])
  print({k: (round(plain[k], 1), round(oracle[k], 1), round(by_dets[k], 1),
             round(by_frames[k], 1)) for k in ("IDF1", "HOTA", "MOTA", "IDsw")})
  for got in (oracle, by_dets, by_frames):
    assert got["IDF1"] > plain["IDF1"] + 10
    assert got["IDsw"] < plain["IDsw"] / 2
  for got in (by_dets, by_frames):  # the estimates come close to the true motion
    assert got["IDF1"] > oracle["IDF1"] - 5


def test_estimates_match_the_scene_camera(camera_scene):
  scene, images = camera_scene
  cfg = cmc.CMCConfig(method="frames")
  errs = []
  for k in range(1, FRAMES):
    _, d = scene.frame_slice(k)
    m, _ = cmc.estimate_from_frames(cmc.grey_frame(images[k - 1], 2), scene.det_box[d],
                                    cmc.grey_frame(images[k], 2), cfg)
    centre = np.array([240.0, 135.0])
    errs.append(np.linalg.norm((m[:, :2] - scene.warps[k][:, :2]) @ centre + m[:, 2]
                               - scene.warps[k][:, 2]))
  assert np.median(errs) < 0.5 and max(errs) < 2.0  # pixels at the image centre


def test_no_recompile_and_default_unchanged(camera_scene):
  """CMC on: one compile per detection bucket, as without it; cmc.method=none is the tracker
  without CMC (no warp input), and the identity warp changes no track."""
  scene, _ = camera_scene
  plain, res = _run(scene)
  on, res_id = _run(scene, ["cmc.method=detections"],
                    warps=np.tile(cmc.IDENTITY, (FRAMES, 1, 1)))
  assert on.compile_count == plain.compile_count
  np.testing.assert_array_equal(res.rows(), res_id.rows())


def test_every_cmc_key_changes_the_tracks_where_read(camera_scene):
  scene, images = camera_scene
  frames = scene.frames()[:25]
  alternatives = {"max_shift": 0.02, "inlier_threshold": 0.6, "min_inliers": 12,
                  "prefer_identity": False, "downscale": 1, "max_features": 30}

  def rows(over):
    tracker = build_tracker(load_config("kalman", over))
    fr = [Frame(b, s, None, images[k]) for k, (b, s) in enumerate(frames)]
    return tracker.run(fr, scene.size).rows()

  for method in ("detections", "frames"):
    base_over = [f"cmc.method={method}"]
    keys = [k for k in active_keys(load_config("kalman", base_over)) if k.startswith("cmc.")]
    base = rows(base_over)
    for key in keys:
      if key == "cmc.method":
        continue
      got = rows(base_over + [f"{key}={alternatives[key.split('.')[1]]}"])
      assert got.shape != base.shape or not np.array_equal(got, base), key


# ------------------------------------------------------------------------------ per sequence

def _write_sequence(root, scene, images, with_images: int | None = None):
  seq = root / "cam-00"
  (seq / "img1").mkdir(parents=True)
  (seq / "det").mkdir()
  n = FRAMES if with_images is None else with_images
  for k in range(n):
    cv2.imwrite(str(seq / "img1" / f"{k + 1:06d}.png"), images[k])
  rows = [f"{f},-1,{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.4f}\n"
          for f, b, s in zip(scene.det_frame, scene.det_box, scene.det_score)]
  (seq / "det" / "det.txt").write_text("".join(rows))
  (seq / "seqinfo.ini").write_text(
      f"[Sequence]\nname=cam-00\nimDir=img1\nframeRate=25\nseqLength={FRAMES}\n"
      f"imWidth={scene.size[0]}\nimHeight={scene.size[1]}\nimExt=.png\n")
  return seq


def test_frame_warps_cached_per_sequence_equal_the_online_estimate(camera_scene, tmp_path):
  from mot_jax import runner
  scene, images = camera_scene
  seq_dir = _write_sequence(tmp_path, scene, images)
  seq = mc.load_sequence(seq_dir)
  cfg = cmc.CMCConfig(method="frames")
  cache = tmp_path / "cache"
  warps, info = cmc.sequence_warps(seq, cfg, cache=cache)
  assert not info["cached"] and info["frames"] == FRAMES and info["path"].is_file()
  again, info2 = cmc.sequence_warps(seq, cfg, cache=cache)
  assert info2["cached"] and info2["path"] == info["path"]
  np.testing.assert_array_equal(again, warps)
  other, info3 = cmc.sequence_warps(seq, dataclasses.replace(cfg, downscale=1), cache=cache)
  assert not info3["cached"] and info3["path"] != info["path"]
  # The command line's path (cached warps) gives the tracks of the online API (images).
  tracker = build_tracker(load_config("kalman", ["cmc.method=frames"]))
  online = tracker.run(seq.iter_frames(images=True), scene.size)
  with pytest.MonkeyPatch.context() as mp:
    mp.setenv(cmc.CACHE_DIR_ENV, str(cache))
    runner.track_sequence(tracker, seq_dir, tmp_path / "out", sequence=seq)
  assert len(list(cache.iterdir())) == 2  # read from the cache, not computed again
  written = mc.read_results(tmp_path / "out" / "cam-00.txt")
  order = np.lexsort((online.ids, online.frame))  # the file's order: frame, then id
  np.testing.assert_array_equal(written.frame, online.frame[order])
  np.testing.assert_array_equal(written.ids, online.ids[order])
  np.testing.assert_allclose(written.boxes, online.boxes[order], atol=0.006)


def test_refusals(camera_scene, tmp_path):
  scene, images = camera_scene
  with pytest.raises(ConfigError, match="motion model 'lstm'.*has no warp"):
    load_config("lstm", ["cmc.method=detections"])
  with pytest.raises(ConfigError, match="only read with cmc.method='frames'"):
    load_config("kalman", ["cmc.method=detections", "cmc.downscale=4"])
  with pytest.raises(ConfigError, match="cmc.method is not read"):
    load_config("kalman3d", ["cmc.method=detections"])
  seq = mc.load_sequence(_write_sequence(tmp_path, scene, images, with_images=5))
  with pytest.raises(ConfigError, match="images for 5 of its 40 frames"):
    cmc.sequence_warps(seq, cmc.CMCConfig(method="frames"), cache=tmp_path / "c")
  frames_tracker = build_tracker(load_config("kalman", ["cmc.method=frames"]))
  state = frames_tracker.init(scene.size)
  b, s = scene.frames()[0]
  with pytest.raises(InputError, match="pass image= to step"):
    frames_tracker.step(state, b, s)
  plain = build_tracker(load_config("kalman"))
  with pytest.raises(InputError, match="no camera-motion compensation"):
    plain.step(plain.init(scene.size), b, s, warp=cmc.IDENTITY)
  with pytest.raises(InputError, match=r"warp: expected a finite \[2, 3\]"):
    frames_tracker.step(frames_tracker.init(scene.size), b, s, warp=np.eye(3))
