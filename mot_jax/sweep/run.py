"""Runs a sweep: plans its training jobs and cells, runs what the cache lacks on a backend with
one progress bar, and writes the tables (Markdown, JSON) and the plot.

Order: the sequences are checked and every entry's config is resolved before any work (a bad
key or folder fails at once); then the training jobs (if any), then the cells. A failed job or
cell is reported on its own line and the others go on; at the end the failures are listed and
the run fails (nothing is tabulated from an incomplete grid); a rerun redoes only what is
missing.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mot_jax import errors
from mot_jax.errors import ConfigError, RunError
from mot_jax.sweep import cache, scoring, sources, tables, train
from mot_jax.sweep.spec import Entry, Fold, Sweep


@dataclasses.dataclass
class Plan:
  sweep: Sweep
  seqs: list  # [SeqRef]
  units: list  # [tables.Unit]: the folds, or one per sequence without folds
  folds: list  # [tables.Unit]: the folds ([] without)
  jobs: dict = dataclasses.field(default_factory=dict)  # job key -> (label, trainer, cfg, dir)
  job_of: dict = dataclasses.field(default_factory=dict)  # (entry, fold | None) -> job key
  cells: dict = dataclasses.field(default_factory=dict)  # (entry, fold | None, seq) -> key
  tasks: dict = dataclasses.field(default_factory=dict)  # cell key -> (label, fn, args, seq)


def make_folds(sweep: Sweep, seqs: Sequence) -> list:
  names = [s.name for s in seqs]
  f = sweep.folds
  if f == "none":
    return []
  if f == "loso":
    return [tables.Unit(n, (n,), tuple(m for m in names if m != n)) for n in names]
  if isinstance(f, int):
    if f > len(names):
      raise ConfigError(f"sweep {sweep.name!r}: folds={f} but only {len(names)} sequences")
    order = np.random.default_rng(sweep.seed).permutation(len(names))
    groups = [[names[i] for i in sorted(order[k::f])] for k in range(f)]
    return [tables.Unit("+".join(g), tuple(g), tuple(n for n in names if n not in g))
            for g in groups]
  def expand(names_):
    if sweep.kind not in ("kitti2d", "kitti3d"):
      return tuple(names_)
    from mot_jax import kitti_runner
    return tuple(m for n in names_ for m in kitti_runner.parse_seqs(seqs[0].path, n))

  out = []
  for fold in f:
    fold = Fold(fold.name, expand(fold.test), expand(fold.select))
    for n in fold.test + fold.select:
      if n not in names:
        raise ConfigError(f"sweep {sweep.name!r}: fold {fold.name!r} names sequence {n!r}, "
                          f"which is not in the sweep ({', '.join(names)})")
    select = fold.select or tuple(n for n in names if n not in fold.test)
    out.append(tables.Unit(fold.name, fold.test, select))
  return out


def _resolved_lines(kind: str, entry: Entry, overrides: Sequence[str]) -> list[str]:
  from mot_jax.config import config_lines, load_config
  if kind == "mot":
    return config_lines(load_config(entry.config, list(overrides)))
  from mot_jax import kitti_runner
  return config_lines(kitti_runner.kitti_config(entry.config, overrides,
                                                three_d=kind == "kitti3d"))


def _cell_key(kind: str, lines: Sequence[str], seq) -> str:
  return cache.digest({"kind": kind, "config": cache.config_fingerprint(lines),
                       "code": cache.code_version(), "sequence": [seq.name, seq.path],
                       "inputs": cache.inputs_fingerprint(seq.input_files()),
                       "evaluator": scoring.evaluator_name(kind)})


def plan_jobs(plan: Plan, data_root: Path | None, workdir: Path) -> None:
  """The training jobs: one per (entry, fold) for per-fold jobs, else one per entry."""
  sweep = plan.sweep
  by_name = {s.name: s for s in plan.seqs}
  for e in sweep.entries:
    if e.train is None:
      continue
    base = train.base_config(e.train)
    if e.train.per_fold:
      if not plan.folds:
        raise ConfigError(f"entry {e.name!r}: train.per_fold needs folds")
      if e.train.trainer != "motion2d":
        raise ConfigError(f"entry {e.name!r}: train.per_fold is for the 2D motion model")
      for f in plan.folds:
        cfg, keyed = train.fold_config(base, [by_name[n] for n in f.select],
                                       [by_name[n] for n in f.test], data_root, workdir)
        _add_job(plan, e, f.name, cfg, keyed, data_root, workdir)
    else:
      from mot_jax import config_utils
      _add_job(plan, e, None, base, config_utils.to_dict(base), data_root, workdir)


def _add_job(plan, entry, fold, cfg, keyed, data_root, workdir) -> None:
  key = train.job_key(entry.train.trainer, keyed, data_root)
  label = f"train {entry.name}" + (f" [fold {fold}]" if fold else "")
  plan.jobs.setdefault(key, (label, entry.train.trainer, cfg, str(workdir / "train" / key)))
  plan.job_of[(entry.name, fold)] = key


def plan_cells(plan: Plan, workdir: Path, data_root: Path | None) -> None:
  """Every cell with its key (training jobs must be done: the weights are part of the key)."""
  sweep = plan.sweep
  for e in sweep.entries:
    folds = [f.name for f in plan.folds] if e.train is not None and e.train.per_fold else [None]
    for fold in folds:
      overrides = list(e.overrides)
      job = plan.job_of.get((e.name, fold))
      if job is not None:
        label, trainer, cfg, run_dir = plan.jobs[job]
        weights = train.weights_variant(trainer, Path(run_dir), e.train.model_overrides,
                                        workdir)
        if sweep.kind == "train":
          key = cache.digest({"job": job, "model": list(e.train.model_overrides),
                              "code": cache.code_version()})
          plan.cells[(e.name, None, "")] = key
          plan.tasks[key] = (e.name, "eval", (trainer, str(weights), cfg, str(data_root),
                                              str(Path(run_dir) / "done.json"),
                                              bool(e.train.model_overrides)), None)
          continue
        if e.train.weights_key:
          overrides.append(f"{e.train.weights_key}={weights}")
      lines = _resolved_lines(sweep.kind, e, overrides)
      seq_names = ([n for f in plan.folds if f.name == fold for n in f.test] if fold
                   else [s.name for s in plan.seqs])
      for s in plan.seqs:
        if s.name not in seq_names:
          continue
        key = _cell_key(sweep.kind, lines, s)
        plan.cells[(e.name, fold, s.name)] = key
        plan.tasks[key] = (f"{e.name} x {s.name}" + (f" [fold {fold}]" if fold else ""),
                           "track", (sweep.kind, e.config, overrides, dataclasses.asdict(s)),
                           s)


class _Progress:
  """One bar: finished cells / all (cached ones count as finished), with the ETA."""

  def __init__(self, total: int, done: int, enabled: bool, label: str):
    self.bar = None
    if enabled and total:
      from tqdm import tqdm
      self.bar = tqdm(total=total, initial=done, desc=label, unit="cell", dynamic_ncols=True)

  def step(self) -> None:
    if self.bar is not None:
      self.bar.update(1)

  def close(self) -> None:
    if self.bar is not None:
      self.bar.close()


def _run_tasks(backend, tasks: Sequence[tuple], on_result, progress, failures: list) -> None:
  """Runs (key, label, fn, args) tasks; ``on_result(key, result)`` for each success."""
  labels = {key: label for key, label, _, _ in tasks}
  for key, result in backend.run([(key, fn, args) for key, _, fn, args in tasks]):
    if isinstance(result, BaseException):
      failures.append((labels[key], errors.message(result)))
      errors.print_line(f"sweep: {labels[key]} failed: {errors.message(result)}")
    else:
      on_result(key, result)
    progress.step()


def run_sweep(sweep: Sweep, workdir: str | os.PathLike, out_dir: str | os.PathLike, *,
              data_root: str | os.PathLike | None = None, workers: int = 1,
              ray: str | None = None, pin: bool = True, compile_cache=True,
              progress: bool = True) -> dict:
  """Runs (or resumes) a sweep and writes ``OUT/sweep.md``, ``sweep.json`` and ``sweep.png``.

  Args:
    sweep: the definition (:func:`mot_jax.sweep.load_sweep`).
    workdir: the cache (``cells/``, ``train/``, generated ``data/``); reused across runs.
    out_dir: where the tables and the plot go.
    data_root: the data folder (default: ``$MOT_JAX_DATA`` or ``../shared/data``).
    workers: local worker processes (1: this process).
    ray: a Ray cluster address (``auto``: the one this machine belongs to) instead of the pool.
    pin: pin each worker to a core no other run of ours holds.
    compile_cache: JAX's persistent compilation cache in the workers (True: the default folder,
      a folder, or False).

  Returns:
    the summary (what ``sweep.json`` holds).

  Raises:
    ConfigError, DataFormatError: a bad definition, config key or sequence (before any work).
    RunError: cells failed (listed); the finished ones are cached.
  """
  from mot_jax.data import resolve_data_root
  from mot_jax.runner import check_output_folder
  from mot_jax.sweep.backends import make_backend
  t0 = time.perf_counter()
  workdir, out = Path(workdir), check_output_folder(out_dir)
  try:
    root = resolve_data_root(data_root)
  except FileNotFoundError:
    if data_root is not None:
      raise
    root = None  # only absolute folders and synthetic sequences can be used
    if any(e.train is not None for e in sweep.entries):
      raise ConfigError(f"sweep {sweep.name!r} trains models: it needs the data root "
                        f"(--data-root or MOT_JAX_DATA; ../shared/data does not exist)")
  store = cache.CellStore(workdir)
  plan = Plan(sweep, [], [], [])
  plan.seqs = sources.resolve(sweep, root, workdir)
  plan.folds = make_folds(sweep, plan.seqs)
  plan.units = plan.folds or [tables.Unit(s.name, (s.name,)) for s in plan.seqs]
  for e in sweep.entries:  # every config resolves before any work
    if e.train is None or not e.train.weights_key:
      _resolved_lines(sweep.kind, e, e.overrides) if sweep.kind != "train" else None
  plan_jobs(plan, root, workdir)
  backend = make_backend(workers, ray, compile_cache, pin)
  failures = []
  try:
    todo_jobs = [(k, label, "train", (trainer, cfg, run_dir, str(root)))
                 for k, (label, trainer, cfg, run_dir) in plan.jobs.items()
                 if not (Path(run_dir) / "done.json").is_file()]
    # An upper bound of the cells before the jobs are done (their keys need the weights).
    approx_cells = sum(len(plan.seqs) if sweep.kind != "train" else 1
                       for e in sweep.entries)
    bar = _Progress(len(plan.jobs) + approx_cells, len(plan.jobs) - len(todo_jobs), progress,
                    f"sweep {sweep.name} [{backend.name}]")
    try:
      _run_tasks(backend, todo_jobs, lambda k, r: None, bar, failures)
      if failures:
        raise RunError(_failed(failures, len(plan.jobs), "training jobs"))
      plan_cells(plan, workdir, root)
      if bar.bar is not None:
        bar.bar.total = len(plan.jobs) + len(plan.tasks)
        bar.bar.refresh()
      cached = [k for k in plan.tasks if store.done(k)]
      bar.bar is not None and bar.bar.update(len(cached))
      todo = [(k, t[0], t[1], t[2]) for k, t in plan.tasks.items() if not store.done(k)]
      _run_tasks(backend, todo, lambda k, r: store.write(k, _record(plan, k, r), r["files"]),
                 bar, failures)
    finally:
      bar.close()
  finally:
    backend.close()
  if failures:
    raise RunError(_failed(failures, len(plan.tasks), "cells"))
  summary = summarize(plan, store)
  summary["seconds"] = time.perf_counter() - t0
  summary["backend"] = backend.name
  cache.write_json_atomic(out / "sweep.json", summary)
  from mot_jax.data.motchallenge import write_atomic
  write_atomic(out / "sweep.md", tables.markdown(summary))
  from mot_jax.sweep import plot
  summary["plot"] = str(plot.plot_sweep(summary, sweep, out / "sweep.png") or "")
  return summary


def _failed(failures, total, what) -> str:
  names = "; ".join(f"{label}: {msg}" for label, msg in failures[:5])
  more = f"; and {len(failures) - 5} more" if len(failures) > 5 else ""
  return (f"{len(failures)} of {total} {what} failed ({names}{more}); the others are cached: "
          f"a rerun redoes only the failed ones")


def _record(plan: Plan, key: str, result: Mapping) -> dict:
  label, fn, args, seq = plan.tasks[key]
  return {"label": label, "kind": plan.sweep.kind, "metrics": result["metrics"],
          "stats": result.get("stats", {}), "sequence": dataclasses.asdict(seq) if seq else None,
          "config": args[1] if fn == "track" else None,
          "overrides": list(args[2]) if fn == "track" else None,
          "code_version": cache.code_version()}


def _pool_sets(plan: Plan) -> list[tuple[str, tuple[str, ...]]]:
  """"all", then the sweep's pools, else one set per sequence group (benchmark) when there are
  several."""
  names = tuple(s.name for s in plan.seqs)
  sets = [("all", names)]
  if plan.sweep.pools:
    for name, seqs in plan.sweep.pools:
      unknown = [n for n in seqs if n not in names]
      if unknown:
        raise ConfigError(f"sweep {plan.sweep.name!r}: pool {name!r} names sequence "
                          f"{unknown[0]!r}, which is not in the sweep")
    return sets + list(plan.sweep.pools)
  groups = {}
  for s in plan.seqs:
    groups.setdefault(s.group or "-", []).append(s.name)
  if len(groups) > 1:
    sets += [(g, tuple(n)) for g, n in groups.items()]
  return sets


def summarize(plan: Plan, store: cache.CellStore) -> dict:
  """Selection inside folds, pooled rows per set with bootstrap intervals, per-sequence rows."""
  sweep = plan.sweep
  kind = sweep.kind
  entries = {e.name: e for e in sweep.entries}

  def cell(entry: str, fold: str | None, seq: str) -> dict:
    e = entries[entry]
    f = fold if e.train is not None and e.train.per_fold else None
    key = plan.cells[(entry, f, seq)]
    rec = store.read(key)
    # An absolute folder: KITTI 3D pools by linking the cells' result files elsewhere.
    return {"metrics": rec["metrics"], "dir": str(store.path(key).resolve()),
            "seq": rec["sequence"], "key": key}

  def row_units(row: tables.Row, units: Sequence[tables.Unit]) -> list[list[dict]]:
    out = []
    for u in units:
      name = chosen[(u.name, row.family)][0] if row.family else row.entry
      out.append([cell(name, u.name, s) for s in u.test])
    return out

  base = {"sweep": sweep.name, "kind": kind, "evaluator": scoring.evaluator_name(kind),
          "code_version": cache.code_version(), "metric": sweep.metric,
          "tiebreak": list(sweep.tiebreak), "report": list(sweep.report),
          "reference": sweep.reference, "bootstrap": sweep.bootstrap, "seed": sweep.seed,
          "entries_count": len(sweep.entries), "sequences_count": len(plan.seqs),
          "folds_desc": ("none" if not plan.folds else
                         f"{sweep.folds if isinstance(sweep.folds, (str, int)) else 'explicit'}"
                         f" ({len(plan.folds)} folds)"),
          "unit_kind": "folds" if plan.folds else "sequences",
          "entries": [dataclasses.asdict(e) for e in sweep.entries]}
  if kind == "train":
    pooled = [{"set": "-", "row": e.name, "units": 1,
               "metrics": {m: scoring.value(kind, store.read(plan.cells[(e.name, None, "")])
                                            ["metrics"], m) for m in sweep.report},
               "full": store.read(plan.cells[(e.name, None, "")])["metrics"]}
              for e in sweep.entries]
    return base | {"pooled": pooled, "folds": [], "sequences": []}

  # Selection inside folds: each family's best entry on the fold's selection sequences.
  families = {}
  for e in sweep.entries:
    families.setdefault(e.family, []).append(e.name)
  metric_of = {fam: entries[names[0]].metric or sweep.metric for fam, names in families.items()}
  chosen, fold_rows = {}, []
  for f in plan.folds:
    for fam, names in families.items():
      if len(names) > 1:
        if any(entries[n].train is not None and entries[n].train.per_fold for n in names):
          raise ConfigError(f"family {fam!r}: selection among per-fold trained entries is not "
                            f"supported (give each its own family)")
        best, m = tables.choose(kind, names, lambda n: scoring.pool(
            kind, [cell(n, f.name, s) for s in f.select]), metric_of[fam], sweep.tiebreak)
        score = scoring.value(kind, m, metric_of[fam])
      else:
        best, score = names[0], None
      test = scoring.pool(kind, [cell(best, f.name, s) for s in f.test])
      chosen[(f.name, fam)] = (best, score)
      fold_rows.append({"fold": f.name, "family": fam, "chosen": best, "select_score": score,
                        "metric": metric_of[fam],
                        "select": list(f.select), "test_sequences": list(f.test),
                        "test": {m: scoring.value(kind, test, m) for m in sweep.report},
                        "test_full": test})

  metric_all = sweep.metric
  rows = [tables.Row(e.name, entry=e.name) for e in sweep.entries]
  disjoint = len({s for f in plan.folds for s in f.test}) == sum(len(f.test) for f in plan.folds)
  if plan.folds and disjoint:
    rows += [tables.Row(f"selected in folds: {fam}", family=fam)
             for fam, names in families.items() if len(names) > 1]
  units_all = plan.units if disjoint else [tables.Unit(s.name, (s.name,)) for s in plan.seqs]
  ref_row = tables.Row(sweep.reference, entry=sweep.reference) if sweep.reference else None
  pooled = []
  for set_name, names in _pool_sets(plan):
    units = [u for u in units_all if set(u.test) <= set(names)]
    if not units:
      continue
    for row in rows:
      if row.family and not plan.folds:
        continue
      cells_ = row_units(row, units)
      m = scoring.pool(kind, [c for cs in cells_ for c in cs])
      item = {"set": set_name, "row": row.name, "units": len(units),
              "metrics": {k: scoring.value(kind, m, k) for k in sweep.report}}
      if ref_row is not None and row != ref_row:
        ref_cells = row_units(ref_row, units)
        item["diff"] = tables.paired_bootstrap(kind, cells_, ref_cells, sweep.report,
                                               sweep.bootstrap, sweep.seed)
        item["wins"] = tables.wins(kind, cells_, ref_cells, metric_all)
      pooled.append(item)
  per_seq = []
  for s in plan.seqs:
    fold = next((f.name for f in plan.folds if s.name in f.test), None)
    for e in sweep.entries:
      if e.train is not None and e.train.per_fold and fold is None:
        continue
      c = cell(e.name, fold, s.name)
      one = scoring.pool(kind, [c])  # a pool of one: the classes' "all" of KITTI too
      per_seq.append({"sequence": s.name, "group": s.group, "entry": e.name, "key": c["key"],
                      "metrics": {k: scoring.value(kind, one, k) for k in sweep.report}})
  return base | {"pooled": pooled, "folds": fold_rows, "sequences": per_seq}


def _split_values(text: str) -> list[str]:
  """``"1,2,[3,4]"`` -> ["1", "2", "[3,4]"]: commas inside brackets or quotes do not split."""
  out, depth, quote, cur = [], 0, "", ""
  for ch in text:
    if quote:
      quote = "" if ch == quote else quote
    elif ch in "'\"":
      quote = ch
    elif ch in "([{":
      depth += 1
    elif ch in ")]}":
      depth -= 1
    elif ch == "," and depth == 0:
      out.append(cur)
      cur = ""
      continue
    cur += ch
  out.append(cur)
  return [v.strip() for v in out if v.strip()]


def grid_axes(specs: Sequence[str]) -> dict:
  """``["tracker.max_age=10,30"]`` -> {"tracker.max_age": [10, 30]} (values as Python literals
  where they parse, else strings)."""
  import ast
  axes = {}
  for spec in specs:
    key, sep, values = spec.partition("=")
    if not sep or not key.strip() or not values.strip():
      raise ConfigError(f"--grid {spec!r}: expected KEY=VALUE1,VALUE2,...")
    parsed = []
    for v in _split_values(values):
      try:
        parsed.append(ast.literal_eval(v))
      except (ValueError, SyntaxError):
        parsed.append(v)
    axes[key.strip()] = parsed
  return axes


def sweep_command(definition: str | None, seq_dirs: Sequence[str], out: str, *,
                  workdir: str | None = None, configs: Sequence[str] = (),
                  grid: Sequence[str] = (), overrides: Sequence[str] = (),
                  kitti_root: str | None = None, kitti_seqs: str = "val", three_d: bool = False,
                  folds: str | None = None, metric: str | None = None,
                  reference: str | None = None, data_root: str | None = None,
                  workers: int = 1, ray: str | None = None, pin: bool = True,
                  compile_cache=True, progress: bool = True) -> dict:
  """``mot-jax sweep``: a definition file, or a grid given on the command line (``configs``
  crossed with the ``grid`` axes, each entry with ``overrides``) over ``seq_dirs`` or KITTI
  sequences; ``folds``, ``metric`` and ``reference`` replace the definition's. Prints the
  tables and where they were written."""
  from mot_jax.sweep.spec import grid as make_grid
  from mot_jax.sweep.spec import load_sweep
  changes = {}
  if folds is not None:
    changes["folds"] = int(folds) if folds.isdigit() else folds
  if metric is not None:
    changes["metric"] = metric
  if reference is not None:
    changes["reference"] = reference
  if definition is not None:
    if configs or grid or overrides or seq_dirs or kitti_root:
      raise ConfigError("give either a sweep definition or --configs/--grid/--set with "
                        "sequences, not both")
    sweep = load_sweep(definition)
  else:
    if not configs:
      configs = ["kalman"]
    axes = grid_axes(grid)
    entries = [e for c in configs for e in make_grid(c, axes, fixed=overrides)]
    if kitti_root:
      if seq_dirs:
        raise ConfigError("give either SEQ_DIRs or --kitti-root, not both")
      kind, seqs = ("kitti3d" if three_d else "kitti2d"), [kitti_seqs]
    else:
      if not seq_dirs:
        raise ConfigError("expected a sweep definition (.py/.json) or SEQ_DIR arguments (or "
                          "--kitti-root)")
      kind, seqs = "mot", [str(Path(s).resolve()) for s in seq_dirs]
    report = (("sAMOTA", "car.sAMOTA", "pedestrian.sAMOTA", "cyclist.sAMOTA") if kind ==
              "kitti3d" else ("HOTA", "IDF1", "MOTA", "IDsw"))
    sweep = Sweep(name="cli", entries=tuple(entries), kind=kind, sequences=tuple(seqs),
                  kitti_root=str(Path(kitti_root).resolve()) if kitti_root else "KITTI",
                  report=report, metric="sAMOTA" if kind == "kitti3d" else "HOTA")
  if changes:
    sweep = dataclasses.replace(sweep, **changes)
  work = Path(workdir) if workdir else Path(out) / "cache"
  summary = run_sweep(sweep, work, out, data_root=data_root, workers=workers, ray=ray,
                      pin=pin, compile_cache=compile_cache, progress=progress)
  print(tables.markdown(summary))
  plot = ", sweep.png" if summary["plot"] else ""
  print(f"wrote {Path(out) / 'sweep.md'}, sweep.json{plot} ({summary['seconds']:.1f} s on "
        f"{summary['backend']}; cache {work})")
  return summary
