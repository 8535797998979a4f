"""What a command refuses, and the one line a failed file operation ends it with.

:class:`UsageError` is input a command refuses (exit status 2 at the command line);
:func:`os_error_message` turns an :class:`OSError` into one line and the exit status.
"""

from __future__ import annotations

import errno

from asrn._io.text import clean_terminal


class UsageError(Exception):
    """Input a command refuses; the command line reports it in one line with exit status 2."""


def os_error_message(err: OSError) -> tuple[str, int]:
    """One line for a failed file operation, and the exit status: 2 where the user named a place
    asrn cannot write or read (permissions, a read-only file system, a bad name), 1 where the
    run itself failed (a full disk, an I/O error)."""
    where = f" ({err.filename!r})" if getattr(err, "filename", None) else ""
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        return clean_terminal(f"no space left on the device{where}"), 1
    status = 2 if err.errno in _BAD_PLACE else 1
    return clean_terminal(f"{err.strerror or err}{where}"), status


_BAD_PLACE = (
    errno.EACCES,
    errno.EPERM,
    errno.EROFS,
    errno.ENOENT,
    errno.ENOTDIR,
    errno.EISDIR,
    errno.ENAMETOOLONG,
    errno.ELOOP,
    errno.EEXIST,
)


__all__ = [
    "UsageError",
    "os_error_message",
]
