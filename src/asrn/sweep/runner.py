"""Running a sweep so that no finished work is ever lost.

A sweep directory holds

- ``manifest.json``: the canonical spec, its digest, the package version, the seeds, the number
  of units and (once the sweep has finished) the results table's column types;
- ``units/<uid>.json``: one file per finished unit, written by the driver through a temporary
  file and :func:`os.replace` the moment the unit's result arrives, so a file is either absent
  or complete;
- ``results.csv``: the tidy table, one typed row per unit in canonical order, written when every
  unit has a result; the manifest then records its SHA-256 and row count, and a table that does
  not match them is refused as damaged.

Each unit file carries its unit's and its spec's identity and a SHA-256 of its content; on
resume a file that fails any check (unreadable, edited, truncated, from another spec) counts as
missing and its unit is rerun. The directory is an :class:`asrn._io.OutputDir`: asrn touches
only the files it wrote there.

Workers (a local process pool, or Ray tasks on any machine of a cluster) return plain data to
the driver; only the driver writes, so a cluster needs no shared file system and nothing is
pickled to disk. Resuming (``resume=True``) deletes stray temporary files, keeps every unit that
finished successfully, reruns failed and missing ones, and rebuilds the table from the unit
files: since a unit's numbers depend only on its spec, cell and seed, and the table's order only
on the spec, the table equals an uninterrupted sweep's byte for byte.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import io
import json
import math
import os
import signal
import stat
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn import __version__
from asrn._io import (
    LOCK_NAME,
    DirBusyError,
    DirLock,
    OutputDir,
    UsageError,
    clean_terminal,
    csv_text,
    csv_untext,
    read_json,
)
from asrn._validate import check_memory
from asrn.experiments.registry import get_experiment
from asrn.sweep import _reaper
from asrn.sweep.spec import RESERVED_COLUMNS, SweepSpec, Unit, canonical_json, describe_changes, parse_spec

MANIFEST_FORMAT = "asrn-sweep"
MANIFEST_VERSION = 1
BACKENDS = ("local", "ray")
WORKER_BYTES = 100 * 2**20
"""Memory of one worker process before its unit allocates anything (Python, numpy, numba)."""


class SweepDirError(UsageError, ValueError):
    """The output directory cannot take this sweep (exists without --resume, different spec...)."""


class SweepWriteError(RuntimeError):
    """Writing the sweep directory failed mid-run (disk full, say); finished units are kept."""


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


def execute_unit(
    experiment: str, params: dict[str, Any], seed: int, spawn_key: tuple[int, ...], workdir: str | None = None
) -> dict[str, Any]:
    """Run one unit and return its record; an exception becomes a ``failed`` record.

    Runs in a worker process: arguments and result are plain data. ``workdir`` is the sweep's
    directory, handed to an experiment that keeps files of its own (``Experiment.workdir``).
    """
    start = time.perf_counter()
    _one_thread_per_unit()
    try:
        exp = get_experiment(experiment)
        # The bare int under seeding="common", so that a unit equals a direct call with its seed.
        seed_arg = np.random.SeedSequence(seed, spawn_key=spawn_key) if spawn_key else seed
        extra = (workdir,) if exp.workdir else ()
        result = _check_result(exp.run(exp.make_params(params), seed_arg, *extra), params)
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


def _die_with_parent(parent: int) -> None:
    """Worker initializer: end this process within a second of the driver's death, by any signal.

    On Linux the kernel sends SIGKILL when the parent dies (``PR_SET_PDEATHSIG``); everywhere a
    daemon thread polls the parent's pid as well (a worker whose parent died is re-parented, so
    ``getppid`` changes). Without this a worker blocked on its task pipe outlives a killed
    driver forever.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the driver died before the line above ran
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="asrn-parent-watchdog", daemon=True).start()


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _local(
    experiment: str, units: list[Unit], workers: int, workdir: str | None = None
) -> Iterator[tuple[Unit, dict[str, Any]]]:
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
        pool = ProcessPoolExecutor(
            max_workers=size, mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),)
        )
        finished = False
        try:
            futures = {
                pool.submit(execute_unit, experiment, u.params, u.seed, u.spawn_key, workdir): u for u in remaining
            }
            for fut in as_completed(futures):
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    broken = True
                    break
                unit = futures[fut]
                remaining.remove(unit)
                yield unit, record
            finished = True
        finally:
            _close_pool(pool, wait=finished or broken)
        if not broken:
            return
        if size > 1:
            size = 1
            continue
        culprit = remaining.pop(0)
        error = "worker process died while running this unit (killed, out of memory, or a crash in native code)"
        yield culprit, {"status": "failed", "result": {}, "error": error, "traceback": "", "seconds": 0.0}
        size = workers


