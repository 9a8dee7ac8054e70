"""Regenerates the result tables: ``make results`` (= ``python experiments/results.py
--data-root ../shared/data``; ``--only NAME ...`` for some, ``--reuse`` to render from the
outputs a previous run left instead of running the commands again).

Each table is a block of a ``docs/results/*.md`` file between ``<!-- results:NAME -->`` and
``<!-- /results:NAME -->``, headed by the command that made it, the date and the machine; the
text around the blocks is written by hand. The README's result tables are copies of blocks
(the same markers, the same name), refreshed by the same run; ``tests/test_results_tables.py``
fails when a README block differs from its generated one.

The tables are :data:`TABLES` (``--help`` lists them), each with the command it runs. A
command that several tables read (``make baselines`` for the MOT and KITTI 2D tables, a sweep
for its two tables) runs at most once per invocation; the sweeps' cells are cached, so a rerun
evaluates only what changed.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mot_jax import errors  # noqa: E402
from mot_jax.data import resolve_data_root  # noqa: E402
from mot_jax.data.motchallenge import write_atomic  # noqa: E402

BLOCK = re.compile(r"<!-- results:(?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- /results:(?P=name) -->",
                   re.S)
CLASSES3D = ("car", "pedestrian", "cyclist")


def machine() -> str:
  """A short description of this machine (cores, CPU model, the JAX version)."""
  model = platform.processor() or platform.machine()
  try:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
      if line.startswith("model name"):
        model = line.split(":", 1)[1].strip()
        break
  except OSError:
    pass
  import jax
  return f"{os.cpu_count()} cores ({model}), Python {platform.python_version()}, jax {jax.__version__}"


def blocks(text: str) -> dict[str, str]:
  """{name: body} of the generated blocks in a Markdown text."""
  return {m["name"]: m["body"] for m in BLOCK.finditer(text)}


def replace_block(text: str, name: str, body: str, where: str) -> str:
  """``text`` with block ``name``'s body replaced (the block must exist: its place in the
  hand-written text is chosen by hand)."""
  pattern = re.compile(rf"(<!-- results:{re.escape(name)} -->\n).*?(<!-- /results:"
                       rf"{re.escape(name)} -->)", re.S)
  if not pattern.search(text):
    raise errors.InputError(f"{where}: no block <!-- results:{name} --> ... "
                            f"<!-- /results:{name} --> to write the table into")
  return pattern.sub(lambda m: m[1] + body + m[2], text, count=1)


@dataclasses.dataclass(frozen=True)
class Table:
  name: str
  doc: str  # the docs/results file that holds its block
  command: str  # what a user runs to make the outputs the table is read from
  make: Callable  # (args, reuse) -> Markdown (the table and its notes)


_RAN: dict[tuple[str, ...], str] = {}  # the commands this invocation ran, with their stdout


def run(cmd: list[str], capture: bool = False) -> str:
  """Runs ``cmd`` in the repository (once per invocation: the tables that read the same outputs
  share one run); its stdout when ``capture`` (its stderr still reaches the terminal)."""
  key = tuple(cmd)
  if key not in _RAN:
    print("+", " ".join(cmd), flush=True)
    try:
      done = subprocess.run(cmd, check=True, cwd=ROOT, text=True,
                            stdout=subprocess.PIPE if capture else None)
    except subprocess.CalledProcessError as e:
      raise errors.RunError(f"{' '.join(cmd[:2])} failed (exit code {e.returncode}); its "
                            f"message is above") from None
    _RAN[key] = done.stdout or ""
  return _RAN[key]


def bin_(name: str) -> str:
  return str(Path(sys.executable).parent / name)


# ---------------------------------------------------------------- KITTI 3D
CONFIGS_3D = ("kalman3d", "bev_lstm", "ab3dmot")


def _kitti3d_results(args, reuse: bool) -> dict:
  kitti = str(Path(args.data_root) / "KITTI")
  out = {}
  for c in CONFIGS_3D:
    folder, js = ROOT / f"runs/kitti3d_{c}", ROOT / f"runs/kitti3d_{c}.json"
    if not (reuse and js.is_file()):
      run([bin_("mot-jax"), "track3d", "--kitti-root", kitti, "--seqs", "val", "--out",
           str(folder), "--config", c])
      run([bin_("mot-jax"), "eval3d", "--kitti-root", kitti, "--seqs", "val", "--results",
           str(folder), "--json", str(js)])
    out[c] = json.loads(js.read_text())["classes"]
  return out


def kitti3d(args, reuse: bool) -> str:
  res = _kitti3d_results(args, reuse)
  lines = ["| tracker | Car | Pedestrian | Cyclist |", "|---|---|---|---|"]
  for c in CONFIGS_3D:
    cells = [f"{res[c][k]['sAMOTA']:.2f} / {res[c][k]['MOTA']:.2f} / {res[c][k]['IDsw']}"
             for k in CLASSES3D]
    lines.append(f"| `{c}` | " + " | ".join(cells) + " |")
  lines.append("| AB3DMOT's code (`../shared/data/README.md`) | 93.1 / 84.9 | 80.9 / 70.7 "
               "| 79.7 / 82.3 |")
  return "sAMOTA / MOTA / IDsw on KITTI val:\n\n" + "\n".join(lines) + "\n"


def kitti3d_full(args, reuse: bool) -> str:
  res = _kitti3d_results(args, reuse)
  keys = ("sAMOTA", "AMOTA", "AMOTP", "MOTA", "MOTP", "IDsw", "MTR", "MLR", "FP", "FN")
  head = ("| class | tracker | sAMOTA | AMOTA | AMOTP | MOTA | MOTP | IDsw | MT % | ML % | FP "
          "| FN |")
  lines = [head, "|---|---|" + "---:|" * len(keys)]
  for k in CLASSES3D:
    for c in CONFIGS_3D:
      m = res[c][k]
      vals = [str(m[x]) if isinstance(m[x], int) else f"{m[x]:.2f}" for x in keys]
      lines.append(f"| {k.capitalize()} | {c} | " + " | ".join(vals) + " |")
  return "\n".join(lines) + "\n"


def _sweep(args, reuse: bool, definition: str, workdir: str, out: str) -> dict:
  js = ROOT / out / "sweep.json"
  if not (reuse and js.is_file()):
    run([bin_("mot-jax"), "sweep", definition, "--data-root", str(args.data_root),
         "--workdir", workdir, "--out", out, "--workers", str(args.workers)])
  return json.loads(js.read_text())


def _diff(d) -> str:
  point, lo, hi = d
  sign = lambda v: f"{v:+.2f}"  # noqa: E731
  return sign(point) if lo != lo else f"{sign(point)} [{sign(lo)}, {sign(hi)}]"


# What d is in the 3D tables (mot_jax/sweep/tables.py): not the columns' difference.
_D3 = ("the per-fold differences from `ab3dmot` averaged with the class's gt count in each fold "
       "as weights, with the 95 % bootstrap interval of that mean over the 5 folds. KITTI 3D "
       "pools folds by evaluating their result files together (sAMOTA sweeps the score "
       "thresholds over all of them, MOTA is at the pool's best threshold), so the pooled "
       "difference (the columns') cannot be resampled and is not what the interval is of.")


def _cv3d(args, reuse: bool) -> dict:
  return _sweep(args, reuse, "experiments/sweeps/kitti3d_cv.py", "runs/kitti3d_cv_sweep",
                "out/kitti3d_cv")


def kitti3d_cv_full(args, reuse: bool) -> str:
  s = _cv3d(args, reuse)
  rows = {p["row"]: p for p in s["pooled"] if p["set"] == "all"}
  lines = ["| class | row | sAMOTA | d sAMOTA | MOTA | d MOTA |", "|---|---|---:|---:|---:|---:|"]
  for k in CLASSES3D:
    names = ["ab3dmot", f"{k}: kalman3d", f"selected in folds: {k}"]
    names += [r for r in rows if r.startswith(f"{k}: ") and r not in names]
    for r in names:
      p, sam, mota = rows[r], f"{k}.sAMOTA", f"{k}.MOTA"
      d = p.get("diff") or {}
      lines.append(f"| {k.capitalize()} | {r} | {p['metrics'][sam]:.2f} | "
                   f"{_diff(d[sam]) if sam in d else ''} | {p['metrics'][mota]:.2f} | "
                   f"{_diff(d[mota]) if mota in d else ''} |")
  return (f"d: {_D3}\n\n" + "\n".join(lines) + "\n")


def kitti3d_cv(args, reuse: bool) -> str:
  s = _cv3d(args, reuse)
  rows = {p["row"]: p for p in s["pooled"] if p["set"] == "all"}
  chosen = {}
  for f in s["folds"]:
    chosen.setdefault(f["family"], []).append(f["chosen"].split(": ", 1)[-1])
  lines = ["| class | `ab3dmot` | `kalman3d` before | selected in folds | d vs `ab3dmot` | chosen "
           "in the 5 folds |", "|---|---:|---:|---:|---:|---|"]
  for k in CLASSES3D:
    m = f"{k}.sAMOTA"
    sel = rows[f"selected in folds: {k}"]
    counts = {c: chosen[k].count(c) for c in dict.fromkeys(chosen[k])}
    lines.append(f"| {k.capitalize()} | {rows['ab3dmot']['metrics'][m]:.2f} | "
                 f"{rows[f'{k}: kalman3d']['metrics'][m]:.2f} | {sel['metrics'][m]:.2f} | "
                 f"{_diff(sel['diff'][m])} | "
                 + ", ".join(f"{c} ({n})" for c, n in counts.items()) + " |")
  return ("sAMOTA pooled over the held-out folds of all 19 sequences (train + val seqmaps, 5 "
          f"folds by sequence); d: {_D3}\n\n" + "\n".join(lines) + "\n")


# ---------------------------------------------------------------- 2D sweeps (mot-jax sweep)
def _fmt(v) -> str:
  return str(int(v)) if float(v).is_integer() and abs(v) >= 10 else f"{v:.1f}"


def _d1(d) -> str:
  point, lo, hi = d
  return f"{point:+.1f}" if lo != lo else f"{point:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def _sweep_table(s: dict, metrics: tuple, diffs: tuple, sets=("all",)) -> str:
  """A sweep's pooled rows (its sweep.json): the metrics, then d = row - reference with the
  bootstrap interval (one decimal, as the sweep prints them)."""
  head = (["set"] if len(sets) > 1 else []) + ["row"] + list(metrics) + [f"d {m}" for m in diffs]
  lines = ["| " + " | ".join(head) + " |", "|---|" + ("---|" if len(sets) > 1 else "")
           + "---:|" * (len(metrics) + len(diffs))]
  for p in s["pooled"]:
    if p["set"] not in sets:
      continue
    d = p.get("diff") or {}
    cells = ([p["set"]] if len(sets) > 1 else []) + [p["row"]]
    cells += [_fmt(p["metrics"][m]) for m in metrics]
    cells += [_d1(d[m]) if m in d else "" for m in diffs]
    lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


def _chosen(s: dict, family: str) -> str:
  picks = [f["chosen"] for f in s["folds"] if f["family"] == family]
  counts = {c: picks.count(c) for c in dict.fromkeys(picks)}
  return "Chosen in the folds: " + "; ".join(f"{c} ({n})" for c, n in counts.items()) + ".\n"


K2D = ("HOTA", "car.HOTA", "pedestrian.HOTA", "pedestrian.IDF1", "car.IDsw", "pedestrian.IDsw")


def kitti2d_cv(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_cv.py", "runs/kitti2d_cv_sweep",
             "out/kitti2d_cv")
  # the reference and the selection (the 64 grid entries' rows: out/kitti2d_cv/sweep.md)
  s = dict(s, pooled=[p for p in s["pooled"]
                      if p["row"] == "kalman" or p["row"].startswith("selected")])
  return ("Pooled over the 19 held-out sequences (leave one out; in each fold the grid's best "
          "entry by HOTA on the other 18; every entry's row: `out/kitti2d_cv/sweep.md`); d = row - `kalman`, 95 % paired bootstrap interval "
          "over the folds:\n\n"
          + _sweep_table(s, K2D[:3] + ("car.MOTA", "car.MOTP", "car.IDF1", "car.IDsw"),
                         ("HOTA", "car.HOTA", "pedestrian.HOTA"))
          + "\n" + _chosen(s, "grid"))


def kitti2d_motion(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_motion.py", "runs/kitti2d_cv_sweep",
             "out/kitti2d_motion")
  return ("Pooled over the 19 held-out sequences (leave one out); d = row - `kitti2d` before "
          "the corner filter, 95 % paired bootstrap interval over the folds:\n\n"
          + _sweep_table(s, K2D, ("HOTA", "car.HOTA", "pedestrian.HOTA"))
          + "\n" + _chosen(s, "grid"))


def kitti2d_pedestrian(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_pedestrian.py", "runs/kitti2d_cv_sweep",
             "out/kitti2d_pedestrian")
  return ("Pooled over the 19 held-out sequences (leave one out; in each fold the grid's best "
          "entry by Pedestrian HOTA on the other 18); d = row - `kitti2d`, 95 % paired "
          "bootstrap interval over the folds:\n\n"
          + _sweep_table(s, ("pedestrian.HOTA", "HOTA", "car.HOTA", "pedestrian.IDF1",
                             "pedestrian.MOTA", "pedestrian.IDsw"),
                         ("pedestrian.HOTA", "car.HOTA", "HOTA"))
          + "\n" + _chosen(s, "grid"))


def kitti2d_pedestrian_diagnostics(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_pedestrian_diagnostics.py",
             "runs/kitti2d_cv_sweep", "out/kitti2d_pedestrian_diagnostics")
  return ("All 19 sequences, in-sample (no folds; they chose the grid above, not a setting); "
          "`per_class.pedestrian.` before each setting, `tracker.` before those without a part "
          "name:\n\n" + _sweep_table(s, ("pedestrian.HOTA", "pedestrian.IDF1", "pedestrian.MOTA",
                                          "car.HOTA"), ()))


def kitti2d_ablate(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_ablate.py", "runs/kitti2d_cv_sweep",
             "out/kitti2d_ablate")
  return ("All 19 sequences, in-sample (no folds); d = row - `kitti2d`, paired bootstrap over "
          "the sequences:\n\n" + _sweep_table(s, K2D[:3] + ("car.MOTP", "car.IDsw"),
                                                ("HOTA", "car.HOTA", "pedestrian.HOTA")))


MOT4 = ("HOTA", "IDF1", "MOTA", "IDsw")


def _mot_table(s: dict, diffs: tuple = MOT4, family: str | None = None) -> str:
  """A MOT sweep's pooled rows over the 13 sequences, MOT17's and MOT15's, d = row - its
  reference; with ``family``, what the folds chose of it."""
  table = _sweep_table(s, MOT4, diffs, sets=("all", "MOT17", "MOT15"))
  return table + ("\n" + _chosen(s, family) if family else "")


def motion_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/motion_2d.py", "runs/motion_2d_sweep",
             "out/motion_2d")
  return ("Leave one sequence out over the 13 MOT sequences; d = row - `kalman`, 95 % paired "
          "bootstrap interval over the folds:\n\n"
          + _mot_table(s, MOT4[:3], family="motion"))


def fps_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/fps_2d.py", "runs/fps_sweep", "out/fps_2d")
  return ("Leave one sequence out over the 13 MOT sequences (each fold chooses "
          "`tracker.reference_fps` and `tracker.max_age` by HOTA on the other 12); d = row - "
          "`kalman`, 95 % paired bootstrap interval over the folds:\n\n"
          + _mot_table(s, family="kalman_fps"))


def max_age_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/max_age_2d.py", "runs/motion_2d_sweep",
             "out/max_age_2d")
  return ("Leave one sequence out over MOT17's 5 sequences (each fold chooses `tracker.max_age` "
          "by HOTA on the other 4); d = row - `kalman` (max_age 30), 95 % paired bootstrap "
          "interval over the folds:\n\n"
          + _sweep_table(s, MOT4, MOT4) + "\n" + _chosen(s, "kalman"))


def byte_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/byte_2d.py", "runs/motion_2d_sweep", "out/byte_2d")
  return ("Every MOT training sequence here (a fixed design against its baseline, no folds); "
          "d = row - `kalman`, 95 % paired bootstrap interval over the sequences:\n\n"
          + _mot_table(s))


def cmc_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/cmc_2d.py", "runs/motion_2d_sweep", "out/cmc_2d")
  # the reference, the selection and the keys' defaults (every grid row: out/cmc_2d/sweep.md)
  default = "kalman_cmc, cmc.inlier_threshold=0.05, cmc.prefer_identity=true"
  rows = [p for p in s["pooled"] if p["row"] in ("kalman", default)
          or p["row"].startswith("selected")]
  s = dict(s, pooled=[dict(p, row="cmc.method=detections (the keys' defaults)")
                      if p["row"] == default else p for p in rows])
  return ("Leave one sequence out over the 13 MOT sequences (each fold chooses the tolerance and "
          "the identity preference by HOTA on the other 12; every grid row: "
          "`out/cmc_2d/sweep.md`); d = row - `kalman`, 95 % paired bootstrap interval over the "
          "folds:\n\n"
          + _mot_table(s, family="kalman_cmc"))


def ocsort_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/ocsort_2d.py", "runs/ocsort_sweep",
             "out/ocsort_2d")
  return ("Leave one sequence out over the 13 MOT sequences; each part at OC-SORT's settings "
          "(nothing tuned); d = row - `kalman`, 95 % paired bootstrap interval over the "
          "folds:\n\n"
          + _mot_table(s, MOT4[:3], family="ocsort"))


def cues_2d(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/cues_2d.py", "runs/cues_sweep", "out/cues_2d")
  return ("Leave one sequence out over the 13 MOT sequences; each cue at its authors' setting "
          "(nothing tuned); d = row - `kalman`, 95 % paired bootstrap interval over the "
          "folds:\n\n"
          + _mot_table(s, MOT4[:3], family="cues"))


def kitti2d_ocsort(args, reuse: bool) -> str:
  s = _sweep(args, reuse, "experiments/sweeps/kitti2d_ocsort.py", "runs/kitti2d_ocsort_sweep",
             "out/kitti2d_ocsort")
  return ("Pooled over the 19 held-out sequences (leave one out); each part at OC-SORT's "
          "settings (nothing tuned); d = row - `kitti2d`, 95 % paired bootstrap interval over "
          "the folds:\n\n"
          + _sweep_table(s, K2D, ("HOTA", "car.HOTA", "pedestrian.HOTA", "pedestrian.IDF1"))
          + "\n" + _chosen(s, "ocsort"))


# ---------------------------------------------------------------- baselines (make baselines)
PEERS = {"trackers sort": "SORT (paper settings)", "trackers sort_default": "SORT (package defaults)",
         "trackers bytetrack": "ByteTrack", "trackers ocsort": "OC-SORT",
         "trackers botsort": "BoT-SORT"}


def _baselines(args, reuse: bool, part: str, js: Path, out="runs/baselines", extra=()) -> dict:
  if not (reuse and js.is_file()):
    run([sys.executable, "experiments/baselines.py", "--data-root", str(args.data_root),
         "--out", out, "--benchmarks", part, *extra])
  return json.loads(js.read_text())


def _label(name: str) -> str:
  name, offline, gap = name.partition(OFFLINE)
  if offline:
    return f"{_label(name)}, **offline** ({gap})"
  if name in PEERS:
    return PEERS[name]
  config, rest = re.match(r"(\w+)(.*)", name.removeprefix("mot_jax ")).groups()
  return f"mot_jax `{config}`{rest}"


OFFLINE = ", offline: "  # (experiments/baselines.py's offline_tag)


def _online(labels, offline: bool) -> list:
  """The online rows, or the offline ones (their gaps interpolated after the sequence)."""
  out = [lab for lab in labels if (OFFLINE in lab) == offline]
  if not out:
    raise errors.InputError(f"the baselines' results hold no {'offline' if offline else 'online'}"
                            f" rows (experiments/baselines.py --offline-gap N makes the offline"
                            f" ones); run without --reuse")
  return out


def motchallenge(args, reuse: bool, offline: bool = False) -> str:
  res = _baselines(args, reuse, "mot", ROOT / "runs/baselines/baselines.json")
  keys = ("MOTA", "IDF1", "HOTA", "IDsw")
  labels = _online(dict.fromkeys(k.split("/", 1)[1] for k in res), offline)
  lines = ["| tracker | " + " | ".join(f"{b} {k}" if k == "MOTA" else k for b in ("MOT17", "MOT15")
                                       for k in keys) + " |",
           "|---|" + "---:|" * (2 * len(keys))]
  for lab in labels:
    vals = [res[f"{b}/{lab}"][k] for b in ("MOT17", "MOT15") for k in keys]
    lines.append(f"| {_label(lab)} | " + " | ".join(
        str(int(v)) if isinstance(v, int) else f"{v:.1f}" for v in vals) + " |")
  return "\n".join(lines) + "\n"


def kitti2d_full(args, reuse: bool) -> str:
  res = _baselines(args, reuse, "kitti2d", ROOT / "runs/baselines/kitti2d/baselines.json")
  keys = ("HOTA", "DetA", "AssA", "MOTA", "MOTP", "IDF1", "IDsw")
  out = []
  for set_name in dict.fromkeys(k.split("/", 1)[0] for k in res):
    lines = [f"{set_name}:", "", "| class | tracker | " + " | ".join(keys) + " |",
             "|---|---|" + "---:|" * len(keys)]
    for k, row in res.items():
      s, cls, lab = k.split("/", 2)
      if s == set_name:
        lines.append(f"| {cls.capitalize()} | {_label(lab)} | " + " | ".join(
            str(int(row[x])) if x == "IDsw" else f"{row[x]:.1f}" for x in keys) + " |")
    out.append("\n".join(lines) + "\n")
  return "\n".join(out)


def kitti2d(args, reuse: bool) -> str:
  """One row per tracker: HOTA / MOTA / IDF1 on val and HOTA over all 19, per class."""
  return _kitti2d_summary(_baselines(args, reuse, "kitti2d",
                                     ROOT / "runs/baselines/kitti2d/baselines.json"))


def kitti2d_floor04(args, reuse: bool) -> str:
  """:func:`kitti2d` with every tracker fed the detections scoring >= 0.4."""
  return _kitti2d_summary(_baselines(
      args, reuse, "kitti2d", ROOT / "runs/baselines_floor04/kitti2d/baselines.json",
      "runs/baselines_floor04", ("--kitti-score-floor", "0.4", "--offline-gap", "0")))


def kitti2d_offline(args, reuse: bool) -> str:
  return _kitti2d_summary(_baselines(args, reuse, "kitti2d",
                                     ROOT / "runs/baselines/kitti2d/baselines.json"), True)


def _kitti2d_summary(res: dict, offline: bool = False) -> str:
  sets = list(dict.fromkeys(k.split("/", 1)[0] for k in res))
  val, every = sets[0], sets[-1]
  labels = _online(dict.fromkeys(k.split("/", 2)[2] for k in res), offline)
  lines = [f"| tracker | Car, {val}: HOTA / MOTA / IDF1 | Car, {every}: HOTA | "
           f"Pedestrian, {val} | Pedestrian, {every}: HOTA |", "|---|---|---:|---|---:|"]
  for lab in labels:
    cells = []
    for cls in ("car", "pedestrian"):
      v, a = res[f"{val}/{cls}/{lab}"], res[f"{every}/{cls}/{lab}"]
      cells += [f"{v['HOTA']:.1f} / {v['MOTA']:.1f} / {v['IDF1']:.1f}", f"{a['HOTA']:.1f}"]
    lines.append(f"| {_label(lab)} | " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- the HOG detector
def hog(args, reuse: bool) -> str:
  """experiments/hog_quality.py's table: what ``mot-jax track VIDEO --detector hog`` gives."""
  out = ROOT / "runs/hog/table.md"
  if not (reuse and out.is_file()):
    run([sys.executable, "experiments/hog_quality.py", "--data-root", str(args.data_root),
         "--out", "runs/hog"])
  return ("Precision / recall at IoU 0.5 of the HOG detections with score >= t, then the "
          "`kalman` tracks' MOTA, IDF1, HOTA and identity switches (default HOG settings):\n\n"
          + out.read_text())


