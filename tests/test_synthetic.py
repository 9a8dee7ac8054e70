"""Tests of the synthetic scene generator (mot_jax.synthetic) and the track renderer."""

from __future__ import annotations

import configparser
import dataclasses

import cv2
import numpy as np
import pytest

from mot_jax import synthetic
from mot_jax.data.motchallenge import read_det, read_gt
from mot_jax.synthetic import SceneConfig
from mot_jax.visualize import render_tracks

SEEDS = (0, 1, 2, 3, 4)


@pytest.fixture(scope="module")
def default_seq(tmp_path_factory):
  """The default sequence (150 frames, 640x480), written once."""
  out = tmp_path_factory.mktemp("synth")
  return synthetic.generate_sequence(out, SceneConfig(seed=0))


@pytest.fixture(scope="module")
def scenes():
  return [synthetic.simulate(SceneConfig(seed=s, moving_camera=s % 2 == 1)) for s in SEEDS]


@pytest.mark.slow
def test_same_seed_same_bytes_different_seed_differs(tmp_path):
  cfg = SceneConfig(seed=7, num_frames=30)
  a = synthetic.generate_sequence(tmp_path / "a", cfg)
  b = synthetic.generate_sequence(tmp_path / "b", cfg)
  c = synthetic.generate_sequence(tmp_path / "c", dataclasses.replace(cfg, seed=8))
  for rel in ("gt/gt.txt", "det/det.txt", "seqinfo.ini", "img1/000017.jpg"):
    assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
  assert (a / "gt/gt.txt").read_bytes() != (c / "gt/gt.txt").read_bytes()
  assert (a / "det/det.txt").read_bytes() != (c / "det/det.txt").read_bytes()


def test_files_match_memory_and_layout(default_seq):
  cfg = SceneConfig(seed=0)
  gt_rows = np.loadtxt(default_seq / "gt/gt.txt", delimiter=",", ndmin=2)
  det_rows = np.loadtxt(default_seq / "det/det.txt", delimiter=",", ndmin=2)
  assert gt_rows.shape[1] == 9 and det_rows.shape[1] == 10
  scene = synthetic.simulate(cfg)
  np.testing.assert_array_equal(gt_rows, scene.gt_rows())
  np.testing.assert_array_equal(det_rows, scene.det_rows())
  # The project's strict readers accept the files (frame range, positive sizes, visibility).
  gt = read_gt(default_seq / "gt/gt.txt", cfg.num_frames)
  det = read_det(default_seq / "det/det.txt", cfg.num_frames)
  for rows in (gt_rows, det_rows):
    assert (rows[:, 4] > 0).all() and (rows[:, 5] > 0).all()
    assert rows[:, 0].min() >= 1 and rows[:, 0].max() <= cfg.num_frames
    assert (np.diff(rows[:, 0]) >= 0).all()  # sorted by frame
  assert (gt_rows[:, 6] == 1).all() and (gt_rows[:, 7] == 1).all()
  assert ((gt.vis >= 0) & (gt.vis <= 1)).all()
  assert (det_rows[:, 1] == -1).all() and (det_rows[:, 7:] == -1).all()
  assert ((det.scores > 0) & (det.scores <= 1)).all()
  # Detections lie inside the image.
  assert (det.boxes[:, 0] >= 0).all() and (det.boxes[:, 0] + det.boxes[:, 2] <= 640 + 1e-9).all()

  ini = configparser.ConfigParser()
  ini.read(default_seq / "seqinfo.ini")
  sec = ini["Sequence"]
  assert (sec["name"], sec["imDir"], sec["imExt"]) == ("synthetic-00", "img1", ".jpg")
  assert (int(sec["frameRate"]), int(sec["seqLength"])) == (25, 150)
  assert (int(sec["imWidth"]), int(sec["imHeight"])) == (640, 480)
  jpgs = sorted((default_seq / "img1").glob("*.jpg"))
  assert [p.name for p in jpgs] == [f"{k:06d}.jpg" for k in range(1, 151)]
  for k in (0, 149):
    assert cv2.imread(str(jpgs[k])).shape == (480, 640, 3)
  assert not list(default_seq.rglob("*.tmp"))  # no temporary files left behind


@pytest.mark.slow
def test_shorter_rerun_removes_stale_frames(tmp_path):
  seq = synthetic.generate_sequence(tmp_path, SceneConfig(num_frames=12))
  synthetic.generate_sequence(tmp_path, SceneConfig(num_frames=8))
  assert len(list((seq / "img1").glob("*.jpg"))) == 8


