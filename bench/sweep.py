"""Sweeps: the grid of a sweep file run over a process pool or a Dask cluster, resumably.

Layout of a sweep folder ``DIR``::

    DIR/sweep.json              what was asked: name, source, base, grid, every point's hash
                                and tracker (``bench.plugins.tracker_label``; so has each record)
    DIR/runs/<motion kind>-<hash>/  each run's own folder (everything ``voxbench run`` writes)
    DIR/results/<hash>.json     each run's record, written atomically when the run ends
    DIR/results.parquet         one row per finished run: point, seed, grid values, scalar metrics,
                                status, and per grid point over its seeds the mean, standard
                                deviation, count and 95 % bootstrap interval of each summary
                                metric (``<metric>_mean``, ``_std``, ``_n``, ``_ci_lo``, ``_ci_hi``;
                                ``bench.judge.stats``), the same on every row of the point

A run is named by the hash of its fully resolved scenario, so a resumed sweep
(``resume=True``) runs only the points that have no record yet, and nothing is
duplicated however the previous attempt stopped (Ctrl-C, kill -9): a record is renamed
into place only once complete. A run that raises is recorded as ``failed`` with its error
and the sweep goes on.

Executors: ``local`` is a process pool of spawned processes (Dr.Jit's LLVM threads and
forked processes do not mix); ``dask`` runs the same task function on
``dask.distributed`` workers: a ``LocalCluster`` when no scheduler address is given, or
the cluster at ``scheduler`` (its workers must see ``DIR`` on a shared file system).
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import time
import tomllib
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import pandas as pd

from bench.errors import InputError
from bench.fileio import atomic_path, jsonable, read_parquet, write_json_atomic
from bench.judge.metrics import scalar_metrics
from bench.judge.stats import summary_columns
from bench.progress import Progress, report
# the sweep folder's layout is bench.run_folder's; re-exported here for the sweep's users
from bench.run_folder import (RESULTS_COLUMNS, RESULTS_DIR, RESULTS_TABLE, SWEEP_MANIFEST, check_figures, format_value,
                              read_manifest, read_records, safe_name)
from bench.plugins import tracker_label
from bench.runner import retrack_run, run_scenario
from bench.sensing.llvm import prepare_environment
from bench.scenario import load_scenario, scenario_from_dict, scenario_hash, scenario_to_toml

__all__ = ["SweepTask", "plan_sweep", "run_sweep", "execute_task", "read_records", "read_manifest",
           "retrack_sweep", "results_table", "point_label", "format_value", "SWEEP_MANIFEST",
           "RESULTS_DIR", "RESULTS_TABLE", "default_sweep_dir"]

#: run_fn(scenario, out_dir) -> metrics dict; must be picklable (a module-level function)
RunFn = Callable[..., Mapping[str, Any]]


def point_label(point: Mapping[str, Any]) -> str:
    """Returns the grid point as ``key=value,key=value`` (the run's name in tables and the gate)."""
    return ",".join(f"{k}={format_value(v)}" for k, v in point.items())


def default_sweep_dir(sweep) -> Path:
    """Returns ``reports/sweeps/<sweep name made safe>`` (``bench.run_folder.safe_name``)."""
    return Path("reports") / "sweeps" / safe_name(sweep.name)


@dataclass(frozen=True)
class SweepTask:
    """One run of a grid point with one seed: its resolved scenario (as TOML text) and where
    it goes. ``point`` is the grid point's label (what its seeds share), ``label`` the run's
    (the point's, with ``,seed=N`` when the sweep has several seeds)."""

    hash: str
    label: str
    grid: dict
    scenario_toml: str
    run_dir: str          # relative to the sweep folder
    out_dir: str          # the sweep folder (absolute)
    point: str = ""
    seed: int = 0
    #: the tracker's name (``bench.plugins.tracker_label``: impl and non-default [tracker] keys)
    tracker: str = ""

    @property
    def result_path(self) -> Path:
        return Path(self.out_dir) / RESULTS_DIR / f"{self.hash}.json"


def plan_sweep(sweep, out_dir) -> list[SweepTask]:
    """Returns one task per grid point; raises InputError when two points resolve to the
    same scenario (the grid has a key that changes nothing)."""
    out_dir = Path(out_dir).resolve()
    tasks, seen = [], {}
    for point, seed, scen in sweep.runs():
        h = scenario_hash(scen)
        plabel = point_label(point)
        label = plabel if sweep.seeds == 1 else f"{plabel},seed={seed}"
        if h in seen:
            raise InputError(f"grid points {seen[h]!r} and {label!r} resolve to the same scenario "
                             f"({sweep.source})")
        seen[h] = label
        tasks.append(SweepTask(hash=h, label=label, grid=dict(point), scenario_toml=scenario_to_toml(scen),
                               run_dir=f"runs/{scen.motion.kind}-{h}", out_dir=str(out_dir), point=plabel, seed=seed,
                               tracker=tracker_label(scen.tracker)))
    return tasks


def _default_run_fn(scenario, out_dir, figures: str = "all"):
    return run_scenario(scenario, out_dir, figures=figures)


def execute_task(task: SweepTask, run_fn: Optional[RunFn] = None) -> dict:
    """Runs one task and returns its record, written atomically to task.result_path.

    Any exception of the run is caught and recorded (status ``failed``, the error's one
    line and its traceback); KeyboardInterrupt and SystemExit are not, so an interrupted
    run leaves no record and is run again by a resume.
    """
    fn = run_fn or _default_run_fn
    run_dir = Path(task.out_dir) / task.run_dir
    t0 = time.perf_counter()
    record = {"hash": task.hash, "label": task.label, "point": task.point, "seed": task.seed, "grid": task.grid,
              "tracker": task.tracker,
              "run_dir": task.run_dir, "status": "ok", "error": None, "traceback": None, "metrics": None}
    try:
        scen = scenario_from_dict(tomllib.loads(task.scenario_toml), f"{task.run_dir}/scenario.toml")
        record["metrics"] = jsonable(dict(fn(scen, run_dir)))
    except Exception as e:        # noqa: BLE001 - a failed run is a result, not a crash
        record["status"] = "failed"
        record["error"] = f"{type(e).__name__}: {e}".splitlines()[0][:500]
        record["traceback"] = traceback.format_exc()
    record["wall_s"] = round(time.perf_counter() - t0, 3)
    write_json_atomic(task.result_path, record)
    return record


def results_table(records, grid_keys):
    """Returns a DataFrame with one row per record: label, point, seed, hash, status, error,
    run_dir, each grid key, each scalar metric (``bench.judge.metrics.scalar_metrics``) and the
    point's summary over its ok seeds (``bench.judge.stats.summary_columns``)."""
    rows, groups = [], {}
    for rec in records:
        point = rec.get("point") or rec["label"]
        row = {"label": rec["label"], "point": point, "seed": rec.get("seed"), "hash": rec["hash"],
               "status": rec["status"], "error": rec.get("error") or "", "run_dir": rec["run_dir"],
               "wall_s": rec.get("wall_s")}
        for k in grid_keys:
            v = rec["grid"].get(k)
            row[k] = v if isinstance(v, (int, float, str, bool)) or v is None else json.dumps(v, sort_keys=True)
        flat = scalar_metrics(rec["metrics"] or {})
        row.update(flat)
        groups.setdefault(point, [])
        if rec["status"] == "ok":
            groups[point].append(flat)
        rows.append(row)
    summary = summary_columns(groups)
    for row in rows:
        row.update(summary[row["point"]])
    return pd.DataFrame(rows)


def _write_table(out_dir: Path, tasks, records) -> None:
    grid_keys = list(tasks[0].grid) if tasks else []
    order = [records[t.hash] for t in tasks if t.hash in records]
    df = results_table(order, grid_keys)
    with atomic_path(out_dir / RESULTS_TABLE) as tmp:
        df.to_parquet(tmp, index=False)


def _manifest(sweep, tasks) -> dict:
    return {"format": "voxbench-sweep/1", "name": sweep.name, "source": str(sweep.source),
            "base": str(sweep.base), "grid": {k: list(v) for k, v in sweep.grid.items()}, "seeds": sweep.seeds,
            "points": _manifest_points(tasks)}


def _manifest_points(tasks) -> list[dict]:
    """Returns the manifest's ``points``: each task's hash, labels, seed, grid values, run folder, tracker."""
    return [{"hash": t.hash, "label": t.label, "point": t.point, "seed": t.seed, "grid": t.grid,
             "run_dir": t.run_dir, "tracker": t.tracker} for t in tasks]


def _check_workers(workers: int | None) -> None:
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")


def _init_local_worker(threads: int) -> None:
    # Each process gets its share of the cores for Dr.Jit's thread pool.
    prepare_environment()   # the libLLVM Dr.Jit loads is chosen before it is imported (bench.sensing.llvm)
    try:
        import drjit       # here, not at the top: only the workers render, and drjit is slow to import
        drjit.set_thread_count(threads)
    except Exception:   # noqa: BLE001 - drjit missing or already configured: keep its default
        pass


def run_sweep(sweep, out_dir, *, executor: str = "local", workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, retry_failed: bool = False,
              progress: Optional[Progress] = None, run_fn: Optional[RunFn] = None, figures: str = "summary"):
    """Runs every missing point of sweep into out_dir; returns the results DataFrame.

    figures : each run's report figures (all, summary, none; ``bench.runner.run_scenario``),
    summary by default: ``voxbench report DIR/runs/<run>`` draws the rest later. It is used
    by the default run_fn only.

    resume : continue a sweep folder that already has records (else such a folder is an
    error, so that nothing is mixed up by accident); retry_failed : also rerun the points
    recorded as failed. progress("sweep", done, total) is called as runs finish.
    """
    if executor not in ("local", "dask"):
        raise InputError(f"--executor must be local or dask, got {executor!r}")
    check_figures(figures)
    if run_fn is None:
        run_fn = functools.partial(_default_run_fn, figures=figures)       # picklable
    _check_workers(workers)
    out_dir = Path(out_dir).resolve()
    tasks = plan_sweep(sweep, out_dir)
    records = read_records(out_dir)
    manifest_path = out_dir / SWEEP_MANIFEST
    if records and not resume:
        raise InputError(f"{out_dir} already holds {len(records)} run results; pass --resume to continue "
                         f"that sweep or choose another --out")
    if manifest_path.exists() and resume:
        old = read_manifest(out_dir)
        if old.get("name") != sweep.name:
            raise InputError(f"{out_dir} holds sweep {old.get('name')!r}, not {sweep.name!r}; choose another --out")
    write_json_atomic(manifest_path, _manifest(sweep, tasks))
    return _execute(tasks, records, out_dir, executor=executor, workers=workers, scheduler=scheduler,
                    retry_failed=retry_failed, progress=progress, run_fn=run_fn)


def _execute(tasks, records, out_dir: Path, *, executor, workers, scheduler, retry_failed, progress, run_fn):
    """Runs the tasks that have no record (or a failed one, with retry_failed) and returns the
    results table (``run_sweep``, ``retrack_sweep``)."""
    known = {t.hash for t in tasks}
    records = {h: r for h, r in records.items() if h in known}
    todo = [t for t in tasks if t.hash not in records or (retry_failed and records[t.hash]["status"] != "ok")]
    total, done = len(tasks), len(tasks) - len(todo)
    report(progress, "sweep", done, total)
    _write_table(out_dir, tasks, records)
    if not todo:
        return _read_table(out_dir)
    n = workers or min(len(todo), os.cpu_count() or 1)

    def finished(rec):
        nonlocal done
        records[rec["hash"]] = rec
        done += 1
        _write_table(out_dir, tasks, records)
        report(progress, "sweep", done, total)

    if executor == "local":
        _run_local(todo, n, run_fn, finished)
    else:
        _run_dask(todo, n, scheduler, run_fn, finished)
    return _read_table(out_dir)


def _retrack_fn(scenario, run_dir, *, source: str, sets: tuple, figures: str):
    # a sweep task's run_fn (picklable): the source run is the one of the same name in the source sweep
    return retrack_run(Path(source) / "runs" / Path(run_dir).name, run_dir, list(sets), figures=figures)


def retrack_sweep(source_dir, out_dir, sets: list[str], *, executor: str = "local", workers: int | None = None,
                  scheduler: str | None = None, resume: bool = False, progress: Optional[Progress] = None,
                  figures: str = "summary"):
    """Runs the tracker again on every finished run of the sweep folder source_dir (its voxels;
    ``bench.runner.retrack_run``) with ``[tracker]`` changed by ``sets``, into the sweep folder
    out_dir: the same points, seeds and run names, so that the two tables compare row by row,
    and none of the world or the rendering is run again. Returns the results DataFrame; its
    manifest names the source (``retracked_from``) and the changes (``sets``). A run the source
    did not finish is left out."""
    check_figures(figures)
    _check_workers(workers)
    src = Path(source_dir).resolve()
    man = read_manifest(src)
    done_src = {h for h, r in read_records(src).items() if r["status"] == "ok"}
    out_dir = Path(out_dir).resolve()
    if out_dir == src:
        raise InputError(f"--out must be another folder than the sweep re-tracked ({src})")
    records = read_records(out_dir)
    if records and not resume:
        raise InputError(f"{out_dir} already holds {len(records)} run results; pass --resume to continue "
                         f"that re-tracking or choose another --out")
    tasks = []
    for pt in man["points"]:
        if pt["hash"] not in done_src:
            continue
        run_src = src / pt["run_dir"]
        scen = load_scenario(run_src / "scenario.toml", list(sets))
        tasks.append(SweepTask(hash=pt["hash"], label=pt["label"], grid=pt["grid"], scenario_toml=scenario_to_toml(scen),
                               run_dir=pt["run_dir"], out_dir=str(out_dir), point=pt.get("point", pt["label"]),
                               seed=pt.get("seed", 0), tracker=tracker_label(scen.tracker)))
    if not tasks:
        raise InputError(f"{src} holds no finished run to re-track")
    manifest = dict(man, retracked_from=str(src), sets=list(sets), points=_manifest_points(tasks))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / SWEEP_MANIFEST, manifest)
    run_fn = functools.partial(_retrack_fn, source=str(src), sets=tuple(sets), figures=figures)
    return _execute(tasks, records, out_dir, executor=executor, workers=workers, scheduler=scheduler,
                    retry_failed=True, progress=progress, run_fn=run_fn)