# ---------------------------------------------------------------- speed (make bench)
def speed(args, reuse: bool) -> str:
  """The Markdown tables ``experiments/bench.py`` prints (MOT17 and KITTI 3D sections)."""
  out = ROOT / "runs/bench/bench.md"
  if not (reuse and out.is_file()):
    cmd = [sys.executable, "experiments/bench.py", "--data-root", str(args.data_root),
           "--repeats", "5", "--sections", "mot17", "kitti3d"]
    write_atomic(out, run(cmd, capture=True))
  # The speed tables (a header with frames/s) and the line naming each; not the per-frame
  # splits and latencies (docs/results/speed.md's other sections).
  keep = [p for p in out.read_text().strip().split("\n\n")
          if any(ln.startswith("| tracker |") and "frames/s" in ln for ln in p.splitlines())]
  if not keep:
    raise errors.InputError(f"{out.relative_to(ROOT)}: no frame-rate table in what "
                            f"experiments/bench.py printed")
  return "\n\n".join(keep) + "\n"


TABLES = {t.name: t for t in (
    Table("kitti3d", "docs/results/kitti3d.md", "make kitti3d", kitti3d),
    Table("kitti3d-full", "docs/results/kitti3d.md", "make kitti3d", kitti3d_full),
    Table("kitti3d-cv", "docs/results/kitti3d.md", "make kitti3d-cv", kitti3d_cv),
    Table("kitti3d-cv-full", "docs/results/kitti3d.md", "make kitti3d-cv", kitti3d_cv_full),
    Table("kitti2d-cv", "docs/results/kitti2d.md", "make kitti2d-cv", kitti2d_cv),
    Table("kitti2d-motion", "docs/results/kitti2d.md", "make kitti2d-motion", kitti2d_motion),
    Table("kitti2d-pedestrian", "docs/results/kitti2d.md", "make kitti2d-pedestrian",
          kitti2d_pedestrian),
    Table("kitti2d-pedestrian-diagnostics", "docs/results/kitti2d.md",
          "make kitti2d-pedestrian-diagnostics", kitti2d_pedestrian_diagnostics),
    Table("kitti2d-ablate", "docs/results/kitti2d.md", "make kitti2d-ablate", kitti2d_ablate),
    Table("motion-2d", "docs/results/motchallenge.md", "make motion-2d", motion_2d),
    Table("fps-2d", "docs/results/motchallenge.md", "make fps-2d", fps_2d),
    Table("max-age-2d", "docs/results/motchallenge.md", "make max-age-2d", max_age_2d),
    Table("byte-2d", "docs/results/motchallenge.md", "make byte-2d", byte_2d),
    Table("cmc-2d", "docs/results/motchallenge.md", "make cmc-2d", cmc_2d),
    Table("ocsort-2d", "docs/results/motchallenge.md", "make ocsort-2d", ocsort_2d),
    Table("cues-2d", "docs/results/motchallenge.md", "make cues-2d", cues_2d),
    Table("kitti2d-ocsort", "docs/results/kitti2d.md", "make kitti2d-ocsort", kitti2d_ocsort),
    Table("motchallenge", "docs/results/motchallenge.md", "make baselines", motchallenge),
    Table("motchallenge-offline", "docs/results/motchallenge.md", "make baselines",
          lambda args, reuse: motchallenge(args, reuse, offline=True)),
    Table("kitti2d-full", "docs/results/kitti2d.md", "make baselines", kitti2d_full),
    Table("kitti2d", "docs/results/kitti2d.md", "make baselines", kitti2d),
    Table("kitti2d-offline", "docs/results/kitti2d.md", "make baselines", kitti2d_offline),
    Table("kitti2d-floor04", "docs/results/kitti2d.md",
          'make baselines ARGS="--benchmarks kitti2d --kitti-score-floor 0.4 --offline-gap 0 '
          '--out runs/baselines_floor04"', kitti2d_floor04),
    Table("hog", "docs/results/hog.md", "python experiments/hog_quality.py --data-root "
          "../shared/data --out runs/hog", hog),
    Table("speed", "docs/results/speed.md",
          'make bench ARGS="--repeats 5 --sections mot17 kitti3d"', speed),
)}


