"""The tidy results table: one typed row per unit in canonical order.

``results.csv`` is written when every unit of a sweep has a result; the manifest then records
its column types, its SHA-256 and its row count, and a table that does not match them is refused
as damaged. Since a unit's numbers depend only on its spec, cell and seed, and the table's order
only on the spec, a resumed sweep's table equals an uninterrupted one's byte for byte.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import stat
from pathlib import Path
from typing import Any

from asrn._io import clean_terminal, csv_text, csv_untext
from asrn.sweep.spec import SweepSpec, Unit
from asrn.sweep.store import SweepDirError, _lstat, _short, read_manifest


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
    types = {"unit": "str", "cell": "int", "seed": "int", "status": "str"}
    ptypes = spec.exp.param_types()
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