def _close_pool(pool: Any, wait: bool) -> None:
    """Shut the pool down; when the sweep stops early (an error, Ctrl-C), end its workers now
    instead of waiting for the units they are running."""
    if wait:
        pool.shutdown(wait=True)
        return
    processes = list(getattr(pool, "_processes", {}).values())  # private, but the only handle
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)


def _ray(
    experiment: str, units: list[Unit], workers: int, address: str | None, workdir: str | None = None
) -> Iterator[tuple[Unit, dict[str, Any]]]:
    try:
        import ray
    except ImportError as err:
        raise ValueError("--backend ray needs Ray: pip install 'asrn[ray]'") from err

    # No usage reports leave the machine.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    reaper = None
    pending: dict[Any, Unit] = {}
    if not ray.is_initialized():
        reaper = _ray_init(ray, address, workers)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(execute_unit)
        pending = {task.remote(experiment, u.params, u.seed, u.spawn_key, workdir): u for u in units}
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
        _reaper.stop(reaper)


RAY_CONNECT_TIMEOUT = 60.0
"""Seconds to wait for ``ray.init`` to join a cluster before giving up with a message."""


def check_address(address: str | None) -> None:
    """Refuse at once a ``HOST:PORT`` where nothing listens (``ray.init`` would retry for minutes)."""
    if not address or address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    try:
        import socket

        socket.create_connection((host or "127.0.0.1", int(port)), timeout=10).close()
    except (OSError, ValueError) as err:
        raise SweepDirError(
            f"--address {clean_terminal(address)}: no Ray cluster answers there "
            f"({getattr(err, 'strerror', None) or clean_terminal(err)}); start one with `ray start --head`, "
            "or leave --address out for a local one"
        ) from None


def _ray_init(ray: Any, address: str | None, workers: int) -> Any:
    """Start a local cluster whose processes die with this one (returns the watchdog that sees to
    it, :mod:`asrn.sweep._reaper`), or join one, failing with a message instead of hanging when
    the address does not answer."""
    if not address:
        reaper = _reaper.start()
        try:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        except BaseException:
            _reaper.stop(reaper)
            raise
        return reaper
    shown = clean_terminal(address)
    check_address(address)
    outcome: dict[str, BaseException | None] = {}

    def connect() -> None:
        try:
            ray.init(address=address, log_to_driver=False)
            outcome["error"] = None
        except BaseException as err:  # reported by the caller's thread
            outcome["error"] = err

    thread = threading.Thread(target=connect, name="asrn-ray-connect", daemon=True)
    thread.start()
    thread.join(RAY_CONNECT_TIMEOUT)
    if "error" not in outcome:
        raise SweepDirError(f"--address {shown}: the Ray cluster did not answer within {RAY_CONNECT_TIMEOUT:g} s")
    if outcome["error"] is not None:
        err = outcome["error"]
        raise SweepDirError(f"--address {shown}: cannot join the Ray cluster: {clean_terminal(err)}") from None
    return None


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
        "results": None,
    }


def read_manifest(out: str | os.PathLike[str]) -> dict[str, Any]:
    """The checked manifest of the sweep directory ``out`` (:class:`SweepDirError` if damaged)."""
    path = Path(out) / "manifest.json"
    st = _lstat(path)
    if st is None or not stat.S_ISREG(st.st_mode):
        raise SweepDirError(f"{os.fspath(out)!r} is not a sweep directory (no manifest.json)")
    try:
        manifest = read_json(path, "manifest")
    except ValueError as err:
        raise SweepDirError(str(err)) from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise SweepDirError(f"{os.fspath(path)!r} is not an asrn sweep manifest")
    if manifest.get("format_version") != MANIFEST_VERSION:
        raise SweepDirError(
            f"{os.fspath(path)!r} has format_version {_short(manifest.get('format_version'))}; "
            f"this asrn reads version {MANIFEST_VERSION}"
        )
    problem = _manifest_problem(manifest)
    if problem:
        raise SweepDirError(f"{os.fspath(path)!r} is damaged: {problem}")
    return manifest


