"""Errors and files: the one leaf every other module of the package writes through.

It imports nothing of ``asrn``, so any module may use it without an import cycle, the command
line included. Every file the package writes goes through :func:`atomic_write`: a temporary file
in the same folder, flushed and synced, then an atomic rename, so a crash, a kill or a full disk
never leaves half a file where a whole one is expected.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any


class UsageError(Exception):
    """Input a command refuses; the command line reports it in one line with exit status 2."""


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on a clean exit it replaces ``path`` atomically.

    On an exception the temporary file is removed and ``path`` is left as it was.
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


def write_json_atomic(
    path: str | os.PathLike[str], data: Any, indent: int | None = 1, allow_nan: bool = True
) -> None:
    """Write ``data`` as JSON to ``path`` atomically (``allow_nan=False`` refuses NaN and infinities)."""
    text = json.dumps(data, indent=indent, allow_nan=allow_nan) + "\n"
    write_text_atomic(path, text)


def write_csv_atomic(
    path: str | os.PathLike[str],
    rows: Iterable[Mapping[str, Any]] | Iterable[Sequence[Any]],
    fieldnames: Sequence[str],
) -> None:
    """Write a CSV with a header row atomically; ``rows`` are mappings or sequences."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(fieldnames)
    for row in rows:
        writer.writerow([row.get(k, "") for k in fieldnames] if isinstance(row, Mapping) else list(row))
    write_text_atomic(path, buf.getvalue())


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


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """Read JSON, turning a missing, truncated or corrupt file into a clear :class:`ValueError`."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what} {os.fspath(path)!r} is truncated or not valid JSON: {err}") from err
    except RecursionError:
        raise ValueError(f"{what} {os.fspath(path)!r} is nested too deeply to read") from None
    except OSError as err:
        raise ValueError(f"cannot read {what} {os.fspath(path)!r}: {err.strerror or err}") from err


__all__ = [
    "UsageError",
    "atomic_write",
    "read_json",
    "save_figure",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
