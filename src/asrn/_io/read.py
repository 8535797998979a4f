"""Reading JSON: a missing, truncated or corrupt file is a clear :class:`ValueError`."""

from __future__ import annotations

import json
import os
import stat
from typing import Any


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """Read JSON, turning a missing, truncated or corrupt file into a clear :class:`ValueError`.

    Only a regular file is read: a FIFO or a device in its place would block or never end.
    """
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise ValueError(f"{what} {os.fspath(path)!r} is not a regular file")
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what} {os.fspath(path)!r} is truncated or not valid JSON: {err}") from err
    except RecursionError:
        raise ValueError(f"{what} {os.fspath(path)!r} is nested too deeply to read") from None
    except OSError as err:
        raise ValueError(f"cannot read {what} {os.fspath(path)!r}: {err.strerror or err}") from err


__all__ = [
    "read_json",
]