_MANIFEST_TYPES = {"spec": dict, "spec_digest": str, "asrn_version": str, "n_cells": int, "n_units": int}
_SPEC_TYPES = {"experiment": str, "name": str, "description": str, "seeding": str, "params": dict, "grid": dict}
_COLUMN_TYPES = ("int", "float", "bool", "str")
_FIXED_COLUMNS = {"unit": "str", "cell": "int", "seed": "int", "status": "str", "error": "str"}


def _manifest_problem(m: dict[str, Any]) -> str:
    """What is wrong with a manifest's structure, or ``""``."""
    for key, tp in _MANIFEST_TYPES.items():
        if not isinstance(m.get(key), tp) or isinstance(m.get(key), bool):
            return f"{key} is missing or not a {tp.__name__}"
    spec = m["spec"]
    for key, tp in _SPEC_TYPES.items():
        if not isinstance(spec.get(key), tp):
            return f"spec.{key} is missing or not a {tp.__name__}"
    seeds = spec.get("seeds")
    if not isinstance(seeds, list) or not seeds or not all(_is_int(s) for s in seeds):
        return "spec.seeds is not a list of integers"
    if not all(isinstance(v, list) and v for v in spec["grid"].values()):
        return "spec.grid holds an axis that is not a list of values"
    try:
        digest = hashlib.sha256(canonical_json(spec).encode()).hexdigest()
    except (TypeError, ValueError):
        return "the spec holds values JSON cannot hold"
    if digest != m["spec_digest"]:
        return "the spec does not match spec_digest (edited?)"
    if m["n_cells"] != math.prod(len(v) for v in spec["grid"].values()) or m["n_units"] != m["n_cells"] * len(seeds):
        return "n_cells or n_units disagrees with the spec"
    columns = m.get("columns")
    if columns is not None and not (
        isinstance(columns, dict) and all(isinstance(k, str) and v in _COLUMN_TYPES for k, v in columns.items())
    ):
        return "columns is not a mapping of column names to int, float, bool or str"
    if columns is not None:
        required = {**_FIXED_COLUMNS, **{k: columns.get(k) for k in spec["grid"] if k in columns}}
        if any(columns.get(k) != tp for k, tp in required.items()) or not set(spec["grid"]) <= set(columns):
            return "columns lacks the table's fixed columns (unit, cell, seed, status, error) or a grid key"
    results = m.get("results")
    if results is not None and not (
        isinstance(results, dict) and isinstance(results.get("sha256"), str) and _is_int(results.get("rows"))
    ):
        return "results is not a mapping with sha256 and rows"
    return ""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _short(value: Any, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return path.lstat()
    except (FileNotFoundError, NotADirectoryError):
        return None


def check_out_dir(out: str | os.PathLike[str] | None, spec: SweepSpec, resume: bool) -> bool:
    """Check, writing nothing, that ``out`` can take this sweep; ``True`` when it holds one to resume."""
    if out is None or os.fspath(out).strip() == "":
        raise SweepDirError("--out: empty path; name the sweep directory")
    path = Path(out)
    shown = repr(os.fspath(out))
    if path.exists() and not path.is_dir():
        raise SweepDirError(f"{shown} exists and is not a directory")
    if _lstat(path / "manifest.json") is not None:
        if not resume:
            raise SweepDirError(f"{shown} already holds a sweep; pass --resume to continue it, or choose another --out")
        old = read_manifest(path)
        changes = describe_changes(old["spec"], spec.to_dict())
        if changes:
            raise SweepDirError(
                f"{shown} holds a sweep of a different spec, refusing to resume; changed: " + "; ".join(changes)
            )
        return True
    if path.is_dir() and any(p.name != LOCK_NAME for p in path.iterdir()):
        raise SweepDirError(f"{shown} is not empty and holds no sweep; choose another --out")
    return False


_SWEEP_FILES = ("manifest.json", "results.csv", ".lock")
"""What a sweep directory of an earlier version holds beside its units (``.lock``: its lock file)."""


def _prepare_dir(out: Path, spec: SweepSpec, n_units: int, resume: bool) -> OutputDir:
    if check_out_dir(out, spec, resume):
        old = read_manifest(out)
        if old.get("asrn_version") != __version__:
            print(
                f"warning: this sweep was started with asrn {clean_terminal(old['asrn_version'])}, "
                f"resuming with {__version__}",
                file=sys.stderr,
            )
        owner = OutputDir(out, force=True)
        if _lstat(out / ".asrn-written.json") is None:
            # A sweep directory from before asrn kept its list of written files: the manifest
            # is asrn's, and so are the table and the lock beside it.
            owner.record(*(name for name in _SWEEP_FILES if (out / name).is_file()))
        owner.own_tree("units")
        return owner
    owner = OutputDir(out)
    owner.write_json("manifest.json", _manifest(spec, n_units))  # first: it marks the folder a sweep's
    owner.own_tree("units")
    return owner


def _clean_temporaries(units_dir: Path) -> int:
    # A worker killed mid-write leaves ".<name>.tmp<pid>" behind; os.replace never ran for it,
    # so the unit counts as not finished.
    removed = 0
    for tmp in units_dir.glob(".*.tmp*"):
        if tmp.is_file() and not tmp.is_symlink():
            tmp.unlink(missing_ok=True)
            removed += 1
    return removed


MAX_UNIT_BYTES = 16 * 1024 * 1024


def _load_finished(
    units_dir: Path, units: list[Unit], spec: SweepSpec, legacy: bool = False
) -> dict[str, dict[str, Any]]:
    """The unit files that pass every check; anything else counts as missing (its unit reruns).

    Something other than a plain file where a unit file is due (a folder, a link) is refused:
    asrn did not write it and will not replace it. ``legacy``: the sweep was started by an asrn
    whose unit files carried no digest; such a file that passes the other checks is kept and
    rewritten with its digest, so that no finished work is rerun.
    """
    records = {}
    digest = spec.digest()
    for unit in units:
        path = units_dir / f"{unit.uid}.json"
        st = _lstat(path)
        if st is None:
            continue
        if not stat.S_ISREG(st.st_mode):
            kind = "folder" if stat.S_ISDIR(st.st_mode) else "link" if stat.S_ISLNK(st.st_mode) else "special file"
            raise SweepDirError(
                f"{os.fspath(path)!r} is a {kind}, not a unit file asrn wrote; move it away, then resume"
            )
        if st.st_size > MAX_UNIT_BYTES:
            continue
        try:
            record = read_json(path, "unit")
        except ValueError:
            continue
        upgrade = legacy and isinstance(record, dict) and "digest" not in record
        if upgrade:
            record = {**record, "spec_digest": digest}
            record["digest"] = _unit_digest(record)
        if _unit_ok(record, unit, spec.experiment, digest):
            if upgrade:
                _write_unit(path, record)
            records[unit.uid] = record
    return records


def _unit_digest(record: dict[str, Any]) -> str:
    body = {k: v for k, v in record.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _unit_ok(record: Any, unit: Unit, experiment: str, spec_digest: str) -> bool:
    """Whether a unit file holds this unit's record, whole and unedited."""
    if not isinstance(record, dict) or record.get("digest") != _unit_digest(record):
        return False
    same = (
        record.get("uid") == unit.uid
        and record.get("experiment") == experiment
        and record.get("spec_digest") == spec_digest
        and record.get("seed") == unit.seed
        and record.get("cell") == unit.cell
        and record.get("status") in ("ok", "failed")
        and isinstance(record.get("error"), str)
    )
    if not same:
        return False
    try:
        if canonical_json(record.get("params")) != canonical_json(unit.params):
            return False
    except (TypeError, ValueError):
        return False
    result = record.get("result")
    return isinstance(result, dict) and all(
        isinstance(k, str) and k.isidentifier() and isinstance(v, bool | int | float | str) for k, v in result.items()
    )


def _write_unit(path: Path, record: dict[str, Any]) -> None:
    # Temporary file + os.replace: a killed driver leaves either no file or a complete one, and
    # a failed write (a full disk) leaves no temporary behind. No fsync (it would cost more than
    # a small unit's run): after a power cut a unit file may be empty or cut short, which fails
    # its digest, so the unit reruns.
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(record, fh, indent=1)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _unit_record(spec: SweepSpec, unit: Unit, outcome: dict[str, Any], spec_digest: str) -> dict[str, Any]:
    record = {
        "uid": unit.uid,
        "experiment": spec.experiment,
        "spec_digest": spec_digest,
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
    record["digest"] = _unit_digest(record)
    return record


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


def _format(value: Any, tp: str) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        # repr round-trips a float exactly, so the table is as precise as the unit file.
        return repr(value)
    # A text cell a spreadsheet would run as a formula gets a leading quote (read_results drops it).
    return csv_text(str(value)) if tp == "str" else str(value)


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
        writer.writerow([_format(row.get(c), types[c]) for c in columns])
    return buf.getvalue(), types


def _parse(text: str, tp: str) -> Any:
    if text == "":
        return None
    if tp == "int":
        return int(text)
    if tp == "float":
        return float(text)
    if tp == "bool":
        if text not in ("true", "false"):
            raise ValueError(text)
        return text == "true"
    return csv_untext(text)


MAX_TABLE_BYTES = 1 << 30


def read_results(out: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """The rows of ``out/results.csv`` with typed values (``None`` where empty), and the types.

    The table is checked against the manifest (its columns, row count and SHA-256): a table cut
    short, edited or from another sweep is refused, and a cell its column's type cannot hold is
    named by row and column.
    """
    out = Path(out)
    manifest = read_manifest(out)
    types, expected = manifest.get("columns"), manifest.get("results")
    path = out / "results.csv"
    st = _lstat(path)
    if "results" not in manifest and types:
        raise SweepDirError(
            f"{os.fspath(out)!r} was written by an earlier asrn that kept no digest of its table: run the sweep "
            "once more with --resume (it reruns nothing) to check and record it"
        )
    if not types or expected is None or st is None or not stat.S_ISREG(st.st_mode):
        raise SweepDirError(f"{os.fspath(out)!r} has no results table yet; finish the sweep with --resume")
    if st.st_size > MAX_TABLE_BYTES:
        raise SweepDirError(f"{os.fspath(path)!r} is larger than any table this sweep writes")
    data = path.read_bytes()
    rows = _parse_table(path, data, types)
    if len(rows) != expected["rows"] or hashlib.sha256(data).hexdigest() != expected["sha256"]:
        raise SweepDirError(
            f"{os.fspath(path)!r} does not match the manifest ({len(rows)} rows, {expected['rows']} expected, or "
            "different content): it was cut short or edited; move it away and run the sweep with --resume to "
            "rebuild it from the unit files"
        )
    return rows, types


def _parse_table(path: Path, data: bytes, types: dict[str, str]) -> list[dict[str, Any]]:
    shown = repr(os.fspath(path))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SweepDirError(f"{shown} is not UTF-8 text (byte {err.start})") from None
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        header = next(reader, None)
        if header != list(types):
            raise SweepDirError(f"{shown}: its header does not match the manifest's columns")
        rows = []
        for i, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise SweepDirError(f"{shown}, row {i}: {len(cells)} cells, {len(header)} expected")
            row = {}
            for column, cell in zip(header, cells, strict=True):
                try:
                    row[column] = _parse(cell, types[column])
                except ValueError:
                    raise SweepDirError(
                        f"{shown}, row {i}, column {clean_terminal(column)!r}: {clean_terminal(_short(cell))} "
                        f"is not a {types[column]}"
                    ) from None
            if None in (row["unit"], row["cell"], row["seed"]) or row["status"] not in ("ok", "failed"):
                raise SweepDirError(f"{shown}, row {i}: unit, cell, seed or status is missing or unknown")
            rows.append(row)
    except csv.Error as err:
        raise SweepDirError(f"{shown} is not a readable CSV table: {err}") from None
    return rows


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
    initialised in this process is used as it is. A write that fails mid-run (a full disk) raises
    :class:`SweepWriteError`; every unit finished before it is kept for ``resume=True``.
    """
    if not isinstance(spec, SweepSpec):
        spec = parse_spec(spec)
    check_run_options(workers, backend, address)
    workers = default_workers() if workers is None else workers
    start = time.perf_counter()
    if out is None or os.fspath(out).strip() == "":
        raise SweepDirError("--out: empty path; name the sweep directory")
    out = Path(out)
    units = spec.units()
    if backend == "ray":
        check_address(address)
    check_pool(workers, len(units), address)
    check_out_dir(out, spec, resume)  # before the folder is created
    lock = _lock(OutputDir(out, force=True).path, spec)
    try:
        owner = _prepare_dir(out, spec, len(units), resume)  # checked again, now under the lock
        return _run_locked(spec, owner, units, workers, backend, address, progress, start)
    finally:
        lock.release()


def check_run_options(workers: Any, backend: str, address: str | None) -> None:
    """Refuse a bad ``workers``, ``backend`` or ``address`` before anything runs."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {_short(backend)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {_short(workers)}")
    if address is not None and backend != "ray":
        raise ValueError("--address is for --backend ray")
    if address is not None and not address.strip():
        raise ValueError("--address: empty; give HOST:PORT or auto")


def check_pool(workers: int | None, n_units: int, address: str | None) -> None:
    """Refuse a pool of more worker processes than memory holds (each holds Python, numpy, numba)."""
    if address is None:
        n = min(default_workers() if workers is None else workers, n_units)
        check_memory(n * WORKER_BYTES, f"a pool of {n} worker processes (--workers {workers})")


def _lock(out: Path, spec: SweepSpec) -> DirLock:
    """Hold the sweep directory's lock (:class:`asrn._io.DirLock`) until it is released or the
    process dies: two drivers on one directory would write the same unit files."""
    try:
        return DirLock(out, command=f"asrn sweep {spec.name or spec.experiment}").acquire()
    except DirBusyError as err:
        raise SweepDirError(str(err)) from None


def _run_locked(
    spec: SweepSpec,
    owner: OutputDir,
    units: list[Unit],
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
    start: float,
) -> SweepSummary:
    out = owner.path
    units_dir = owner.own_tree("units")
    _clean_temporaries(units_dir)
    # A manifest without "results" was written before unit files carried digests.
    records = _load_finished(units_dir, units, spec, legacy="results" not in read_manifest(out))
    reused = {uid for uid, rec in records.items() if rec["status"] == "ok"}
    todo = [u for u in units if u.uid not in reused]
    if todo:
        # A table from an earlier pass would no longer describe the unit files.
        manifest = read_manifest(out)
        if manifest.get("results") is not None or (out / "results.csv").exists():
            manifest["columns"], manifest["results"] = None, None
            owner.write_json("manifest.json", manifest)
            owner.remove("results.csv")
        _run_units(spec, units_dir, units, todo, len(reused), records, workers, backend, address, progress)

    text, types = build_table(spec, units, records)
    try:
        owner.write_text("results.csv", text)
        manifest = read_manifest(out)
        manifest["columns"] = types
        manifest["results"] = {"sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(), "rows": len(units)}
        owner.write_json("manifest.json", manifest)
    except OSError as err:
        raise SweepWriteError(_write_failure(err, out / "results.csv", len(units))) from None
    n_failed = sum(1 for u in units if records[u.uid]["status"] != "ok")
    return SweepSummary(len(units), len(reused), len(todo), n_failed, time.perf_counter() - start, out / "results.csv")


def _run_units(
    spec: SweepSpec,
    units_dir: Path,
    units: list[Unit],
    todo: list[Unit],
    n_reused: int,
    records: dict[str, dict[str, Any]],
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
) -> None:
    """Run ``todo``, writing each unit's file the moment its result arrives."""
    workdir = os.path.abspath(units_dir.parent)  # the sweep's directory: a unit writes only inside it
    if backend == "local":
        runner = _local(spec.experiment, todo, min(workers, len(todo)), workdir)
    else:
        runner = _ray(spec.experiment, todo, workers, address, workdir)
    bar = _progress(len(units), n_reused, progress, spec)
    failed = 0
    digest = spec.digest()  # once: a spec with long grid axes takes a while to hash
    try:
        for unit, outcome in runner:
            record = _unit_record(spec, unit, outcome, digest)
            path = units_dir / f"{unit.uid}.json"
            try:
                _write_unit(path, record)
            except OSError as err:
                kept = sum(1 for r in records.values() if r["status"] == "ok")
                raise SweepWriteError(_write_failure(err, path, kept)) from None
            records[unit.uid] = record
            if record["status"] != "ok":
                failed += 1
                bar.write(clean_terminal(f"unit {unit.uid} failed: {record['error']}"), file=sys.stderr)
            bar.update(1)
            bar.set_postfix(failed=failed, refresh=False)
    finally:
        runner.close()
        bar.close()


def _write_failure(err: OSError, path: Path, kept: int) -> str:
    reason = "the disk is full" if err.errno in (errno.ENOSPC, errno.EDQUOT) else (err.strerror or str(err))
    return (
        f"cannot write {clean_terminal(os.fspath(path))!r}: {reason}; the units finished so far are kept "
        f"({kept} with a result): make room, then rerun with --resume"
    )


def _progress(total: int, done: int, enabled: bool, spec: SweepSpec):
    from tqdm import tqdm

    label = clean_terminal(spec.name or spec.experiment)[:60]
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
