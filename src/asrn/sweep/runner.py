"""Running a sweep so that no finished work is ever lost.

A sweep directory holds

- ``manifest.json``: the canonical spec, its digest, the package version, the seeds, the number
  of units and (once the sweep has finished) the results table's column types;
- ``units/<uid>.json``: one file per finished unit, written by the driver through a temporary
  file and :func:`os.replace` the moment the unit's result arrives, so a file is either absent
  or complete;
- ``results.csv``: the tidy table, one typed row per unit in canonical order, written when every
  unit has a result.

Workers (a local process pool, or Ray tasks on any machine of a cluster) return plain data to
the driver; only the driver writes, so a cluster needs no shared file system and nothing is
pickled to disk. Resuming (``resume=True``) deletes stray temporary files, keeps every unit that
finished successfully, reruns failed and missing ones, and rebuilds the table from the unit
files: since a unit's numbers depend only on its spec, cell and seed, and the table's order only
on the spec, the table equals an uninterrupted sweep's byte for byte.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn import __version__
from asrn.experiments.registry import get_experiment
from asrn.scheme import read_json, write_json_atomic
from asrn.sweep.spec import RESERVED_COLUMNS, SweepSpec, Unit, canonical_json, describe_changes, parse_spec

MANIFEST_FORMAT = "asrn-sweep"
MANIFEST_VERSION = 1
BACKENDS = ("local", "ray")


class SweepDirError(ValueError):
    """The output directory cannot take this sweep (exists without --resume, different spec...)."""


@dataclass(frozen=True)
class SweepSummary:
    """What one call of :func:`run_sweep` did."""

    total: int
    reused: int
    """Units found finished in the directory and not rerun."""
    ran: int
    failed: int
    """Units whose latest attempt failed (they have a row with status ``failed``)."""
    seconds: float
    table: Path

    @property
    def ok(self) -> bool:
        return self.failed == 0


# --------------------------------------------------------------------------------------------
# One unit (runs in a worker)
# --------------------------------------------------------------------------------------------


def execute_unit(experiment: str, params: dict[str, Any], seed: int, spawn_key: tuple[int, ...]) -> dict[str, Any]:
    """Run one unit and return its record; an exception becomes a ``failed`` record.

    Runs in a worker process: arguments and result are plain data.
    """
    start = time.perf_counter()
    _one_thread_per_unit()
    try:
        exp = get_experiment(experiment)
        # The bare int under seeding="common", so that a unit equals a direct call with its seed.
        seed_arg = np.random.SeedSequence(seed, spawn_key=spawn_key) if spawn_key else seed
        result = _check_result(exp.run(exp.make_params(params), seed_arg), params)
        record = {"status": "ok", "result": result, "error": "", "traceback": ""}
    except Exception as err:  # a unit's failure is data, the sweep goes on
        record = {"status": "failed", "result": {}, "error": _one_line(err), "traceback": traceback.format_exc()}
    record["seconds"] = time.perf_counter() - start
    return record


def _one_thread_per_unit() -> None:
    # A sweep runs one unit per core; a unit that also spread over every core (numba's prange)
    # would oversubscribe the machine. Results do not depend on the thread count.
    if "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # read when numba is first imported
        return
    import numba

    if numba.get_num_threads() != 1:
        numba.set_num_threads(1)


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}".replace("\r", " ").replace("\n", " ").strip()


def _check_result(result: Any, params: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(result, dict):
        raise TypeError(f"experiment returned {type(result).__name__}, expected a dict of scalars")
    out = {}
    for key, value in result.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise TypeError(f"result key {key!r} is not an identifier")
        if isinstance(value, np.generic):
            value = value.item()
        # Experiments often echo their variant or seed; the table has those columns already.
        if key == "seed" or (key in params and value == params[key]):
            continue
        if key in RESERVED_COLUMNS or key in params:
            raise TypeError(f"result key {key!r} clashes with a table column of the same name")
        if not isinstance(value, bool | int | float | str):
            raise TypeError(f"result {key!r} is {type(value).__name__}, expected int, float, bool or str")
        out[key] = value
    return out


# --------------------------------------------------------------------------------------------
# Backends: each yields (unit, record) as units finish, in any order
# --------------------------------------------------------------------------------------------


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _local(experiment: str, units: list[Unit], workers: int) -> Iterator[tuple[Unit, dict[str, Any]]]:
    """Units on a process pool; a worker that dies takes down only the unit it ran.

    When a worker dies (killed, out of memory, a crash in native code) the pool breaks and which
    unit it ran is unknown. The units left are then rerun on a pool of one worker, which runs them
    in submission order: the next break there names its unit exactly, which is recorded as failed,
    and the sweep goes back to all its workers.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # "spawn": workers start clean, with no copy of the driver's threads or locks (numba and
    # BLAS thread pools do not survive a fork reliably).
    ctx = multiprocessing.get_context("spawn")
    remaining = list(units)
    size = workers
    while remaining:
        broken = False
        with ProcessPoolExecutor(max_workers=size, mp_context=ctx) as pool:
            futures = {pool.submit(execute_unit, experiment, u.params, u.seed, u.spawn_key): u for u in remaining}
            try:
                for fut in as_completed(futures):
                    try:
                        record = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        break
                    unit = futures[fut]
                    remaining.remove(unit)
                    yield unit, record
            finally:
                for fut in futures:
                    fut.cancel()
        if not broken:
            return
        if size > 1:
            size = 1
            continue
        culprit = remaining.pop(0)
        error = "worker process died while running this unit (killed, out of memory, or a crash in native code)"
        yield culprit, {"status": "failed", "result": {}, "error": error, "traceback": "", "seconds": 0.0}
        size = workers