def header(table: Table) -> str:
  today = datetime.date.today().isoformat()
  return f"_Made by `{table.command}` (then `make results`), {today}, {machine()}._\n\n"


def write(name: str, body: str) -> None:
  """Writes block ``name`` into its docs file and, where the README has it, the README."""
  t = TABLES[name]
  for path in (ROOT / t.doc, ROOT / "README.md"):
    text = path.read_text()
    if path.name == "README.md" and f"<!-- results:{name} -->" not in text:
      continue
    write_atomic(path, replace_block(text, name, body, str(path.relative_to(ROOT))))


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--data-root", default=None,
                  help="default: $MOT_JAX_DATA, else ../shared/data beside the project")
  ap.add_argument("--only", nargs="+", choices=sorted(TABLES), default=sorted(TABLES))
  ap.add_argument("--reuse", action="store_true",
                  help="render from the outputs already there (run only what is missing)")
  ap.add_argument("--workers", type=int, default=2)
  ap.add_argument("--debug", action="store_true")
  args = ap.parse_args(argv)

  def go():
    # absolute: the commands run in the repository, whatever the caller's directory
    args.data_root = resolve_data_root(args.data_root).resolve()
    for name in args.only:  # every block has its place before any command runs (minutes)
      replace_block((ROOT / TABLES[name].doc).read_text(), name, "", TABLES[name].doc)
    for name in args.only:
      t = TABLES[name]
      write(name, header(t) + t.make(args, args.reuse))
      print(f"results: {name} -> {t.doc}", flush=True)
  return errors.run_reported(Path(__file__).name, go, debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