def _read_table(out_dir: Path):
    return read_parquet(Path(out_dir) / RESULTS_TABLE, "results table", RESULTS_COLUMNS)


def _run_local(todo, n, run_fn, finished) -> None:
    threads = max(1, (os.cpu_count() or 1) // n)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_local_worker,
                             initargs=(threads,)) as pool:
        futs = [pool.submit(execute_task, t, run_fn) for t in todo]
        try:
            for fut in as_completed(futs):
                finished(fut.result())
        except BaseException:
            for f in futs:
                f.cancel()
            raise


def _run_dask(todo, n, scheduler, run_fn, finished) -> None:
    try:       # imported here: dask.distributed takes ~1 s to import and only --executor dask needs it
        from dask.distributed import Client, LocalCluster, as_completed as dask_completed
    except ImportError as e:        # pragma: no cover - dask is a dependency
        raise InputError(f"--executor dask needs dask.distributed: {e}") from None
    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError, TypeError) as e:
                raise InputError(f"cannot reach the Dask scheduler at {scheduler!r}: {e}") from None
        else:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        with client:
            threads = max(1, (os.cpu_count() or 1) // n)
            if cluster is not None:
                client.run(_init_local_worker, threads)
            futs = client.map(execute_task, todo, run_fn=run_fn, pure=False,
                              key=[f"voxbench-run-{t.hash}" for t in todo])
            for fut in dask_completed(futs):
                finished(fut.result())
    finally:
        if cluster is not None:
            cluster.close()
