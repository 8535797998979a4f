"""Running a sweep so that no finished work is ever lost: the loop that ties the plan, the store
and the backends together.

- the plan: :mod:`asrn.sweep.spec` (the spec, which carries its experiment, and its units);
- the store: :mod:`asrn.sweep.store` (the directory, its manifest, the unit records and their
  digests) and :mod:`asrn.sweep.table` (the results table);
- the backends: :mod:`asrn.sweep.backends` (a process pool or Ray; the reaper).

:func:`run_sweep` holds the directory's lock (:class:`asrn._io.DirLock`), runs every unit not yet
finished, writes each unit's file the moment its result arrives, and writes the table once every
unit has one. Resuming (``resume=True``) removes the temporaries a killed writer left, keeps
every unit that finished successfully, reruns failed and missing ones, and rebuilds the table
from the unit files: the table equals an uninterrupted sweep's byte for byte.

Names that lived here before the split (``read_results``, ``execute_unit``, ...) are still
importable from this module, with a :class:`DeprecationWarning` naming their new place.
"""

from __future__ import annotations

import errno
import hashlib
import importlib.util
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asrn._io import DirBusyError, DirLock, OutputDir, clean_terminal
from asrn._moved import moved_names
from asrn.sweep import backends, store
from asrn.sweep.spec import SweepSpec, Unit, parse_spec
from asrn.sweep.store import SweepDirError
from asrn.sweep.table import build_table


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
    start = time.perf_counter()
    if out is None or os.fspath(out).strip() == "":
        raise SweepDirError("--out: empty path; name the sweep directory")
    out = Path(out)
    units = spec.units()
    if backend == "ray":
        backends.check_address(address)
    backends.check_pool(workers, len(units), address, spec.exp)
    workers = backends.default_workers() if workers is None else workers
    store.check_out_dir(out, spec, resume)  # before the folder is created
    lock = _lock(OutputDir(out, force=True).path, spec)
    try:
        owner, unchecked = store.prepare_dir(out, spec, len(units), resume)  # checked again, under the lock
        return _run_locked(spec, owner, unchecked, units, workers, backend, address, progress, start)
    finally:
        lock.release()


def check_run_options(workers: Any, backend: str, address: str | None) -> None:
    """Refuse a bad ``workers``, ``backend`` or ``address``, or Ray missing for ``backend="ray"``,
    before anything runs."""
    if backend not in backends.BACKENDS:
        raise ValueError(
            f"backend must be one of {', '.join(map(repr, backends.BACKENDS))}, got {store._short(backend)}"
        )
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {store._short(workers)}")
    if address is not None and backend != "ray":
        raise ValueError("--address is for --backend ray")
    if address is not None and not address.strip():
        raise ValueError("--address: empty; give HOST:PORT or auto")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        # Here, before the sweep directory is made, not when the backend first imports it.
        raise ValueError("--backend ray needs Ray: pip install 'asrn[ray]'")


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
    unchecked_table: bool,
    units: list[Unit],
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
    start: float,
) -> SweepSummary:
    out = owner.path
    units_dir = owner.own_tree("units")
    store.clean_temporaries(units_dir, units)
    # A manifest without "results" was written before unit files carried digests.
    records = store.load_finished(units_dir, units, spec, legacy="results" not in store.read_manifest(out))
    reused = {uid for uid, rec in records.items() if rec["status"] == "ok"}
    todo = [u for u in units if u.uid not in reused]
    if unchecked_table and len(records) == len(units):
        store.adopt_checked_table(owner, build_table(spec, units, records)[0])
    if todo:
        # A table from an earlier pass would no longer describe the unit files.
        manifest = store.read_manifest(out)
        if manifest.get("results") is not None or (out / "results.csv").exists():
            manifest["columns"], manifest["results"] = None, None
            owner.write_json("manifest.json", manifest)
            owner.remove("results.csv")
        _run_units(spec, units_dir, units, todo, len(reused), records, workers, backend, address, progress)

    text, types = build_table(spec, units, records)
    try:
        owner.write_text("results.csv", text)
        manifest = store.read_manifest(out)
        manifest["columns"] = types
        manifest["results"] = {"sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(), "rows": len(units)}
        # Each pass that wrote the table: how many units it kept from earlier passes, how many it ran
        # (the report says when a sweep was resumed).
        manifest["passes"] = [*manifest.get("passes", []), {"kept": len(reused), "ran": len(todo)}]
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
        runner = backends.local(spec.experiment, todo, min(workers, len(todo)), workdir)
    else:
        runner = backends.ray(spec.experiment, todo, workers, address, workdir)
    bar = _progress(len(units), n_reused, progress, spec)
    failed = 0
    digest = spec.digest()  # once: a spec with long grid axes takes a while to hash
    try:
        for unit, outcome in runner:
            record = store.unit_record(spec, unit, outcome, digest)
            path = units_dir / f"{unit.uid}.json"
            try:
                store.write_unit(path, record)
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
    """What a sweep did, in one line: what it kept from an earlier pass, what it ran and how fast."""
    if summary.ran == 0:
        how = "resumed: nothing left to run" if summary.reused else "nothing to run"
    else:
        rate = f"{summary.ran / summary.seconds:.2f}/s" if summary.seconds > 0 else "in no measurable time"
        how = f"resumed; {rate}" if summary.reused else rate
    return (
        f"{summary.total} units: {summary.reused} already finished, {summary.ran} run ({how}), "
        f"{summary.failed} failed; {summary.seconds:.1f} s; table {os.fspath(summary.table)}"
    )


# --------------------------------------------------------------------------------------------
# Names that moved out of this module
# --------------------------------------------------------------------------------------------

_MOVED = {
    **{
        name: "asrn.sweep.store"
        for name in ("MANIFEST_FORMAT", "MANIFEST_VERSION", "MAX_UNIT_BYTES", "check_out_dir", "read_manifest")
    },
    **{name: "asrn.sweep.table" for name in ("MAX_TABLE_BYTES", "read_results")},
    **{
        name: "asrn.sweep.backends"
        for name in (
            "BACKENDS",
            "RAY_CONNECT_TIMEOUT",
            "WORKER_BYTES",
            "check_address",
            "check_pool",
            "default_workers",
            "execute_unit",
        )
    },
}
"""Public names of this module before the split -> their module now."""
_warned: set[str] = set()
__getattr__ = moved_names(__name__, _MOVED)