def _ray(
    experiment: str, units: list[Unit], workers: int, address: str | None
) -> Iterator[tuple[Unit, dict[str, Any]]]:
    try:
        import ray
    except ImportError as err:
        raise ValueError("--backend ray needs Ray: pip install 'asrn[ray]'") from err

    # No usage reports leave the machine.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    pending: dict[Any, Unit] = {}
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(execute_unit)
        pending = {task.remote(experiment, u.params, u.seed, u.spawn_key): u for u in units}
        while pending:
            # Take every result that is ready (at least one), not one per call: with thousands of
            # small units a call per unit would dominate.
            first, rest = ray.wait(list(pending), num_returns=1)
            more = ray.wait(rest, num_returns=len(rest), timeout=0)[0] if rest else []
            done = first + more
            for ref in done:
                unit = pending.pop(ref)
                try:
                    record = ray.get(ref)
                except Exception as err:  # the worker process died, or the node went away
                    record = {"status": "failed", "result": {}, "error": _one_line(err), "traceback": ""}
                    record["seconds"] = 0.0
                yield unit, record
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# The sweep directory
# --------------------------------------------------------------------------------------------


def _manifest(spec: SweepSpec, n_units: int) -> dict[str, Any]:
    exp = get_experiment(spec.experiment)
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "asrn_version": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "spec": spec.to_dict(),
        "spec_digest": spec.digest(),
        "defaults": exp.defaults(),
        "seeds": list(spec.seeds),
        "n_cells": spec.n_cells,
        "n_units": n_units,
        "columns": None,
    }


