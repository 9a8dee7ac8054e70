"""mot-jax sweep: cache keys, resume after a kill, failures, selection inside folds, the
backends (this process, the local pool, a local Ray cluster) giving the same tables."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mot_jax.sweep import Entry, Fold, Sweep, cells, grid, load_sweep
from mot_jax.sweep import run as sweep_run
from mot_jax.sweep.cache import CellStore


@pytest.fixture(scope="module")
def seqs(tmp_path_factory):
  from mot_jax import synthetic
  root = tmp_path_factory.mktemp("sweepdata")
  return [synthetic.generate_sequence(root, synthetic.SceneConfig(seed=s, num_frames=25,
                                                                  num_objects=5),
                                      name=f"syn-{s}", write_images=False)
          for s in (1, 2, 3)]


def _sweep(seqs, **kw) -> Sweep:
  fields = dict(name="t", kind="mot", sequences=tuple(str(s) for s in seqs),
                entries=tuple(grid("kalman", {"tracker.max_age": [1, 30]})),
                report=("HOTA", "IDF1", "IDsw"), bootstrap=20)
  fields.update(kw)
  return Sweep(**fields)


def _plan(sweep, workdir):
  from mot_jax.sweep import sources
  plan = sweep_run.Plan(sweep, sources.resolve(sweep, None, Path(workdir)), [], [])
  plan.folds = sweep_run.make_folds(sweep, plan.seqs)
  sweep_run.plan_jobs(plan, None, Path(workdir))
  sweep_run.plan_cells(plan, Path(workdir), None)
  return plan.cells


def _tables(summary) -> dict:
  return {"pooled": summary["pooled"], "folds": summary["folds"],
          "sequences": summary["sequences"]}


def test_cache_key_changes_exactly_when_it_should(seqs, tmp_path, monkeypatch):
  base = _plan(_sweep(seqs), tmp_path)
  assert len(set(base.values())) == 6
  # Overrides that resolve to the same config (the default n_init, max_age) keep the key: the
  # key is the resolved config, not its spelling.
  same = _sweep(seqs, entries=(Entry("a", "kalman", ("tracker.max_age=1",)),
                               Entry("b", "kalman", ("tracker.n_init=3",))))
  from mot_jax.config import load_config
  assert load_config("kalman").tracker.n_init == 3
  keys = _plan(same, tmp_path)
  plain = _plan(_sweep(seqs, entries=(Entry("b", "kalman"),)), tmp_path)
  for s in ("syn-1", "syn-2", "syn-3"):
    assert keys[("a", None, s)] == base[("kalman, tracker.max_age=1", None, s)]
    assert keys[("b", None, s)] == plain[("b", None, s)]
    assert keys[("b", None, s)] == base[("kalman, tracker.max_age=30", None, s)]  # 30: default
  # A changed setting changes only its entry's cells.
  changed = _plan(_sweep(seqs, entries=tuple(grid("kalman", {"tracker.max_age": [2, 30]}))),
                  tmp_path)
  for s in ("syn-1", "syn-2", "syn-3"):
    assert changed[("kalman, tracker.max_age=2", None, s)] != base[
        ("kalman, tracker.max_age=1", None, s)]
    assert changed[("kalman, tracker.max_age=30", None, s)] == base[
        ("kalman, tracker.max_age=30", None, s)]
  # A touched input file changes that sequence's cells only.
  det = seqs[1] / "det" / "det.txt"
  st = det.stat()
  os.utime(det, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
  try:
    touched = _plan(_sweep(seqs), tmp_path)
  finally:
    os.utime(det, ns=(st.st_atime_ns, st.st_mtime_ns))
  assert {k for k in base if touched[k] != base[k]} == {
      (e, None, "syn-2") for e in ("kalman, tracker.max_age=1", "kalman, tracker.max_age=30")}
  # Another code version changes every key.
  from mot_jax.sweep import cache
  monkeypatch.setattr(cache, "code_version", lambda: "other")
  assert not set(_plan(_sweep(seqs), tmp_path).values()) & set(base.values())


def test_code_version_is_a_hash_of_the_package_files():
  from mot_jax.sweep import cache
  v = cache.code_version()
  assert len(v) == 16 and v == cache.code_version()
  assert "sweep/tables.py" in cache.NOT_IN_CODE_VERSION  # display code reruns nothing


def _counting(monkeypatch, fail_at=None, exc=KeyboardInterrupt):
  calls = []
  real = cells.track_cell

  def counted(kind, config, overrides, seq):
    calls.append(seq["name"])
    if fail_at is not None and len(calls) == fail_at:
      raise exc("stopped here")
    return real(kind, config, overrides, seq)

  monkeypatch.setitem(cells.FUNCTIONS, "track", counted)
  return calls


def test_killed_sweep_resumes_with_the_same_tables_without_redoing_cells(seqs, tmp_path,
                                                                         monkeypatch):
  sweep = _sweep(seqs, reference="kalman, tracker.max_age=30")
  full = sweep_run.run_sweep(sweep, tmp_path / "full", tmp_path / "full_out", progress=False)
  calls = _counting(monkeypatch, fail_at=3)
  with pytest.raises(KeyboardInterrupt):
    sweep_run.run_sweep(sweep, tmp_path / "w", tmp_path / "out", progress=False)
  assert len(calls) == 3  # two cells finished, the third was killed
  store = CellStore(tmp_path / "w")
  assert sum(1 for _ in (tmp_path / "w" / "cells").rglob("result.json")) == 2
  calls.clear()
  monkeypatch.setitem(cells.FUNCTIONS, "track", cells.track_cell)
  calls = _counting(monkeypatch)
  again = sweep_run.run_sweep(sweep, tmp_path / "w", tmp_path / "out", progress=False)
  assert len(calls) == 4  # only the unfinished cells
  assert _tables(again) == _tables(full)
  # A third run computes nothing.
  calls.clear()
  sweep_run.run_sweep(sweep, tmp_path / "w", tmp_path / "out", progress=False)
  assert calls == [] and store.done(again["sequences"][0]["key"])
  md = (tmp_path / "out" / "sweep.md").read_text()
  assert "## Pooled" in md and "## Per sequence" in md and "d HOTA" in md
  assert (tmp_path / "out" / "sweep.png").stat().st_size > 1000
  assert json.loads((tmp_path / "out" / "sweep.json").read_text())["pooled"]


def test_a_failed_cell_is_listed_and_the_others_finish(seqs, tmp_path, monkeypatch, capsys):
  from mot_jax.errors import RunError
  calls = _counting(monkeypatch, fail_at=2, exc=ValueError)
  with pytest.raises(RunError, match="1 of 6 cells failed.*stopped here"):
    sweep_run.run_sweep(_sweep(seqs), tmp_path / "w", tmp_path / "out", progress=False)
  assert len(calls) == 6
  assert "failed: stopped here" in capsys.readouterr().err
  assert sum(1 for _ in (tmp_path / "w" / "cells").rglob("result.json")) == 5
  assert not (tmp_path / "out" / "sweep.json").exists()


def test_a_partial_cell_folder_is_not_read_as_done(tmp_path):
  store = CellStore(tmp_path)
  (store.path("abcd") ).mkdir(parents=True)
  (store.path("abcd") / "x.txt").write_text("half")
  assert not store.done("abcd")
  store.write("abcd", {"metrics": {"HOTA": 1.0}}, {"x.txt": "whole"})
  assert store.done("abcd") and (store.path("abcd") / "x.txt").read_text() == "whole"
  assert not any(store.tmp.iterdir())


def test_selection_inside_folds_chooses_on_the_other_sequences(seqs, tmp_path):
  # A score threshold of 1 drops (nearly) every detection: that entry always loses.
  entries = (Entry("good", "kalman", family="k"),
             Entry("empty", "kalman", ("tracker.det_score_threshold=1.0",), family="k"),
             Entry("ref", "kalman", ("tracker.max_age=5",)))
  sweep = _sweep(seqs, entries=entries, folds="loso", reference="ref")
  s = sweep_run.run_sweep(sweep, tmp_path / "w", tmp_path / "out", progress=False)
  folds = [f for f in s["folds"] if f["family"] == "k"]
  assert [f["chosen"] for f in folds] == ["good"] * 3
  assert [f["select"] for f in folds] == [["syn-2", "syn-3"], ["syn-1", "syn-3"],
                                          ["syn-1", "syn-2"]]
  rows = {p["row"]: p for p in s["pooled"] if p["set"] == "all"}
  assert rows["selected in folds: k"]["metrics"] == rows["good"]["metrics"]
  assert rows["empty"]["metrics"]["HOTA"] < rows["good"]["metrics"]["HOTA"] - 20
  d, lo, hi = rows["good"]["diff"]["HOTA"]
  assert lo <= d <= hi
  # Explicit folds: chosen on one sequence, reported on another.
  explicit = dataclasses.replace(sweep, folds=(Fold("f", test=("syn-1",), select=("syn-2",)),))
  s2 = sweep_run.run_sweep(explicit, tmp_path / "w", tmp_path / "out2", progress=False)
  assert [f["chosen"] for f in s2["folds"] if f["family"] == "k"] == ["good"]


def test_definition_files_and_their_errors(seqs, tmp_path):
  from mot_jax.errors import ConfigError
  js = tmp_path / "s.json"
  js.write_text(json.dumps({"name": "j", "sequences": [str(s) for s in seqs[:1]],
                            "entries": [{"grid": {"tracker.max_age": [1, 2]}, "config": "kalman"},
                                        {"name": "lstm", "config": "lstm"}]}))
  sweep = load_sweep(js)
  assert [e.name for e in sweep.entries] == ["kalman, tracker.max_age=1",
                                             "kalman, tracker.max_age=2", "lstm"]
  assert sweep.entries[0].values == (("tracker.max_age", 1),)
  for bad, match in (({"name": "j", "entries": [], "sequences": []}, "no entries"),
                     ({"name": "j", "entries": [{"name": "a"}], "reference": "b"},
                      "reference 'b'"),
                     ({"name": "j", "entries": [{"name": "a", "bogus": 1}]}, "bogus")):
    js.write_text(json.dumps(bad))
    with pytest.raises(ConfigError, match=match):
      load_sweep(js)
  for name in ("cv_2d", "appearance_select", "ablate_2d", "kitti3d_per_class",
               "loss_weights_2d", "appearance_select_subset", "kitti2d_pedestrian_diagnostics"):
    path = Path(__file__).resolve().parents[1] / "experiments" / "sweeps" / f"{name}.py"
    assert load_sweep(path).entries, name
  # A bad key fails before any work, naming it.
  bad = _sweep(seqs, entries=(Entry("a", "kalman", ("tracker.max_agee=1",)),))
  with pytest.raises(ValueError, match="max_agee"):
    sweep_run.run_sweep(bad, tmp_path / "w", tmp_path / "o", progress=False)


def test_ray_without_the_extra_is_a_one_line_error(seqs, tmp_path, monkeypatch, capsys):
  from mot_jax import cli
  monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
  rc = cli.main(["sweep", str(seqs[0]), "--out", str(tmp_path / "o"), "--ray", "auto",
                 "--no-progress"])
  err = capsys.readouterr().err.strip().splitlines()
  assert rc == 2 and len(err) == 1
  assert "--ray needs Ray" in err[0] and "pip install 'mot_jax[ray]'" in err[0]


def test_cli_grid_sweep(seqs, tmp_path, capsys):
  from mot_jax import cli
  rc = cli.main(["sweep", *map(str, seqs[:2]), "--out", str(tmp_path / "o"), "--grid",
                 "tracker.max_age=1,30", "--configs", "kalman", "--folds", "loso",
                 "--metric", "IDF1", "--no-progress"])
  out = capsys.readouterr().out
  assert rc == 0 and "## Per fold" in out and "kalman, tracker.max_age=30" in out
  data = json.loads((tmp_path / "o" / "sweep.json").read_text())
  assert data["metric"] == "IDF1" and len(data["sequences"]) == 4


def _compare_cells(a: dict, b: dict, workdir_a: Path, workdir_b: Path) -> None:
  assert [(r["sequence"], r["entry"], r["key"]) for r in a["sequences"]] == [
      (r["sequence"], r["entry"], r["key"]) for r in b["sequences"]]
  sa, sb = CellStore(workdir_a), CellStore(workdir_b)
  for r in a["sequences"]:
    ra, rb = sa.read(r["key"]), sb.read(r["key"])
    assert ra["metrics"] == rb["metrics"], r
    name = f"{r['sequence']}.txt"
    assert (sa.path(r["key"]) / name).read_text() == (sb.path(r["key"]) / name).read_text()
  assert _tables(a) == _tables(b)


@pytest.mark.slow
def test_local_pool_equals_one_process(seqs, tmp_path):
  sweep = _sweep(seqs, reference="kalman, tracker.max_age=30")
  one = sweep_run.run_sweep(sweep, tmp_path / "a", tmp_path / "oa", progress=False)
  two = sweep_run.run_sweep(sweep, tmp_path / "b", tmp_path / "ob", workers=2, progress=False)
  _compare_cells(one, two, tmp_path / "a", tmp_path / "b")


@pytest.mark.slow
def test_ray_cluster_equals_the_local_pool_cell_by_cell(seqs, tmp_path, monkeypatch):
  ray = pytest.importorskip("ray", reason="the [ray] extra is not installed")
  # Ray's default start-up wait (10 s) is too short on 2 busy cores.
  monkeypatch.setenv("RAY_raylet_start_wait_time_s", "180")
  from ray.cluster_utils import Cluster
  sweep = _sweep(seqs, reference="kalman, tracker.max_age=30")
  local = sweep_run.run_sweep(sweep, tmp_path / "local", tmp_path / "ol", workers=2,
                              progress=False)
  cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1,
                                                         "include_dashboard": False})
  try:
    cluster.add_node(num_cpus=1)  # head plus one worker node, both on this machine
    cluster.wait_for_nodes()
    on_ray = sweep_run.run_sweep(sweep, tmp_path / "ray", tmp_path / "or", ray=cluster.address,
                                 progress=False)
  finally:
    ray.shutdown()
    cluster.shutdown()
  assert on_ray["backend"].startswith("the Ray cluster")
  _compare_cells(local, on_ray, tmp_path / "local", tmp_path / "ray")


@pytest.mark.slow
def test_sigkilled_sweep_resumes_without_redoing_finished_cells(seqs, tmp_path):
  definition = tmp_path / "s.json"
  definition.write_text(json.dumps({
      "name": "k", "sequences": [str(s) for s in seqs],
      "entries": [{"grid": {"tracker.max_age": [1, 2, 3, 30]}, "config": "kalman"}],
      "report": ["HOTA", "IDF1"]}))
  work = tmp_path / "w"
  cmd = [sys.executable, "-m", "mot_jax.cli", "sweep", str(definition), "--out",
         str(tmp_path / "o"), "--workdir", str(work), "--no-progress"]
  proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
  deadline = time.time() + 240
  while time.time() < deadline and proc.poll() is None:
    if sum(1 for _ in (work / "cells").rglob("result.json")) >= 3 if (work / "cells").is_dir() \
        else False:
      break
    time.sleep(0.05)
  proc.send_signal(signal.SIGKILL)
  proc.wait()
  finished = {p: p.stat().st_mtime_ns for p in (work / "cells").rglob("result.json")}
  assert 3 <= len(finished) < 12, "the kill came too late to test a resume"
  r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
  assert r.returncode == 0, r.stderr
  after = {p: p.stat().st_mtime_ns for p in (work / "cells").rglob("result.json")}
  assert len(after) == 12
  assert all(after[p] == t for p, t in finished.items())  # finished cells were not redone
  clean = sweep_run.run_sweep(load_sweep(definition), tmp_path / "clean", tmp_path / "oc",
                              progress=False)
  resumed = json.loads((tmp_path / "o" / "sweep.json").read_text())
  assert _tables(resumed) == json.loads(json.dumps(_tables(clean)))


def test_track_workers_split_the_frames_with_this_process_taking_the_lightest_share():
  from mot_jax.runner import split_by_frames
  shares = split_by_frames([600, 1050, 837, 654], 2)
  assert sorted(i for s in shares for i in s) == [0, 1, 2, 3]
  loads = [sum([600, 1050, 837, 654][i] for i in s) for s in shares]
  assert loads[0] <= loads[1] and abs(loads[0] - loads[1]) <= 1050
  assert split_by_frames([5], 1) == [[0]]


def test_two_claims_get_different_cores_and_a_release_frees_one(tmp_path, monkeypatch):
  from mot_jax import cpu_affinity
  monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # a lock folder of this test's own
  monkeypatch.setattr(cpu_affinity, "allowed_cores", lambda: [0, 1])
  a, b = cpu_affinity.claim_core(), cpu_affinity.claim_core()
  try:
    assert {a.core, b.core} == {0, 1}
    assert cpu_affinity.claim_core().core is None  # every core held: no pinning
    b.release()
    c = cpu_affinity.claim_core()
    assert c.core == b.core
    c.release()
  finally:
    a.release()
    b.release()
  # Another process sees the lock (flock is per open file, so this holds across processes).
  code = ("import os; os.environ['XDG_RUNTIME_DIR'] = %r; from mot_jax import cpu_affinity as c; "
          "c.allowed_cores = lambda: [0, 1]; print(c.claim_core().core)" % str(tmp_path))
  held = cpu_affinity.claim_core()
  try:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60).stdout.strip()
    assert out == "1" if held.core == 0 else out == "0"
  finally:
    held.release()


def test_a_definition_whose_get_sweep_raises_is_one_config_error(tmp_path):
  from mot_jax.errors import ConfigError
  from mot_jax.sweep import load_sweep
  bad = tmp_path / "bad.py"
  bad.write_text("def get_sweep():\n  raise ValueError('no grid today')\n")
  with pytest.raises(ConfigError, match=r"bad.py: get_sweep\(\) raised ValueError: no grid today"):
    load_sweep(bad)


def test_3d_bootstrap_never_pools_a_unit_twice(monkeypatch):
  """KITTI 3D pools by evaluating result files together, so a resample holding a fold twice
  cannot be pooled: the interval is of the mean per-unit difference."""
  import numpy as np
  from mot_jax.sweep import scoring, tables

  def pool(kind, cells):
    names = [c["seq"] for c in cells]
    assert len(set(names)) == len(names), "a sequence pooled twice"
    return {"car": {"sAMOTA": float(np.mean([c["v"] for c in cells]))}}
  monkeypatch.setattr(scoring, "pool", pool)
  row = [[{"seq": f"s{i}", "v": 10.0 + i}] for i in range(5)]
  ref = [[{"seq": f"s{i}", "v": 10.0}] for i in range(5)]
  point, lo, hi = tables.paired_bootstrap("kitti3d", row, ref, ["car.sAMOTA"], 500, 0)[
      "car.sAMOTA"]
  assert point == pytest.approx(2.0)  # the mean per-fold difference (0..4)
  assert 0.0 <= lo < 2.0 < hi <= 4.0  # the mean of 5 resampled per-fold differences


def test_3d_difference_is_the_statistic_its_interval_is_of(monkeypatch):
  """A pool that is not the units' mean (KITTI 3D's MOTA is at the pool's best threshold):
  the reported difference is still the gt-weighted mean per-unit difference, inside its
  interval, not the pooled difference (which an interval of the other statistic can miss)."""
  import numpy as np
  from mot_jax.sweep import scoring, tables

  def pool(kind, cells):  # the pool's value: the best unit's, not the mean
    return {"car": {"MOTA": float(max(c["v"] for c in cells)), "num_gt": len(cells) * 10}}
  monkeypatch.setattr(scoring, "pool", pool)
  row = [[{"seq": f"s{i}", "v": v}] for i, v in enumerate([50.0, 52.0, 51.0, 53.0, 90.0])]
  ref = [[{"seq": f"s{i}", "v": v}] for i, v in enumerate([49.0, 50.0, 50.0, 51.0, 92.0])]
  point, lo, hi = tables.paired_bootstrap("kitti3d", row, ref, ["car.MOTA"], 2000, 0)[
      "car.MOTA"]
  assert point == pytest.approx(np.mean([1.0, 2.0, 1.0, 2.0, -2.0]))  # 0.8; pooled: 90 - 92
  assert lo <= point <= hi and lo > -2.0
