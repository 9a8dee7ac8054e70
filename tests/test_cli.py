"""The command-line contract: track, eval, configs and overrides, workers, demo."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mot_jax import cli
from mot_jax.config import load_config


def test_track_then_eval(synthetic_seq, tmp_path, capsys):
  out = tmp_path / "res"
  assert cli.main(["track", str(synthetic_seq), "--out", str(out)]) == 0
  printed = capsys.readouterr().out
  assert "tracker-only speed:" in printed and "frames/s" in printed
  assert (out / "synthetic-03.txt").stat().st_size > 0
  js = tmp_path / "m.json"
  assert cli.main(["eval", "--gt", str(synthetic_seq), "--results", str(out), "--json",
                   str(js)]) == 0
  table = capsys.readouterr().out
  header = table.splitlines()[2]
  for col in ("MOTA", "MOTP", "IDF1", "HOTA", "MT", "ML", "IDsw", "FP", "FN", "Frag"):
    assert col in header
  data = json.loads(js.read_text())
  assert data["combined"]["MOTA"] == data["sequences"]["synthetic-03"]["MOTA"]
  assert "TrackEval" in data["evaluator"]


@pytest.mark.slow
def test_set_overrides_and_unknown_key(synthetic_seq, tmp_path, capsys):
  cfg = load_config("kalman", ["tracker.max_age=50", "iou.gate=0.6"])
  assert cfg.tracker.max_age == 50 and cfg.settings("iou").gate == 0.6
  rc = cli.main(["track", str(synthetic_seq), "--out", str(tmp_path), "--set",
                 "tracker.max_agee=3"])
  err = capsys.readouterr().err
  assert rc == 2 and "tracker.max_agee" in err


def test_config_files(tmp_path):
  p = tmp_path / "mine.json"
  p.write_text(json.dumps({"tracker": {"n_init": 1},
                          "stages": {"cascade": {"matcher": "hungarian"}}}))
  cfg = load_config(str(p))
  assert cfg.tracker.n_init == 1 and cfg.stages[0].matcher == "hungarian"
  q = tmp_path / "mine.py"
  q.write_text("from mot_jax.config import Config\nimport dataclasses\n"
               "def get_config():\n  c = Config()\n"
               "  return dataclasses.replace(c, name='mine')\n")
  assert load_config(str(q), ["tracker.max_age=5"]).name == "mine"
  with pytest.raises(ValueError, match="expected one of"):
    load_config("no-such-config")


def test_bad_sequence_folder_is_a_clear_error(tmp_path, capsys):
  seq = tmp_path / "seq"
  (seq / "det").mkdir(parents=True)
  (seq / "seqinfo.ini").write_text("[Sequence]\nname=seq\nframeRate=10\nseqLength=3\n"
                                   "imWidth=100\nimHeight=100\n")
  (seq / "det" / "det.txt").write_text("1,-1,1,1,5,5,0.9\n2,-1,1,1,5\n")
  rc = cli.main(["track", str(seq), "--out", str(tmp_path / "o")])
  err = capsys.readouterr().err
  assert rc == 2 and "det.txt:2:" in err and "7 columns" in err


@pytest.mark.slow
def test_workers_give_identical_results(synthetic_seq, tmp_path):
  seq2 = tmp_path / "synthetic-04"
  shutil.copytree(synthetic_seq, seq2)
  (seq2 / "seqinfo.ini").write_text((seq2 / "seqinfo.ini").read_text().replace(
      "synthetic-03", "synthetic-04"))
  a, b = tmp_path / "a", tmp_path / "b"
  assert cli.main(["track", str(synthetic_seq), str(seq2), "--out", str(a)]) == 0
  assert cli.main(["track", str(synthetic_seq), str(seq2), "--out", str(b), "--workers",
                   "2"]) == 0
  for name in ("synthetic-03.txt", "synthetic-04.txt"):
    assert (a / name).read_text() == (b / name).read_text()


@pytest.mark.slow
def test_console_script_and_demo(tmp_path):
  exe = shutil.which("mot-jax") or str((__import__("pathlib").Path(sys.executable).parent
                                        / "mot-jax"))
  r = subprocess.run([exe, "demo", "--out", str(tmp_path / "demo")], capture_output=True,
                     text=True, timeout=300)
  assert r.returncode == 0, r.stderr
  assert "COMBINED" in r.stdout
  assert (tmp_path / "demo" / "tracks.jpg").stat().st_size > 10_000
  assert (tmp_path / "demo" / "tracks.mp4").stat().st_size > 10_000
  assert (tmp_path / "demo" / "metrics.json").is_file()


def test_pinning_is_scoped_and_covers_every_thread(tmp_path, monkeypatch):
  import os
  import threading
  import jax.numpy as jnp
  from mot_jax import cpu_affinity
  # core claims of our own: runs on the other test worker hold theirs in the shared folder
  monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
  if not hasattr(os, "sched_getaffinity"):
    pytest.skip("no CPU affinity on this platform")
  jnp.zeros(3).block_until_ready()  # the runtime's threads exist before the block
  stop = threading.Event()
  t = threading.Thread(target=stop.wait)
  t.start()
  tids = [int(x) for x in os.listdir("/proc/self/task")]
  before = {tid: os.sched_getaffinity(tid) for tid in tids}
  try:
    with cpu_affinity.single_core() as core:
      assert core is not None
      for tid in tids:
        assert os.sched_getaffinity(tid) == {core}, tid
    for tid in tids:
      assert os.sched_getaffinity(tid) == before[tid]
  finally:
    stop.set()
    t.join()


@pytest.mark.slow
def test_render_writes_browser_playable_h264_and_a_sheet(tmp_path, capsys):
  import cv2
  from mot_jax import synthetic
  seq = synthetic.generate_sequence(tmp_path, synthetic.SceneConfig(
      seed=2, num_frames=9, width=161, height=120, num_objects=3), name="odd")  # odd width
  res = tmp_path / "res"
  assert cli.main(["track", str(seq), "--out", str(res), "--no-progress"]) == 0
  capsys.readouterr()
  video = tmp_path / "v" / "tracks.mp4"
  assert cli.main(["render", str(seq), "--results", str(res), "--out", str(video)]) == 0
  cap = capsys.readouterr()
  assert f"wrote {video}" in cap.out and "odd [render]" in cap.err and "9/9" in cap.err
  v = cv2.VideoCapture(str(video))
  fourcc = int(v.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode()
  assert fourcc in ("h264", "avc1") and int(v.get(cv2.CAP_PROP_FRAME_COUNT)) == 9
  ok, frame = v.read()
  v.release()
  assert ok and frame.shape == (120, 162, 3)  # padded to even sides for yuv420p
  data = video.read_bytes()
  assert data.index(b"moov") < data.index(b"mdat")  # playable while it downloads
  sheet = tmp_path / "sheet.jpg"
  assert cli.main(["render", str(seq), "--results", str(res / "odd.txt"), "--out", str(sheet),
                   "--no-progress"]) == 0
  assert cv2.imread(str(sheet)) is not None
  assert sorted(p.name for p in (tmp_path / "v").iterdir()) == ["tracks.mp4"]  # no temp file


def test_render_errors_are_one_line(tmp_path, capsys):
  from mot_jax import synthetic
  seq = synthetic.generate_sequence(tmp_path, synthetic.SceneConfig(
      seed=2, num_frames=4, width=64, height=48, num_objects=1), name="s", write_images=False)
  for argv, want in (
      (["--results", str(tmp_path), "--out", str(tmp_path / "x.gif")], "expected a .mp4"),
      (["--results", str(tmp_path), "--out", str(tmp_path / "x.mp4")],
       f"{tmp_path / 's.txt'}: file not found"),
      (["--results", str(tmp_path / "nope"), "--out", str(tmp_path / "x.mp4")],
       "no such results folder")):
    assert cli.main(["render", str(seq)] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("mot-jax render: error: ") and want in err and err.count("\n") == 1


@pytest.mark.slow
def test_track_lstm_appearance_on_a_video_folder(data_root, tmp_path, capsys):
  """The issue's contract: `mot-jax track SEQ --config lstm_appearance` on a folder that holds
  a video and det/det.txt (no image folder, no gt), with the committed weights."""
  src = data_root / "MOT15" / "train" / "TUD-Campus"
  seq = tmp_path / "TUD-Campus"
  (seq / "det").mkdir(parents=True)
  shutil.copy(src / "TUD-Campus.mp4", seq / "TUD-Campus.mp4")
  shutil.copy(src / "det" / "det.txt", seq / "det" / "det.txt")
  shutil.copy(src / "seqinfo.ini", seq / "seqinfo.ini")
  out = tmp_path / "out"
  assert cli.main(["track", str(seq), "--out", str(out), "--config", "lstm_appearance",
                   "--no-progress"]) == 0
  rows = [line.split(",") for line in (out / "TUD-Campus.txt").read_text().splitlines()]
  frames = {int(float(r[0])) for r in rows}
  ids = {int(float(r[1])) for r in rows}
  assert len(rows) > 200 and len(frames) > 60 and 5 <= len(ids) <= 40
  assert "TUD-Campus: 71 frames" in capsys.readouterr().out


def test_readme_usage_lines_are_what_each_subcommand_accepts(monkeypatch):
  """The README's "Command line" block is each subcommand's usage as ``--help`` prints it (at
  100 columns): an option added, renamed or dropped in mot_jax/cli.py fails here until the
  README says the same."""
  monkeypatch.setenv("COLUMNS", "100")
  sub = next(a for a in cli._parser()._actions if isinstance(a, argparse._SubParsersAction))
  want = "".join(p.format_usage() for p in sub.choices.values()) + "mot-jax --version\n"
  readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
  start = readme.index("usage: mot-jax track [")
  got = readme[start:readme.index("mot-jax --version\n", start) + len("mot-jax --version\n")]
  assert got == want