def read_manifest(out: Path) -> dict[str, Any]:
    path = Path(out) / "manifest.json"
    if not path.is_file():
        raise SweepDirError(f"{os.fspath(out)!r} is not a sweep directory (no manifest.json)")
    manifest = read_json(path, "manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise SweepDirError(f"{os.fspath(path)!r} is not an asrn sweep manifest")
    return manifest


def _prepare_dir(out: Path, spec: SweepSpec, n_units: int, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise SweepDirError(f"{os.fspath(out)!r} exists and is not a directory")
    has_manifest = (out / "manifest.json").is_file()
    if out.is_dir() and any(out.iterdir()) and not has_manifest:
        raise SweepDirError(f"{os.fspath(out)!r} is not empty and holds no sweep; choose another --out")
    if has_manifest:
        if not resume:
            raise SweepDirError(
                f"{os.fspath(out)!r} already holds a sweep; pass --resume to continue it, or choose another --out"
            )
        old = read_manifest(out)
        changes = describe_changes(old["spec"], spec.to_dict())
        if changes:
            raise SweepDirError(
                f"{os.fspath(out)!r} holds a sweep of a different spec, refusing to resume; changed: "
                + "; ".join(changes)
            )
        if old.get("asrn_version") != __version__:
            print(
                f"warning: this sweep was started with asrn {old.get('asrn_version')}, resuming with {__version__}",
                file=sys.stderr,
            )
        return
    (out / "units").mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "manifest.json", _manifest(spec, n_units))


def _clean_temporaries(units_dir: Path) -> int:
    # A worker killed mid-write leaves ".<name>.tmp<pid>" behind; os.replace never ran for it,
    # so the unit counts as not finished.
    removed = 0
    for tmp in units_dir.glob(".*.tmp*"):
        tmp.unlink(missing_ok=True)
        removed += 1
    return removed


def _load_finished(units_dir: Path, units: list[Unit], experiment: str) -> dict[str, dict[str, Any]]:
    records = {}
    for unit in units:
        path = units_dir / f"{unit.uid}.json"
        if not path.is_file():
            continue
        try:
            record = read_json(path, "unit")
        except ValueError:
            path.unlink()  # unreadable: rerun it
            continue
        if (
            isinstance(record, dict)
            and record.get("uid") == unit.uid
            and record.get("experiment") == experiment
            and record.get("seed") == unit.seed
            and canonical_json(record.get("params")) == canonical_json(unit.params)
        ):
            records[unit.uid] = record
    return records


def _write_unit(path: Path, record: dict[str, Any]) -> None:
    # Temporary file + os.replace: a killed driver leaves either no file or a complete one. No
    # fsync (it would cost more than a small unit's run): after a power cut a unit file may be
    # empty, which _load_finished finds unreadable, deletes and reruns.
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(record, fh, indent=1)
    os.replace(tmp, path)


def _unit_record(experiment: str, unit: Unit, outcome: dict[str, Any]) -> dict[str, Any]:
    return {
        "uid": unit.uid,
        "experiment": experiment,
        "cell": unit.cell,
        "seed": unit.seed,
        "spawn_key": list(unit.spawn_key),
        "params": unit.params,
        "status": outcome["status"],
        "result": outcome["result"],
        "error": outcome["error"],
        "traceback": outcome.get("traceback", ""),
        "seconds": outcome.get("seconds", 0.0),
        "asrn_version": __version__,
    }


# --------------------------------------------------------------------------------------------
# The tidy table
# --------------------------------------------------------------------------------------------


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    return "str"


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        # repr round-trips a float exactly, so the table is as precise as the unit file.
        return repr(value)
    return str(value)


def build_table(spec: SweepSpec, units: list[Unit], records: dict[str, dict[str, Any]]) -> tuple[str, dict[str, str]]:
    """The CSV text of the results table and its column types (``int|float|bool|str``)."""
    exp = get_experiment(spec.experiment)
    types = {"unit": "str", "cell": "int", "seed": "int", "status": "str"}
    ptypes = exp.param_types()
    for key in spec.grid:
        types[key] = ptypes[key].__name__
    metric_types: dict[str, set[str]] = {}
    for unit in units:
        for key, value in records[unit.uid]["result"].items():
            metric_types.setdefault(key, set()).add(_type_name(value))
    for key, seen in metric_types.items():
        types[key] = seen.pop() if len(seen) == 1 else ("float" if seen <= {"int", "float"} else "str")
    types["error"] = "str"
    columns = list(types)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for unit in units:
        rec = records[unit.uid]
        row = {"unit": unit.uid, "cell": unit.cell, "seed": unit.seed, "status": rec["status"], "error": rec["error"]}
        row.update({k: unit.params[k] for k in spec.grid})
        for key, value in rec["result"].items():
            row[key] = float(value) if types[key] == "float" and not isinstance(value, bool) else value
        writer.writerow([_format(row.get(c)) for c in columns])
    return buf.getvalue(), types


def _parse(text: str, tp: str) -> Any:
    if text == "":
        return None
    if tp == "int":
        return int(text)
    if tp == "float":
        return float(text)
    if tp == "bool":
        return text == "true"
    return text


def read_results(out: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """The rows of ``out/results.csv`` with typed values (``None`` where empty), and the types."""
    out = Path(out)
    manifest = read_manifest(out)
    types = manifest.get("columns")
    if not types or not (out / "results.csv").is_file():
        raise SweepDirError(f"{os.fspath(out)!r} has no results table yet; finish the sweep with --resume")
    with open(out / "results.csv", newline="", encoding="utf-8") as fh:
        rows = [{k: _parse(v, types.get(k, "str")) for k, v in row.items()} for row in csv.DictReader(fh)]
    return rows, types


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


# --------------------------------------------------------------------------------------------
# The driver
# --------------------------------------------------------------------------------------------


def run_sweep(
    spec: SweepSpec | dict[str, Any],
    out: str | os.PathLike[str],
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> SweepSummary:
    """Run every unit of ``spec`` not yet finished in ``out`` and write the results table.

    ``workers``: processes (local) or CPUs of a local Ray cluster; default all cores. ``address``
    joins an existing Ray cluster instead (``workers`` is then ignored). A Ray session already
    initialised in this process is used as it is.
    """
    if not isinstance(spec, SweepSpec):
        spec = parse_spec(spec)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address is for --backend ray")
    start = time.perf_counter()
    out = Path(out)
    units = spec.units()
    _prepare_dir(out, spec, len(units), resume)
    lock = _lock(out)
    try:
        return _run_locked(spec, out, units, workers, backend, address, progress, start)
    finally:
        lock.close()


def _lock(out: Path):
    """Hold an exclusive lock on ``out`` until the returned file is closed (or the process dies)."""
    fh = open(out / ".lock", "a")  # held open for the whole sweep
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no protection against two drivers
        return fh
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        fh.close()
        raise SweepDirError(f"another sweep is running in {os.fspath(out)!r}") from err
    return fh


def _run_locked(
    spec: SweepSpec,
    out: Path,
    units: list[Unit],
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
    start: float,
) -> SweepSummary:
    units_dir = out / "units"
    units_dir.mkdir(exist_ok=True)
    _clean_temporaries(units_dir)
    records = _load_finished(units_dir, units, spec.experiment)
    reused = {uid for uid, rec in records.items() if rec["status"] == "ok"}
    todo = [u for u in units if u.uid not in reused]

    failed = 0
    if todo:
        # A table from an earlier pass would no longer describe the unit files.
        (out / "results.csv").unlink(missing_ok=True)
        if backend == "local":
            runner = _local(spec.experiment, todo, min(workers, len(todo)))
        else:
            runner = _ray(spec.experiment, todo, workers, address)
        bar = _progress(len(units), len(reused), progress, spec)
        try:
            for unit, outcome in runner:
                record = _unit_record(spec.experiment, unit, outcome)
                _write_unit(units_dir / f"{unit.uid}.json", record)
                records[unit.uid] = record
                if record["status"] != "ok":
                    failed += 1
                    bar.write(f"unit {unit.uid} failed: {record['error']}")
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
        finally:
            runner.close()
            bar.close()

    text, types = build_table(spec, units, records)
    _write_text_atomic(out / "results.csv", text)
    manifest = read_manifest(out)
    manifest["columns"] = types
    write_json_atomic(out / "manifest.json", manifest)
    n_failed = sum(1 for u in units if records[u.uid]["status"] != "ok")
    return SweepSummary(len(units), len(reused), len(todo), n_failed, time.perf_counter() - start, out / "results.csv")


def _progress(total: int, done: int, enabled: bool, spec: SweepSpec):
    from tqdm import tqdm

    label = spec.name or spec.experiment
    return tqdm(
        total=total,
        initial=done,
        desc=f"sweep {label}",
        unit="unit",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def summary_line(summary: SweepSummary) -> str:
    rate = summary.ran / summary.seconds if summary.seconds > 0 and summary.ran else math.nan
    return (
        f"{summary.total} units: {summary.reused} already finished, {summary.ran} run"
        f" ({rate:.2f}/s), {summary.failed} failed; {summary.seconds:.1f} s; table {os.fspath(summary.table)}"
    )