def _crossings(scene) -> list[tuple[int, int]]:
  """Pairs of ids whose centre-x order swaps between consecutive shared frames while their
  boxes overlap vertically in both frames."""
  pairs = []
  ids = np.unique(scene.gt_id)
  tracks = {}
  for i in ids:
    m = scene.gt_id == i
    tracks[i] = dict(zip(scene.gt_frame[m].tolist(), scene.gt_box[m]))
  for a in ids:
    for b in ids[ids > a]:
      shared = sorted(set(tracks[a]) & set(tracks[b]))
      for f0, f1 in zip(shared[:-1], shared[1:]):
        if f1 != f0 + 1:
          continue
        ba0, bb0, ba1, bb1 = tracks[a][f0], tracks[b][f0], tracks[a][f1], tracks[b][f1]
        d0 = (ba0[0] + ba0[2] / 2) - (bb0[0] + bb0[2] / 2)
        d1 = (ba1[0] + ba1[2] / 2) - (bb1[0] + bb1[2] / 2)
        v_overlap = all(min(p[1] + p[3], q[1] + q[3]) > max(p[1], q[1])
                        for p, q in ((ba0, bb0), (ba1, bb1)))
        if d0 * d1 < 0 and v_overlap:
          pairs.append((int(a), int(b)))
          break
  return pairs


def test_occlusions_and_crossings_in_every_sequence(scenes):
  for scene in scenes:
    assert (scene.gt_visibility < 0.5).any(), scene.config.seed
    assert (scene.gt_visibility == 0).any() or (scene.gt_visibility < 0.1).any()
    assert _crossings(scene), f"no crossing in seed {scene.config.seed}"
    # Ids are 1..K by first appearance.
    first = [scene.gt_id[scene.gt_frame == f] for f in np.unique(scene.gt_frame)]
    order = list(dict.fromkeys(np.concatenate(first).tolist()))
    assert order == list(range(1, len(order) + 1))


def test_moving_camera_pans(scenes):
  assert np.abs(scenes[0].camera_offset).max() == 0
  off = scenes[1].camera_offset
  assert np.ptp(off[:, 0]) > 5 and np.abs(np.diff(off[:, 0])).max() < 5  # visible but smooth


def test_stored_visibility_matches_exact_recomputation(scenes):
  scene = scenes[0]
  cfg = scene.config
  for f in range(1, cfg.num_frames + 1, 7):
    sl, _ = scene.frame_slice(f)
    boxes, ids = scene.gt_box[sl], scene.gt_id[sl]
    vis = synthetic.compute_visibility(boxes, synthetic.depth_order(boxes, ids), cfg.width,
                                       cfg.height)
    np.testing.assert_allclose(scene.gt_visibility[sl], vis, atol=5e-6)


def test_detector_statistics(scenes):
  full, low, fps = [], [], 0
  for scene in scenes:
    keys = set(zip(scene.det_frame.tolist(), scene.det_gt_id.tolist()))
    hit = np.array([(f, i) in keys for f, i in zip(scene.gt_frame.tolist(),
                                                   scene.gt_id.tolist())])
    v = scene.gt_visibility
    full.append(hit[v >= 0.999])
    low.append(hit[(v > 0.1) & (v < 0.5)])
    assert not hit[v == 0].any(), "a fully occluded box was detected"
    assert not hit[v < scene.config.detect_min_visibility].any()
    fps += int((scene.det_gt_id == -1).sum())
  miss_full = 1 - np.concatenate(full).mean()
  miss_low = 1 - np.concatenate(low).mean()
  assert miss_low > miss_full + 0.2, (miss_low, miss_full)
  assert fps > 0
  # True detections score higher than false positives on average.
  s = np.concatenate([sc.det_score for sc in scenes])
  src = np.concatenate([sc.det_gt_id for sc in scenes])
  assert s[src >= 0].mean() > s[src < 0].mean() + 0.2


def test_visibility_hand_built():
  # Far box 10x20 at the origin; the nearer one (lower bottom) covers a 5x10 corner of it.
  far, near = [0.0, 0.0, 10.0, 20.0], [5.0, 10.0, 10.0, 20.0]
  boxes = np.array([far, near])
  order = synthetic.depth_order(boxes)
  np.testing.assert_array_equal(order, [0, 1])
  vis = synthetic.compute_visibility(boxes, order, 100, 100)
  np.testing.assert_allclose(vis, [1 - 50 / 200, 1.0], rtol=0, atol=1e-12)
  # Two overlapping occluders: the union is counted once (the far box is fully covered).
  boxes = np.array([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 6.0, 11.0], [4.0, 0.0, 6.0, 12.0]])
  vis = synthetic.compute_visibility(boxes, np.array([0, 1, 2]), 100, 100)
  np.testing.assert_allclose(vis, [0.0, 1 - 2 * 11 / 66, 1.0], atol=1e-12)
  # Truncation: half the box is left of the image.
  vis = synthetic.compute_visibility(np.array([[-5.0, 10.0, 10.0, 10.0]]), np.array([0]), 50, 50)
  np.testing.assert_allclose(vis, [0.5], atol=1e-12)


