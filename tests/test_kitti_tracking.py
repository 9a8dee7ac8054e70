"""KITTI through the tracker core: 2D on RRC detections, 3D on PointRCNN, the CLI contract."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mot_jax import kitti_runner as kr
from mot_jax.eval import kitti as ek


def _cli(*args):
  return subprocess.run([sys.executable, "-m", "mot_jax.cli", *map(str, args)],
                        capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_track_and_eval_kitti_2d_cli(data, tmp_path):
  root = data / "KITTI"
  out = tmp_path / "out"
  r = _cli("track", "--kitti-root", root, "--seqs", "0001,0006", "--out", out, "--config",
           "kalman")
  assert r.returncode == 0, r.stderr
  assert sorted(p.name for p in out.iterdir()) == ["0001.txt", "0006.txt"]
  res = ek.read_kitti_results(out / "0001.txt")
  assert set(res.type) <= {"car", "pedestrian"} and len(res.frame) > 100
  assert res.frame.min() >= 0  # KITTI frames count from 0
  r = _cli("eval", "--kitti-root", root, "--seqs", "0001,0006", "--results", out, "--json",
           tmp_path / "m.json")
  assert r.returncode == 0, r.stderr
  assert "Kitti2DBox" in r.stdout and "COMBINED" in r.stdout
  per_seq, combined = ek.evaluate_kitti_2d(root, ["0001", "0006"], out)
  assert combined["car"]["MOTA"] > 70  # a broken tracker (no association, id churn) is far below


@pytest.mark.slow
def test_kitti_2d_is_class_aware(data, tmp_path):
  """A Car track never takes a Pedestrian detection: every id keeps one type."""
  root = data / "KITTI"
  kr.track_command(root, "0001", tmp_path, "kalman", three_d=False, pin=False)
  res = ek.read_kitti_results(tmp_path / "0001.txt")
  for i in np.unique(res.ids):
    assert len(set(res.type[res.ids == i])) == 1, i


def test_kitti_cli_errors(data, tmp_path):
  root = data / "KITTI"
  r = _cli("track", "--kitti-root", tmp_path, "--seqs", "0001", "--out", tmp_path / "o")
  assert r.returncode == 2 and "expected a KITTI folder" in r.stderr
  assert "Traceback" not in r.stderr
  r = _cli("track", "--kitti-root", root, "--seqs", "0001", "--out", tmp_path / "o",
           "--config", "kalman3d")
  assert r.returncode == 2 and "expected a 2D config" in r.stderr
  r = _cli("eval", "--kitti-root", root, "--seqs", "0001", "--results", tmp_path)
  assert r.returncode == 2 and "no result file" in r.stderr


def test_kitti_sequences_and_configs_refused_up_front(data, tmp_path):
  """Nothing tracked, nothing written: an empty or unknown --seqs, and a config whose
  appearance cost would need frames that the KITTI runner does not read."""
  from mot_jax.errors import InputError
  root = data / "KITTI"
  out = tmp_path / "o"
  with pytest.raises(InputError, match=r"^--seqs: no sequence given"):
    kr.track_command(root, "", out, "kalman", three_d=False, pin=False)
  with pytest.raises(InputError, match=r"^--seqs: no KITTI sequence 'foo' in .*label_02 \(it "
                                       r"has 0000 \.\. 0020\)"):
    kr.track_command(root, "0001,foo", out, "kalman", three_d=False, pin=False)
  with pytest.raises(InputError, match=r"^--seqs: no KITTI sequence '0099'"):
    kr.eval_command(root, "0099", tmp_path, three_d=True)
  with pytest.raises(InputError, match=r"^--config kalman_appearance: its appearance cost reads "
                                       r"the frames' pixels"):
    kr.track_command(root, "0001", out, "kalman_appearance", three_d=False, pin=False)
  assert not out.exists()
