"""Data layer: real files parse; every malformed input names its file and line."""

from __future__ import annotations

import re

import numpy as np
import pytest

from mot_jax.data import kitti
from mot_jax.data import motchallenge as mc
from mot_jax.errors import DataFormatError

GT17 = "1,1,912,484,97,109,0,7,1\n2,1,912,484,97,109,1,1,0.5\n"
GT15 = "1,1,399,182,121,229,1,-1,-1,-1\n2,1,400,182,121,229,0,-1,-1,-1\n"
DET = "2,-1,10,20,30,40,0.9\n1,-1,11,21,31,41,0.8\n"


def write(tmp_path, name, text):
  p = tmp_path / name
  p.write_text(text)
  return p


def expect_error(fn, path, line, pattern):
  with pytest.raises(DataFormatError) as exc:
    fn()
  msg = str(exc.value)
  where = f"{path}:{line}" if line is not None else str(path)
  assert msg.startswith(where + ":"), msg
  assert exc.value.line == line
  assert re.search(pattern, msg), msg


def test_gt_forms(tmp_path):
  g17 = mc.read_gt(write(tmp_path, "a.txt", GT17), 10)
  assert g17.cls.tolist() == [7, 1] and g17.vis.tolist() == [1.0, 0.5]
  assert g17.conf.tolist() == [0.0, 1.0]
  g15 = mc.read_gt(write(tmp_path, "b.txt", GT15), 10)
  assert g15.cls.tolist() == [1, 1] and g15.conf.tolist() == [1.0, 0.0]
  np.testing.assert_array_equal(g15.boxes[0], [399, 182, 121, 229])


def test_det_any_order_and_sorted(tmp_path):
  d = mc.read_det(write(tmp_path, "det.txt", DET), 5)
  assert d.frame.tolist() == [1, 2]
  assert d.scores.tolist() == [0.8, 0.9]
  d10 = mc.read_det(write(tmp_path, "det10.txt", "1,-1,1,2,3,4,0.5,-1,-1,-1\n"))
  assert d10.boxes.tolist() == [[1, 2, 3, 4]]
  per = d.split_by_frame(3)
  assert [len(b) for b, _ in per] == [1, 1, 0]


@pytest.mark.parametrize("text,sep", [
    ("1,2,3.5\n\n 4 , 5,6e-3\n   \n7,8,-9\n", ","),  # blank lines, spaces in fields
    ("1,2,3,\n4,5,6,\n", ","),  # a trailing separator (line by line only)
    ("1 2  3.25\n\n4\t5 6\n", None),
    ("0.1,0.2,0.30000000000000004\n", ","),
])
def test_numeric_table_fast_path_reads_as_line_by_line(tmp_path, text, sep):
  """read_numeric_table's NumPy parser and its line-by-line reader give the same values and
  line numbers (what the fast path rejects, the other reads)."""
  from mot_jax.data import table
  p = write(tmp_path, "t.txt", text)
  got = table.read_numeric_table(p, (3,), sep=sep)
  lines = table.read_lines(p)
  rows = [[float(f) for f in table.split_fields(line, sep)] for _, line in lines]
  np.testing.assert_array_equal(got[0], np.asarray(rows))
  assert got[1].tolist() == [n for n, _ in lines] and got[1].dtype == np.int64
  fast = table._parse_fast(lines, sep, (3,))
  assert (fast is None) == text.startswith("1,2,3,")


def test_boxes_partly_outside_image_are_legal(tmp_path):
  d = mc.read_det(write(tmp_path, "det.txt", "1,-1,-50,-20,100,80,0.9\n"), 5)
  assert d.boxes[0, 0] == -50