@pytest.mark.slow
def test_visibility_against_pixel_mask():
  rng = np.random.default_rng(0)
  W, H = 60, 40
  for _ in range(20):
    n = int(rng.integers(1, 7))
    xy = rng.integers(-15, 55, (n, 2)).astype(np.float64)
    wh = rng.integers(1, 30, (n, 2)).astype(np.float64)
    boxes = np.concatenate([xy, wh], axis=1)
    order = rng.permutation(n)
    vis = synthetic.compute_visibility(boxes, order, W, H)
    # Oracle: paint integer-aligned boxes far-to-near on a pixel grid and count survivors.
    owner = -np.ones((H, W), np.int64)
    for j in order:
      x0, y0, w, h = boxes[j].astype(int)
      owner[max(y0, 0):max(min(y0 + h, H), 0), max(x0, 0):max(min(x0 + w, W), 0)] = j
    expect = np.array([(owner == j).sum() / (boxes[j, 2] * boxes[j, 3]) for j in range(n)])
    np.testing.assert_allclose(vis, expect, atol=1e-12)


@pytest.mark.slow
def test_render_tracks_sheet_and_video(default_seq, tmp_path):
  rows = np.loadtxt(default_seq / "gt/gt.txt", delimiter=",")[:, :6]
  sheet = render_tracks(default_seq, rows, tmp_path / "sheet.jpg")
  img = cv2.imread(str(sheet))
  assert img is not None and img.shape[1] <= 1600 and img.size > 0
  video = render_tracks(default_seq, rows, tmp_path / "tracks.mp4", max_frames=6, every=2)
  assert video.stat().st_size > 0
  cap = cv2.VideoCapture(str(video))
  assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
  cap.release()
  assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.jpg", "tracks.mp4"]
  # A window: frames first_frame.. (here 3 of them), reported through progress(done, total).
  seen = []
  n = int(np.max(rows[:, 0]))
  render_tracks(default_seq, rows, tmp_path / "late.mp4", first_frame=n - 2,
                progress=lambda done, total: seen.append(total))
  assert seen and set(seen) == {3}
  with pytest.raises(ValueError, match="first frame: expected 1.."):
    render_tracks(default_seq, rows, tmp_path / "bad.jpg", first_frame=n + 5)


def test_render_tracks_without_frames(tmp_path):
  from mot_jax.errors import DataFormatError
  (tmp_path / "img1").mkdir()
  with pytest.raises(DataFormatError, match="seqinfo.ini"):  # not a sequence folder
    render_tracks(tmp_path, np.zeros((0, 6)), tmp_path / "x.jpg")
  (tmp_path / "seqinfo.ini").write_text("[Sequence]\nname=x\nframeRate=10\nseqLength=3\n"
                                        "imWidth=64\nimHeight=48\n")
  with pytest.raises(FileNotFoundError, match="img1"):
    render_tracks(tmp_path, np.zeros((0, 6)), tmp_path / "x.jpg")


def test_det_identity_labels_written(tmp_path):
  """det/det_gt_ids.txt labels every det.txt row with the gt id it was drawn from."""
  import numpy as np
  from mot_jax import synthetic
  from mot_jax.data import motchallenge as mc
  seq = synthetic.generate_sequence(tmp_path, synthetic.SceneConfig(seed=1, num_frames=20),
                                    write_images=False)
  ids = np.loadtxt(seq / "det" / "det_gt_ids.txt", dtype=np.int64).reshape(-1)
  scene = synthetic.simulate(synthetic.SceneConfig(seed=1, num_frames=20))
  np.testing.assert_array_equal(ids, scene.det_gt_id)
  det = np.loadtxt(seq / "det" / "det.txt", delimiter=",").reshape(-1, 10)
  gt = mc.read_gt(seq / "gt" / "gt.txt")
  # A labelled detection overlaps its gt box of the same frame.
  for row, i in zip(det[:50], ids[:50]):
    if i < 0:
      continue
    g = gt.boxes[(gt.frame == row[0]) & (gt.ids == i)][0]
    lo = np.maximum(row[2:4], g[:2])
    hi = np.minimum(row[2:4] + row[4:6], g[:2] + g[2:])
    assert np.all(hi > lo)
