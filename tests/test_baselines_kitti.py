"""The KITTI 2D peers of experiments/baselines.py (experiments/external.py): the `trackers`
packages' output in the KITTI result format our evaluator reads, class by class, with the score
floor applied, on a tiny hand-made KITTI folder (no benchmark data needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))

pytest.importorskip("trackers")
import external  # noqa: E402  (experiments/external.py)
from mot_jax.eval import kitti as ek  # noqa: E402

FRAMES = 8
CALIB = "\n".join([f"P{i}: 700 0 600 0 0 700 180 0 0 0 1 0" for i in range(4)]
                  + ["R_rect: 1 0 0 0 1 0 0 0 1", "Tr_velo_cam: 1 0 0 0 0 1 0 0 0 0 1 0",
                     "Tr_imu_velo: 1 0 0 0 0 1 0 0 0 0 1 0"]) + "\n"


def _car(t):  # a car moving right, 8 px per frame
  return (100 + 8 * t, 150, 260 + 8 * t, 250)


def _ped(t):  # a pedestrian walking left
  return (800 - 3 * t, 120, 840 - 3 * t, 230)


def _kitti_root(tmp: Path) -> Path:
  root = tmp / "KITTI"
  train = root / "tracking" / "training"
  (train / "label_02").mkdir(parents=True)
  (train / "calib").mkdir()
  (train / "calib" / "0000.txt").write_text(CALIB)
  lab = []
  for t in range(FRAMES):
    for tid, typ, b in ((0, "Car", _car(t)), (1, "Pedestrian", _ped(t))):
      lab.append(f"{t} {tid} {typ} 0 0 -10 {b[0]} {b[1]} {b[2]} {b[3]} 1.5 1.6 3.9 0 1.6 10 0")
  (train / "label_02" / "0000.txt").write_text("\n".join(lab) + "\n")
  for cls, box, extra in (("Car", _car, "0,900,200,1000,260,0.3"), ("Pedestrian", _ped, "")):
    d = root / "detections" / "rrc" / "training" / cls
    d.mkdir(parents=True)
    rows = [f"{t},{box(t)[0]},{box(t)[1]},{box(t)[2]},{box(t)[3]},0.9" for t in range(FRAMES)]
    (d / "0000.txt").write_text("\n".join(rows + ([extra] if extra else [])) + "\n")
  return root


@pytest.mark.parametrize("name", ["sort_default", "bytetrack"])
def test_kitti_peer_writes_results_our_evaluator_scores(tmp_path, name):
  root = _kitti_root(tmp_path)
  out = tmp_path / "out"
  frames, _ = external.track_kitti_sequence_external(name, root, "0000", out, score_floor=0.5)
  assert frames == FRAMES
  res = ek.read_kitti_results(out / "0000.txt", FRAMES)
  assert set(res.type) == {"car", "pedestrian"}
  assert res.frame.min() >= 0 and res.frame.max() == FRAMES - 1  # frames counted from 0
  # One id per class (ids unique across classes), and the detection boxes reported as given.
  car, ped = res.type == "car", res.type == "pedestrian"
  assert len(np.unique(res.ids[car])) == 1 and len(np.unique(res.ids[ped])) == 1
  assert res.ids[car][0] != res.ids[ped][0]
  for t, b in zip(res.frame[car], res.box2d[car]):
    np.testing.assert_allclose(b, _car(t), atol=0.01)
  assert not np.any(res.box2d[:, 0] == 900)  # the 0.3-score detection is below the floor
  _, comb = ek.evaluate_kitti_2d(root, ["0000"], out)
  for cls in ("car", "pedestrian"):
    assert comb[cls]["FP"] == 0 and comb[cls]["IDsw"] == 0
    assert comb[cls]["MOTP"] == pytest.approx(100.0, abs=1e-3)
