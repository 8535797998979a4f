"""Atomic writes: every file the package writes goes through :func:`atomic_write`.

A temporary file in the same folder, flushed and synced, then an atomic rename, so a crash, a kill
or a full disk never leaves half a file where a whole one is expected. A temporary left by a
killed write is recognised by :func:`is_temporary_of`.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from asrn._io.text import csv_string


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def is_temporary_of(name: str, target: str) -> bool:
    """Whether the file name ``name`` is a temporary :func:`atomic_write` leaves beside a file
    named ``target`` when it is killed mid-write (``.<stem>.tmp<pid><suffix>``), and nothing else."""
    stem, suffix = os.path.splitext(target)
    head, tail = f".{stem}.tmp", name[len(f".{stem}.tmp") :]
    if not name.startswith(head) or not tail.endswith(suffix):
        return False
    pid = tail[: len(tail) - len(suffix)] if suffix else tail
    return pid.isdigit() and pid.isascii()


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", sync: bool = True) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on a clean exit it replaces ``path`` atomically.

    On an exception the temporary file is removed and ``path`` is left as it was. ``sync=False``
    skips the ``fsync`` before the rename (for many small files whose loss after a power cut is
    detected and repaired otherwise: a sweep's unit files carry a digest).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp = _tmp_path(path)
    try:
        kwargs: dict[str, Any] = {"encoding": "utf-8", "newline": ""} if mode == "w" else {}
        with open(tmp, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            if sync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path) as fh:
        fh.write(text)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def write_json_atomic(path: str | os.PathLike[str], data: Any, indent: int | None = 1, allow_nan: bool = True) -> None:
    """Write ``data`` as JSON to ``path`` atomically (``allow_nan=False`` refuses NaN and infinities)."""
    text = json.dumps(data, indent=indent, allow_nan=allow_nan) + "\n"
    write_text_atomic(path, text)


def write_csv_atomic(
    path: str | os.PathLike[str],
    rows: Iterable[Mapping[str, Any]] | Iterable[Sequence[Any]],
    fieldnames: Sequence[str],
) -> None:
    """Write a CSV with a header row atomically; ``rows`` are mappings or sequences."""
    write_text_atomic(path, csv_string(rows, fieldnames))


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int | None = 120, close: bool = True) -> Path:
    """Write a matplotlib figure to ``path`` atomically; close the figure after (unless ``close=False``).

    The format follows the suffix of ``path`` (PNG, PDF, SVG).
    """
    path = Path(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
    return path


__all__ = [
    "atomic_write",
    "is_temporary_of",
    "save_figure",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