@pytest.mark.parametrize("text,line,pattern", [
    ("1,1,2,3,4,5,1,1,1\n1,1,2,3,4\n", 2, r"expected 9 columns like the first row.*got 5"),
    ("1,1,2,3\n", 1, r"expected 9 or 10 columns.*got 4"),
    ("1,1,2,3,4,5,1,1,1\n2,1,x,3,4,5,1,1,1\n", 2, r"expected numeric fields.*'x'"),
    ("1,1,2,3,4,5,1,1,nan\n", 1, r"expected finite numbers"),
    ("1,1,2,3,inf,5,1,1,1\n", 1, r"expected finite numbers"),
    ("1,1,2,3,0,5,1,1,1\n", 1, r"expected a positive box width, got 0"),
    ("1,1,2,3,4,-5,1,1,1\n", 1, r"expected a positive box height, got -5"),
    ("1,1,2,3,4,5,1,1,1\n11,1,2,3,4,5,1,1,1\n", 2, r"frame number in \[1, 10\], got 11"),
    ("0,1,2,3,4,5,1,1,1\n", 1, r"frame number in \[1, 10\], got 0"),
    ("1.5,1,2,3,4,5,1,1,1\n", 1, r"expected an integer frame number"),
    ("1,1,2,3,4,5,1,1,1.5\n", 1, r"visibility in \[0, 1\]"),
])
def test_gt_malformed(tmp_path, text, line, pattern):
  p = write(tmp_path, "gt.txt", text)
  expect_error(lambda: mc.read_gt(p, 10), p, line, pattern)


@pytest.mark.parametrize("text,line,pattern", [
    ("1,-1,1,2,3,4\n", 1, r"expected 7 or 10 columns"),
    ("1,-1,1,2,3,4,0.5\n1,-1,1,2,3,4,abc\n", 2, r"numeric.*'abc'"),
    ("1,-1,1,2,3,0,0.5\n", 1, r"positive box height"),
    ("99,-1,1,2,3,4,0.5\n", 1, r"frame number in \[1, 10\]"),
    ("1,-1,1,2,-3,4,0.5\n", 1, r"positive box width"),
])
def test_det_malformed(tmp_path, text, line, pattern):
  p = write(tmp_path, "det.txt", text)
  expect_error(lambda: mc.read_det(p, 10), p, line, pattern)


def test_results_malformed(tmp_path):
  p = write(tmp_path, "r.txt", "1,1,1,2,3,4,1,-1,-1,-1\n1,2.5,1,2,3,4,1,-1,-1,-1\n")
  expect_error(lambda: mc.read_results(p), p, 2, r"integer track id")


def test_missing_files(tmp_path):
  p = tmp_path / "nope.txt"
  expect_error(lambda: mc.read_gt(p), p, None, "file not found")
  expect_error(lambda: mc.read_seqinfo(tmp_path), tmp_path / "seqinfo.ini", None,
               "file not found")
  expect_error(lambda: mc.load_sequence(tmp_path / "missing"), tmp_path / "missing", None,
               "sequence folder")


def test_seqinfo_errors(tmp_path):
  p = write(tmp_path, "seqinfo.ini", "[Sequence]\nname=x\nframeRate=30\nseqLength=abc\n"
            "imWidth=10\nimHeight=10\n")
  expect_error(lambda: mc.read_seqinfo(p), p, 4, r"expected int seqLength, got 'abc'")
  p = write(tmp_path, "seqinfo.ini", "[Sequence]\nname=x\nframeRate=30\nseqLength=5\n"
            "imWidth=0\nimHeight=10\n")
  expect_error(lambda: mc.read_seqinfo(p), p, 5, r"positive imWidth")
  p = write(tmp_path, "seqinfo.ini", "[Sequence]\nname=x\nframeRate=30\n")
  expect_error(lambda: mc.read_seqinfo(p), p, 1, r"expected key 'seqLength'")


def test_results_round_trip_atomic(tmp_path):
  path = tmp_path / "out" / "seq.txt"
  mc.write_results(path, [2, 1], [5, 3], [[1, 2, 3, 4], [5.5, 6, 7, 8]], [0.5, 1.0])
  r = mc.read_results(path)
  assert r.frame.tolist() == [1, 2] and r.ids.tolist() == [3, 5]
  np.testing.assert_allclose(r.boxes[0], [5.5, 6, 7, 8])
  assert [p.name for p in path.parent.iterdir()] == ["seq.txt"]  # no temporary left


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
  path = tmp_path / "seq.txt"
  path.write_text("old\n")

  class Boom:
    def __iter__(self):
      raise RuntimeError("boom")

  with pytest.raises(Exception):
    mc.write_results(path, [1], [1], Boom())
  assert path.read_text() == "old\n"
  assert [p.name for p in tmp_path.iterdir()] == ["seq.txt"]


