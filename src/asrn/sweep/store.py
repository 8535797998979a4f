"""The sweep directory: the manifest, the unit records and their digests.

A sweep directory holds

- ``manifest.json``: the canonical spec, its digest, the package version, the seeds, the number
  of units and (once the sweep has finished) the results table's column types, SHA-256 and row
  count (the table itself: :mod:`asrn.sweep.table`);
- ``units/<uid>.json``: one file per finished unit, written through
  :func:`asrn._io.atomic_write` the moment the unit's result arrives, so a file is either absent
  or complete.

Each unit file carries its unit's and its spec's identity and a SHA-256 of its content; on
resume a file that fails any check (unreadable, edited, truncated, from another spec) counts as
missing and its unit is rerun. The directory is an :class:`asrn._io.OutputDir`: asrn touches
only the files it wrote there; without its list of written files, a table is taken as asrn's
only when the manifest's digest (or, lacking one, the unit files) vouch for it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import sys
from pathlib import Path
from typing import Any

import numpy as np

from asrn import __version__
from asrn._io import (
    LOCK_NAME,
    WRITTEN_LIST,
    OutputDir,
    UsageError,
    atomic_write,
    clean_terminal,
    is_temporary_of,
    read_json,
)
from asrn.sweep.spec import SweepSpec, Unit, canonical_json, describe_changes

MANIFEST_FORMAT = "asrn-sweep"
MANIFEST_VERSION = 1


class SweepDirError(UsageError, ValueError):
    """The output directory cannot take this sweep (exists without --resume, different spec...)."""


def new_manifest(spec: SweepSpec, n_units: int) -> dict[str, Any]:
    """The manifest of a sweep that has not run yet (no table: ``columns`` and ``results`` empty)."""
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "asrn_version": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "spec": spec.to_dict(),
        "spec_digest": spec.digest(),
        "defaults": spec.exp.defaults(),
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


_SWEEP_FILES = ("manifest.json", ".lock")
"""What a sweep directory of an earlier version holds beside its units and its table (``.lock``:
its lock file)."""


def prepare_dir(out: Path, spec: SweepSpec, n_units: int, resume: bool) -> tuple[OutputDir, bool]:
    """The sweep directory as an :class:`OutputDir`, its manifest written for a new sweep.

    Also says whether the directory holds a results table that asrn must check against the unit
    files before taking it as its own (an earlier sweep's table whose manifest holds no digest).
    """
    if not check_out_dir(out, spec, resume):
        owner = OutputDir(out)
        owner.write_json("manifest.json", new_manifest(spec, n_units))  # first: it marks the folder a sweep's
        owner.own_tree("units")
        return owner, False
    old = read_manifest(out)
    if old.get("asrn_version") != __version__:
        print(
            f"warning: this sweep was started with asrn {clean_terminal(old['asrn_version'])}, "
            f"resuming with {__version__}",
            file=sys.stderr,
        )
    owner = OutputDir(out, force=True)
    unchecked = False
    if _lstat(out / WRITTEN_LIST) is None:
        # A sweep directory without asrn's list of written files (an earlier asrn's, or the list
        # was removed): the manifest is asrn's (read_manifest checked it), and so is the lock
        # beside it; the table only once it matches what asrn wrote.
        owner.record(*(name for name in _SWEEP_FILES if (out / name).is_file()))
        unchecked = _adopt_table(owner, old)
    owner.own_tree("units")
    return owner, unchecked


def _adopt_table(owner: OutputDir, manifest: dict[str, Any]) -> bool:
    """Take ``results.csv`` as asrn's when the manifest's digest vouches for it; refuse it when
    the digest disagrees. ``True``: there is a table and no digest to check it by."""
    path = owner.path / "results.csv"
    st = _lstat(path)
    if st is None:
        return False
    shown = repr(os.fspath(path))
    if not stat.S_ISREG(st.st_mode):
        raise SweepDirError(f"{shown} is in the way: asrn did not write it and will not replace it")
    expected = manifest.get("results")
    if expected is None:
        return True
    if hashlib.sha256(path.read_bytes()).hexdigest() != expected["sha256"]:
        raise SweepDirError(
            f"{shown} does not match the digest the manifest holds, and the list of files asrn wrote "
            f"({WRITTEN_LIST}) is gone: it was changed since asrn wrote it; move it away, then resume to "
            "rebuild it from the unit files"
        )
    owner.record("results.csv")
    return False


def adopt_checked_table(owner: OutputDir, text: str) -> None:
    """Take an unchecked ``results.csv`` (see :func:`prepare_dir`) as asrn's when it is, byte for
    byte, the table the unit files give; refuse it otherwise."""
    path = owner.path / "results.csv"
    if path.read_bytes() != text.encode("utf-8"):
        raise SweepDirError(
            f"{os.fspath(path)!r} is not the table its unit files give, and neither the manifest nor a list of "
            f"files asrn wrote ({WRITTEN_LIST}) vouches for it: it was changed since asrn wrote it; move it "
            "away, then resume to rebuild it"
        )
    owner.record("results.csv")


def clean_temporaries(units_dir: Path, units: list[Unit]) -> int:
    """Remove the temporaries a unit writer killed mid-write leaves in ``units/`` (the rename never
    ran for them, so their units count as not finished): only the exact names asrn gives them,
    ``.<uid>.tmp<pid>.json`` (and ``.<uid>.json.tmp<pid>`` of earlier versions), for this sweep's
    units; anything else there is left alone."""
    uids = {u.uid for u in units}
    removed = 0
    for path in units_dir.glob(".*"):
        if not _unit_temporary(path.name, uids):
            continue
        st = _lstat(path)
        if st is not None and stat.S_ISREG(st.st_mode):
            path.unlink(missing_ok=True)
            removed += 1
    return removed


def _unit_temporary(name: str, uids: set[str]) -> bool:
    head, _, tail = name[1:].partition(".tmp")
    if head.endswith(".json"):  # the earlier writer's .<uid>.json.tmp<pid>
        return head[: -len(".json")] in uids and tail.isdigit() and tail.isascii()
    return head in uids and is_temporary_of(name, f"{head}.json")


MAX_UNIT_BYTES = 16 * 1024 * 1024


def load_finished(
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
            record["digest"] = unit_digest(record)
        if unit_ok(record, unit, spec.experiment, digest):
            if upgrade:
                write_unit(path, record)
            records[unit.uid] = record
    return records


def unit_digest(record: dict[str, Any]) -> str:
    body = {k: v for k, v in record.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def unit_ok(record: Any, unit: Unit, experiment: str, spec_digest: str) -> bool:
    """Whether a unit file holds this unit's record, whole and unedited."""
    if not isinstance(record, dict) or record.get("digest") != unit_digest(record):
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


def write_unit(path: Path, record: dict[str, Any]) -> None:
    """Write a unit file through :func:`asrn._io.atomic_write`: a killed driver leaves either no
    file or a complete one, and a failed write (a full disk) leaves no temporary behind."""
    # No fsync (it would cost more than a small unit's run): after a power cut a unit file may be
    # empty or cut short, which fails its digest, so the unit reruns.
    with atomic_write(path, sync=False) as fh:
        json.dump(record, fh, indent=1)


def unit_record(spec: SweepSpec, unit: Unit, outcome: dict[str, Any], spec_digest: str) -> dict[str, Any]:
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
    record["digest"] = unit_digest(record)
    return record
