"""Issue 7: every failure is one clear message and nothing is silently lost.

One test (or a parametrised group) per numbered case of the issue, named after it. The
sequences are tiny and written into tmp folders; most cases fail before anything compiles.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib.util
import json
import multiprocessing as mp
import os
import pickle
import re
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mot_jax import cli, errors, runner, synthetic
from mot_jax.config import describe, load_config
from mot_jax.config_utils import ConfigError
from mot_jax.data import motchallenge as mc
from mot_jax.errors import DataFormatError, RunError

REPO = Path(__file__).resolve().parents[1]
SEQINFO = ("[Sequence]\nname={name}\nframeRate=10\nseqLength={n}\nimWidth=160\nimHeight=120\n"
           "imExt=.jpg\n")


def make_seq(root: Path, folder: str, name: str | None = None, det: str | None = None,
             n: int = 6, gt: bool = True) -> Path:
  """A hand-written sequence folder: one person walking right, detected in every frame."""
  seq = root / folder
  (seq / "det").mkdir(parents=True)
  (seq / "seqinfo.ini").write_text(SEQINFO.format(name=name or folder, n=n))
  if det is None:
    det = "".join(f"{f},-1,{10 + 3 * f},20,30,60,0.9\n" for f in range(1, n + 1))
  (seq / "det" / "det.txt").write_text(det)
  if gt:
    (seq / "gt").mkdir()
    (seq / "gt" / "gt.txt").write_text("".join(f"{f},1,{10 + 3 * f},20,30,60,1,1,1\n"
                                               for f in range(1, n + 1)))
  return seq


def synth(root: Path, name: str, seed: int = 1, frames: int = 12, images: bool = False) -> Path:
  cfg = synthetic.SceneConfig(seed=seed, num_frames=frames, width=160, height=120,
                              num_objects=3)
  return synthetic.generate_sequence(root, cfg, name=name, write_images=images)


def run_cli(capsys, *argv) -> tuple[int, str, str]:
  rc = cli.main([str(a) for a in argv])
  cap = capsys.readouterr()
  return rc, cap.out, cap.err


def error_line(err: str, cmd: str) -> str:
  """The stderr of a failed command: exactly one error line, no traceback."""
  assert "Traceback" not in err, err
  lines = [l for l in err.replace("\r", "\n").splitlines() if "error:" in l]
  assert len(lines) == 1, err
  assert lines[0].startswith(f"mot-jax {cmd}: error: "), err
  return lines[0]


# ----------------------------------------------------------------------------- case 1

def test_case1_error_types_pickle():
  e = errors.add_note(DataFormatError("a/det.txt", 3, "expected 7 columns, got 5"), "note")
  back = pickle.loads(pickle.dumps(e))
  assert type(back) is DataFormatError and str(back) == str(e) == "a/det.txt:3: expected 7 " \
      "columns, got 5"
  assert (back.path, back.line, back.expected) == ("a/det.txt", 3, "expected 7 columns, got 5")
  assert errors.message(back) == "a/det.txt:3: expected 7 columns, got 5; note"
  for other in (DataFormatError("x", None, "file not found"), RunError("worker died"),
                ConfigError("unknown config key 'a'")):
    assert str(pickle.loads(pickle.dumps(other))) == str(other)


@pytest.mark.slow
def test_case1_worker_process_reports_the_same_error(tmp_path):
  bad = make_seq(tmp_path, "bad", det="1,-1,1,1,5,5,0.9\n2,-1,1,1,5\n").joinpath("det/det.txt")
  with pytest.raises(DataFormatError) as here:
    mc.read_det(bad)
  with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
    with pytest.raises(DataFormatError) as there:
      pool.submit(mc.read_det, str(bad)).result()
  assert str(there.value) == str(here.value) and there.value.line == 2


@pytest.mark.slow
def test_case1_workers_give_the_one_process_message(tmp_path, capsys):
  good = make_seq(tmp_path, "good")
  bad = make_seq(tmp_path, "bad", det="1,-1,1,1,5,5,0.9\n2,-1,1,1,5\n")
  one = error_line(run_cli(capsys, "track", good, bad, "--out", tmp_path / "o1")[2], "track")
  rc, _, err = run_cli(capsys, "track", good, bad, "--out", tmp_path / "o2", "--workers", 2)
  assert rc == 2 and error_line(err, "track") == one
  assert "det.txt:2: expected 7 columns" in one


# ----------------------------------------------------------------------------- case 2

@pytest.mark.parametrize("overrides, key", [
    (("output=fused", "fused.det_noise=0"), "fused.det_noise"),
    (("tracker.max_age=-1",), "tracker.max_age"),
    (("iou.gate=-3",), "iou.gate"),
    (("tracker.det_score_threshold=1.5",), "tracker.det_score_threshold"),
    (("kalman.std_weight_position=0",), "kalman.std_weight_position")])
def test_case2_out_of_range_config_is_an_error(tmp_path, capsys, overrides, key):
  seq = make_seq(tmp_path, "s")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o",
                       *[a for o in overrides for a in ("--set", o)])
  line = error_line(err, "track")
  assert rc == 2 and f"{key} must be" in line and ", got " in line
  assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_case2_non_finite_tracker_output_is_not_written(tmp_path):
  from mot_jax.tracking.types import Results

  class NaNTracker:
    needs_images = False

    def run(self, frames, size, frame_rate=None):
      n = sum(1 for _ in frames)
      return Results(np.arange(1, n + 1), np.ones(n, np.int64), np.full((n, 4), np.nan),
                     np.ones(n), np.ones(n, np.int64))

  seq = make_seq(tmp_path, "s")
  with pytest.raises(RunError, match="non-finite boxes"):
    runner.track_sequence(NaNTracker(), seq, tmp_path / "o", warmup=False)
  assert not (tmp_path / "o" / "s.txt").exists()


# ----------------------------------------------------------------------------- case 3

def test_case3_out_is_a_file_or_under_a_file(tmp_path, capsys):
  seq = make_seq(tmp_path, "s")
  f = tmp_path / "afile"
  f.write_text("x")
  for out, want in ((f, "expected an output folder, got a file"),
                    (f / "sub", "is a file, not a folder")):
    rc, _, err = run_cli(capsys, "track", seq, "--out", out)
    assert rc == 2 and want in error_line(err, "track")
  assert f.read_text() == "x"


@pytest.mark.slow
def test_case3_read_only_output_folder_fails_before_tracking(tmp_path, capsys, monkeypatch):
  seq = make_seq(tmp_path, "s")
  out = tmp_path / "ro"
  out.mkdir()
  real_access = os.access
  # As root chmod does not stop writes: deny them the way a read-only file system does.
  monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == out and
                      mode & os.W_OK else real_access(p, mode, **kw))
  tracked = []
  monkeypatch.setattr(runner, "track_sequence", lambda *a, **k: tracked.append(a))
  rc, _, err = run_cli(capsys, "track", seq, "--out", out)
  assert rc == 2 and "not writable" in error_line(err, "track") and tracked == []


def test_case3_eval_json_unwritable(tmp_path, capsys, monkeypatch):
  seq = make_seq(tmp_path, "s")
  res = tmp_path / "res"
  res.mkdir()
  (res / "s.txt").write_text("1,1,13,20,30,60,1,-1,-1,-1\n")
  rc, out, err = run_cli(capsys, "eval", "--gt", seq, "--results", res, "--json", res)
  assert rc == 2 and "expected a file name, got a folder" in error_line(err, "eval")
  assert out == ""  # checked before the evaluation, not after it
  real_access = os.access
  monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == tmp_path / "ro"
                      and mode & os.W_OK else real_access(p, mode, **kw))
  (tmp_path / "ro").mkdir()
  rc, out, err = run_cli(capsys, "eval", "--gt", seq, "--results", res, "--json",
                         tmp_path / "ro" / "m.json")
  assert rc == 2 and "not writable" in error_line(err, "eval") and out == ""


# ----------------------------------------------------------------------------- case 4

def test_case4_same_sequence_twice_is_an_error(tmp_path, capsys):
  a = make_seq(tmp_path, "a")
  b = make_seq(tmp_path, "b", name="a")  # another folder, the same seqinfo name
  rc, _, err = run_cli(capsys, "track", a, a, "--out", tmp_path / "o")
  assert rc == 2 and "given twice" in error_line(err, "track")
  rc, _, err = run_cli(capsys, "track", a, b, "--out", tmp_path / "o")
  line = error_line(err, "track")
  assert rc == 2 and str(a) in line and str(b) in line and "overwrite" in line
  rc, _, err = run_cli(capsys, "eval", "--gt", a, b, "--results", tmp_path)
  assert rc == 2 and str(b) in error_line(err, "eval")
  assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- case 5

def test_case5_eval_missing_result_file(tmp_path, capsys):
  a, b = make_seq(tmp_path, "a"), make_seq(tmp_path, "b")
  res = tmp_path / "res"
  res.mkdir()
  (res / "a.txt").write_text("1,1,13,20,30,60,1,-1,-1,-1\n")
  rc, out, err = run_cli(capsys, "eval", "--gt", a, b, "--results", res)
  line = error_line(err, "eval")
  assert rc == 2 and str(res / "b.txt") in line and "--allow-missing" in line and out == ""
  rc, out, err = run_cli(capsys, "eval", "--gt", a, b, "--results", res, "--allow-missing")
  assert rc == 0 and "COMBINED" in out
  assert err.strip() == (f"mot-jax eval: warning: no result file {res / 'b.txt'} for "
                         "sequence b: evaluating it as an empty hypothesis")  # no source line


# ----------------------------------------------------------------------------- case 6

@pytest.mark.slow
def test_case6_failed_rerun_leaves_the_earlier_results_alone(tmp_path, capsys, monkeypatch):
  a, b = make_seq(tmp_path, "a"), make_seq(tmp_path, "b")
  out = tmp_path / "o"
  assert run_cli(capsys, "track", a, b, "--out", out, "--no-progress")[0] == 0
  before = {p.name: p.read_bytes() for p in out.iterdir()}
  assert sorted(before) == ["a.txt", "b.txt"]
  real = runner.track_sequence

  def fail_on_b(tracker, seq_dir, out_dir, *args, **kw):
    if Path(seq_dir).name == "b":
      raise DataFormatError(Path(seq_dir) / "det" / "det.txt", 4, "expected something")
    return real(tracker, seq_dir, out_dir, *args, **kw)

  monkeypatch.setattr(runner, "track_sequence", fail_on_b)
  rc, _, err = run_cli(capsys, "track", a, b, "--out", out, "--set", "tracker.n_init=1",
                       "--no-progress")
  line = error_line(err, "track")
  assert rc == 2 and "det.txt:4: expected something" in line
  assert f"no results of this run were written to {out}" in line and "a.txt, b.txt" in line
  assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # a.txt not replaced
  assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "o"]  # no partial folder


def test_case6_bad_det_creates_no_output_folder(tmp_path, capsys):
  seq = make_seq(tmp_path, "s", det="1,-1,1,1,5,5,0.9\nx,-1,1,1,5,5,0.9\n")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "new" / "o")
  assert rc == 2 and "det.txt:2: expected numeric fields" in error_line(err, "track")
  assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_case6_failure_mid_run_removes_a_new_output_folder(tmp_path, monkeypatch):
  seq = make_seq(tmp_path, "s")
  monkeypatch.setattr(runner, "track_sequence", lambda *a, **k: (_ for _ in ()).throw(
      RunError("boom")))
  with pytest.raises(RunError) as e:
    runner.track_many([seq], tmp_path / "o", progress=False)
  assert "was not created" in errors.message(e.value) and not (tmp_path / "o").exists()
  assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


# ----------------------------------------------------------------------------- case 7

def _script(name: str):
  spec = importlib.util.spec_from_file_location(f"_exp_{name}", REPO / "experiments" /
                                                f"{name}.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


@pytest.mark.slow
def test_case7_training_errors_are_one_line(tmp_path, capsys):
  train_2d = _script("train_2d")
  rc = train_2d.main(["--workdir", str(tmp_path / "w"), "--set", "num_stepz=20"])
  err = capsys.readouterr().err
  assert rc == 2 and "Traceback" not in err
  assert re.fullmatch(r"train_2d\.py: error: unknown config key 'num_stepz'; did you mean "
                      r"'num_steps'\?.*\n", err)
  # A workdir holding a run of another config: refused before any data is loaded.
  from mot_jax import config_utils
  work = tmp_path / "w2"
  (work / "checkpoints" / "20").mkdir(parents=True)
  cfg = config_utils.load_config_file(train_2d.DEFAULT_CONFIG)
  (work / "config.json").write_text(json.dumps(config_utils.to_dict(cfg)))
  rc = train_2d.main(["--workdir", str(work), "--set", "seed=5", "--data-root",
                      str(tmp_path / "no-data")])
  err = capsys.readouterr().err
  assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
  assert err.startswith(f"train_2d.py: error: {work} holds a run with a different config "
                        "(seed 0 -> 5)")
  rc = train_2d.main(["--workdir", str(work), "--set", "seed=5", "--debug"])
  assert rc == 2 and "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize("script", ["train_2d", "train_bev", "train_siamese"])
@pytest.mark.parametrize("argv, first_line", [
    (["--set", "num_steps=0"], "error: num_steps must be an int >= 1, got 0"),
    (["--data-root", "/no/such/root"], "error: data root /no/such/root does not exist"),
])
def test_case7_every_trainer_refuses_before_reading_data(tmp_path, capsys, script, argv,
                                                         first_line):
  """Each trainer: one line, exit 2, nothing written (the workdir is not created)."""
  work = tmp_path / "w"
  rc = _script(script).main(["--workdir", str(work)] + argv)
  err = capsys.readouterr().err
  assert rc == 2 and "Traceback" not in err and err.count("\n") == 1, err
  assert err.startswith(f"{script}.py: {first_line}"), err
  assert not work.exists()


# ----------------------------------------------------------------------------- case 8

def test_case8_bool_words_in_set():
  flag = "tracker.delete_tentative_on_miss"
  assert load_config("kalman", [f"{flag}=false"]).tracker.delete_tentative_on_miss is False
  assert load_config("kalman", [f"{flag}=True"]).tracker.delete_tentative_on_miss is True
  with pytest.raises(ConfigError, match=f"{flag}: expected a bool"):
    load_config("kalman", [f"{flag}=maybe"])


def test_case8_config_files_of_the_wrong_shape(tmp_path, capsys):
  seq = make_seq(tmp_path, "s")
  j = tmp_path / "list.json"
  j.write_text("[1, 2]")
  p = tmp_path / "dict.py"
  p.write_text("def get_config():\n  return {'tracker': {'max_age': 5}}\n")
  for cfg, want in ((j, f"{j}: expected a JSON object"), (p, "get_config() must return a")):
    rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--config", cfg)
    assert rc == 2 and want in error_line(err, "track")


def test_case8_fractional_frame_number(tmp_path):
  seq = make_seq(tmp_path, "s", det="1.5,-1,1,1,5,5,0.9\n")
  with pytest.raises(DataFormatError) as e:
    mc.read_det(seq / "det" / "det.txt")
  assert str(e.value).endswith("det.txt:1: expected an integer frame number, got 1.5")


def test_case8_no_doubled_key_prefix():
  with pytest.raises(ConfigError) as e:
    load_config("kalman", ["tracker.capacity=0"])
  assert str(e.value) == "tracker.capacity must be >= 1, got 0"


def test_case8_seqinfo_without_section_header(tmp_path, capsys):
  seq = make_seq(tmp_path, "s")
  (seq / "seqinfo.ini").write_text("name=s\nseqLength=6\n")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o")
  line = error_line(err, "track")
  assert rc == 2 and line.endswith("seqinfo.ini:1: expected the section header [Sequence] "
                                   "before the first key")


def test_case8_det_txt_that_is_a_folder(tmp_path):
  seq = make_seq(tmp_path, "s")
  (seq / "det" / "det.txt").unlink()
  (seq / "det" / "det.txt").mkdir()
  with pytest.raises(DataFormatError, match="det.txt: expected a file, got a folder"):
    mc.load_sequence(seq)


def test_case8_space_separated_det_gets_a_hint(tmp_path):
  seq = make_seq(tmp_path, "s", det="1 -1 1 1 5 5 0.9\n")
  with pytest.raises(DataFormatError, match=r"got 1 \(the fields look separated by spaces"):
    mc.read_det(seq / "det" / "det.txt")


def test_case8_parent_of_sequences_gets_a_hint(tmp_path, capsys):
  make_seq(tmp_path / "train", "a")
  make_seq(tmp_path / "train", "b")
  rc, _, err = run_cli(capsys, "track", tmp_path / "train", "--out", tmp_path / "o")
  line = error_line(err, "track")
  assert rc == 2 and "holds 2 sequence folders (a, b)" in line
  assert f"pass them, e.g. {tmp_path / 'train' / '*'}" in line


def test_case8_eval_duplicate_id_names_the_file(tmp_path, capsys):
  seq = make_seq(tmp_path, "s")
  res = tmp_path / "res"
  res.mkdir()
  (res / "s.txt").write_text("1,1,13,20,30,60,1,-1,-1,-1\n2,4,1,1,5,5,1,-1,-1,-1\n"
                             "2,4,9,9,5,5,1,-1,-1,-1\n")
  rc, _, err = run_cli(capsys, "eval", "--gt", seq, "--results", res)
  assert rc == 2 and error_line(err, "eval").endswith(
      f"{res / 's.txt'}:3: expected each track id once per frame, got id 4 in frame 2 again "
      "(first on line 2)")


@pytest.mark.parametrize("n", ["0", "-3"])
def test_case8_workers_below_one(tmp_path, capsys, n):
  seq = make_seq(tmp_path, "s")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--workers", n)
  assert rc == 2 and f"must be an integer >= 1, got {n}" in error_line(err, "track")


def test_case8_progress_label_names_the_motion_model():
  assert describe(load_config("kalman", ["motion=lstm"])) == "kalman, motion=lstm"
  assert describe(load_config("lstm")) == "lstm" and describe(load_config("kalman")) == "kalman"


@pytest.mark.slow
def test_case8_lstm_weights_checked(tmp_path):
  with pytest.raises(ConfigError, match="lstm.weights is read by the motion part 'lstm', which "
                     "config 'kalman' does not use"):
    load_config("kalman", [f"lstm.weights={tmp_path / 'w'}"])
  with pytest.raises(ConfigError, match=r"lstm.weights=.*: expected the weights files"):
    load_config("lstm", [f"lstm.weights={tmp_path / 'w'}"])
  # The order of the overrides does not matter.
  with pytest.raises(ConfigError, match="expected the weights files"):
    load_config("kalman", [f"lstm.weights={tmp_path / 'w'}", "motion=lstm"])


@pytest.mark.parametrize("umask", [0o022, 0o002])
@pytest.mark.slow
def test_case8_files_get_the_umask_mode(tmp_path, umask):
  old = os.umask(umask)
  try:
    mc.write_results(tmp_path / "r.txt", [1], [1], [[1, 2, 3, 4]])
    seq = make_seq(tmp_path, "s")
    res = tmp_path / "res"
    mc.write_results(res / "s.txt", [1], [1], [[13, 20, 30, 60]])
    runner.eval_command([seq], res, tmp_path / "m.json", print_table=False)
  finally:
    os.umask(old)
  for p in (tmp_path / "r.txt", tmp_path / "m.json"):
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask, p


@pytest.mark.slow
def test_case8_empty_det_warns(tmp_path, capsys):
  seq = make_seq(tmp_path, "s", det="")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--no-progress")
  assert rc == 0 and (tmp_path / "o" / "s.txt").read_text() == ""
  assert f"mot-jax track: warning: {seq / 'det' / 'det.txt'}: no detections; s.txt will be " \
      "empty" in err


def _write_video(path: Path, n: int) -> None:
  w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 32))
  for k in range(n):
    w.write(np.full((32, 32, 3), 20 * (k + 1), np.uint8))  # frame k+1 has intensity 20(k+1)
  w.release()


@pytest.mark.slow
def test_case8_video_length_and_seek_are_checked(tmp_path, monkeypatch):
  seq = make_seq(tmp_path, "s", n=8)
  _write_video(seq / "s.avi", 5)
  info = mc.read_seqinfo(seq)
  with pytest.raises(DataFormatError, match=r"s\.avi: expected 8 frames \(seqLength in "
                     r"seqinfo.ini\), the video has 5"):
    mc.FrameSource(seq, info).read(1)
  _write_video(seq / "s.avi", 8)
  src = mc.FrameSource(seq, info)
  assert abs(src.read(6).mean() - 120) < 8  # a seek that lands where it should
  src.close()

  real = cv2.VideoCapture

  class NoSeek:  # a backend whose seek silently does nothing
    def __init__(self, *a):
      self.cap = real(*a)

    def set(self, prop, value):
      return prop != cv2.CAP_PROP_POS_FRAMES and self.cap.set(prop, value)

    def __getattr__(self, name):
      return getattr(self.cap, name)

  monkeypatch.setattr(cv2, "VideoCapture", NoSeek)
  src = mc.FrameSource(seq, info)
  assert abs(src.read(6).mean() - 120) < 8  # found by decoding from the start instead
  assert abs(src.read(7).mean() - 140) < 8
  src.close()


@pytest.mark.slow
def test_case8_error_line_not_glued_to_the_progress_bar(tmp_path, capsys, monkeypatch):
  a, b = make_seq(tmp_path, "a"), make_seq(tmp_path, "b")

  def half_then_fail(tracker, seq_dir, out_dir, *args, progress=None, **kw):
    progress(3)
    raise DataFormatError(seq_dir, None, "expected the test to fail here")

  monkeypatch.setattr(runner, "track_sequence", half_then_fail)
  rc, _, err = run_cli(capsys, "track", a, b, "--out", tmp_path / "o")
  assert rc == 2 and "a [kalman]" in err  # a bar was drawn, by frames
  last = err.rstrip("\n").split("\n")[-1]
  assert last.startswith("mot-jax track: error: ") and "\r" not in last


# ----------------------------------------------------------------------------- case 9

def test_case9_version_and_config_show(capsys):
  from mot_jax import __version__
  from mot_jax.config import active_keys
  with pytest.raises(SystemExit) as e:
    cli.main(["--version"])
  assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mot-jax {__version__}"
  rc, out, _ = run_cli(capsys, "config", "show", "lstm", "--set", "tracker.max_age=7")
  cfg = load_config("lstm")
  keys = [l.split("=")[0] for l in out.splitlines() if not l.startswith("#")]
  assert rc == 0 and keys == list(active_keys(cfg))
  assert "tracker.max_age=7" in out.splitlines() and "motion='lstm'" in out.splitlines()


# case 9 (the ablation cache keyed by the whole config): the sweep cache's key,
# tests/test_sweep.py::test_cache_key_changes_exactly_when_it_should


@pytest.mark.slow
def test_debug_shows_the_traceback(tmp_path, capsys):
  seq = make_seq(tmp_path, "s", det="1,-1,1,1,5\n")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--debug")
  assert rc == 2 and "Traceback" in err
  assert err.rstrip("\n").split("\n")[-1].startswith("mot-jax track: error: ")


# ------------------------------------------------------------ legal but almost certainly wrong

def test_warns_when_det_stops_long_before_seq_length(tmp_path, capsys):
  det = "".join(f"{f},-1,{10 + 3 * f},20,30,60,0.9\n" for f in range(1, 7))
  seq = make_seq(tmp_path, "s", det=det, n=60, gt=False)
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--no-progress")
  assert rc == 0
  assert (f"mot-jax track: warning: {seq}: seqinfo.ini says seqLength=60, but det.txt's last "
          f"detection is in frame 6") in err


def test_warns_when_no_track_comes_out_of_many_detections(tmp_path, capsys):
  seq = make_seq(tmp_path, "s", n=12, gt=False)
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--no-progress", "--set",
                       "tracker.n_init=20")
  assert rc == 0 and (tmp_path / "o" / "s.txt").read_text() == ""
  assert ("mot-jax track: warning: s: no track was output from 12 detections above "
          "tracker.det_score_threshold") in err


def test_eval_warns_when_the_boxes_lie_outside_the_image(tmp_path, capsys):
  seq = make_seq(tmp_path, "s", n=12)
  out = tmp_path / "o"
  out.mkdir()
  (out / "s.txt").write_text("".join(f"{f},1,{900 + f},700,30,60,1,-1,-1,-1\n"
                                     for f in range(1, 13)))
  rc, _, err = run_cli(capsys, "eval", "--gt", seq, "--results", out)
  assert rc == 0
  assert (f"mot-jax eval: warning: {out / 's.txt'}: 100% of its boxes lie outside the 160x120 "
          f"image of s (results of another sequence?)") in err


def test_render_warns_when_the_tracks_outrun_the_frames(tmp_path, capsys):
  seq = synth(tmp_path, "s", frames=12, images=True)
  for f in range(4, 13):
    (seq / "img1" / f"{f:06d}.jpg").unlink()
  out = tmp_path / "o"
  out.mkdir()
  (out / "s.txt").write_text("".join(f"{f},1,10,20,30,60,1,-1,-1,-1\n" for f in range(1, 13)))
  rc, _, err = run_cli(capsys, "render", seq, "--results", out, "--out", tmp_path / "r.jpg")
  assert rc == 0
  assert (f"mot-jax render: warning: {seq}: only 3 of the 12 frames asked for exist (the last "
          f"is 3); the tracks go on to frame 12") in err


def test_a_weights_file_that_does_not_decode_is_one_line(tmp_path, capsys):
  """msgpack's decode errors are ValueErrors from a library: named as the file's fault."""
  (tmp_path / "w.msgpack").write_bytes(b"garbage\n")
  (tmp_path / "w.json").write_text((REPO / "mot_jax" / "weights" / "lstm_2d.json").read_text())
  seq = make_seq(tmp_path, "s")
  rc, _, err = run_cli(capsys, "track", seq, "--out", tmp_path / "o", "--config", "lstm",
                       "--set", f"lstm.weights={tmp_path / 'w'}")
  assert rc == 2
  assert error_line(err, "track").startswith(
      f"mot-jax track: error: {tmp_path / 'w.msgpack'}: not a weights file of this model")
  assert not (tmp_path / "o").exists()