@pytest.mark.slow
def test_real_motchallenge(data):
  for seq_dir in sorted((data / "MOT17" / "train").glob("MOT17-*")):
    s = mc.load_sequence(seq_dir, need_gt=True)
    assert s.det.frame.max() <= s.info.seq_length
    assert set(np.unique(s.gt.cls)) <= set(range(1, 13))
  s = mc.load_sequence(data / "MOT15" / "train" / "ETH-Bahnhof", need_gt=True)
  assert (s.gt.conf == 0).any() and (s.gt.cls == 1).all()


def test_frames_from_images_and_video(data):
  s = mc.load_sequence(data / "MOT17" / "train" / "MOT17-05-FRCNN")
  f = s.frames()
  assert f.video is None and f.has_frame(1) and not f.has_frame(s.info.seq_length)
  assert f.read(1).shape == (s.info.im_height, s.info.im_width, 3)
  s = mc.load_sequence(data / "MOT15" / "train" / "TUD-Campus")
  f = s.frames()
  assert f.video is not None and f.video.suffix == ".mp4"
  last = f.read(71)
  assert last.shape == (480, 640, 3)
  again = f.read(3)  # going back reopens the video
  assert again.shape == last.shape
  with pytest.raises(DataFormatError, match="frame 72"):
    f.read(72)
  f.close()


def test_kitti_readers(data):
  root = data / "KITTI"
  lab = kitti.read_labels(root / "tracking" / "training" / "label_02" / "0001.txt")
  assert lab.frame.min() == 0 and "DontCare" in set(lab.type)
  assert lab.box2d.shape[1] == 4 and lab.dims.shape[1] == 3
  cal = kitti.read_calib(root / "tracking" / "training" / "calib" / "0001.txt")
  assert cal.P.shape == (4, 3, 4) and abs(cal.P[2, 0, 0] - 721.5377) < 1e-3
  assert kitti.read_seqmap(root / "tracking" / "splits" / "val.seqmap")[0] == "0001"
  det = kitti.read_pointrcnn(root / "detections" / "pointrcnn" / "training" / "Car" / "0001.txt")
  assert set(det.type) == {"Car"} and (np.diff(det.frame) >= 0).all()
  rrc = kitti.read_rrc(root / "detections" / "rrc" / "training" / "Car" / "0001.txt")
  assert (rrc.box2d[:, 2] > rrc.box2d[:, 0]).all()


LABEL = "0 1 Car 0 0 -1.5 100 120 200 180 1.5 1.6 3.9 1.0 1.5 20.0 -1.57\n"


@pytest.mark.parametrize("text,line,pattern", [
    (LABEL + "0 2 Car 0 0\n", 2, r"expected 17 columns"),
    (LABEL.replace("Car", "Plane"), 1, r"KITTI type"),
    (LABEL.replace("200", "90"), 1, r"positive box width"),
    (LABEL.replace("1.57", "nan"), 1, r"finite"),
    (LABEL.replace("-1.5 ", "x "), 1, r"numeric"),
])
def test_kitti_labels_malformed(tmp_path, text, line, pattern):
  p = write(tmp_path, "0000.txt", text)
  expect_error(lambda: kitti.read_labels(p), p, line, pattern)


def test_kitti_detections_malformed(tmp_path):
  p = write(tmp_path, "c.txt", "0,2,1,2,3,4,5,1,1,1,0,0,0,0,0\n0,7,1,2,3,4,5,1,1,1,0,0,0,0,0\n")
  expect_error(lambda: kitti.read_pointrcnn(p), p, 2, r"type 1 \(Ped\)")
  p = write(tmp_path, "r.txt", "0,1,2,3,4,0.5\n5,10,2,3,4,0.5\n")
  expect_error(lambda: kitti.read_rrc(p, 4), p, 2, r"frame number in \[0, 3\]")
  p = write(tmp_path, "calib.txt", "P0: 1 2 3\n")
  expect_error(lambda: kitti.read_calib(p), p, 1, r"12 finite numbers after P0")
