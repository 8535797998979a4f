"""The bandit figures' files: tidy CSVs (one row per pull, agent or cell) and ``summary.json``.

A run writes them, the plots and the report read them back; a figure can be redrawn without
rerunning. Every write goes through :mod:`asrn._io` (a temporary file, then an atomic rename).
The CSV dialect is the ``csv`` module's default (comma-separated, CRLF line ends, RFC 4180);
floats are written with 10 significant digits, ``nan`` as is.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import read_json, write_json_atomic, write_text_atomic


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """One column per key, all the same length; floats with 10 significant digits, ``nan`` as is."""
    arrays = [np.asarray(v) for v in columns.values()]
    n = len(arrays[0])
    if any(len(a) != n for a in arrays):
        raise ValueError("CSV columns must have one length")
    formatted = []
    for a in arrays:
        if a.dtype.kind in "iub":
            formatted.append([str(int(x)) for x in a])
        else:
            formatted.append([f"{x:.10g}" for x in a.astype(np.float64)])
    buf = io.StringIO(newline="")
    writer = csv.writer(buf)
    writer.writerow(list(columns))
    writer.writerows(zip(*formatted, strict=True))
    write_text_atomic(path, buf.getvalue())


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV written by :func:`write_csv`, as float arrays."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path} is empty")
    header, body = rows[0], rows[1:]
    data = np.array(body, dtype=np.float64).reshape(len(body), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def write_summary(fig_dir: Path, summary: dict[str, Any]) -> dict[str, Any]:
    """Write ``fig_dir/summary.json``; return ``summary``."""
    write_json_atomic(fig_dir / "summary.json", summary)
    return summary


def read_summary(fig_dir: Path) -> dict[str, Any]:
    """The ``summary.json`` of a figure folder."""
    return read_json(fig_dir / "summary.json", what="figure summary")
