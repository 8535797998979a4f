"""One command at a time per folder: :class:`DirLock` and :func:`locked_dir`.

An exclusive ``flock`` on ``DIR/.asrn-lock`` (:data:`LOCK_NAME`) while a command writes there; a
second command is refused at once with a :class:`DirBusyError` naming the holder.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import stat
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from asrn._io.errors import UsageError
from asrn._io.text import clean_terminal

LOCK_NAME = ".asrn-lock"
LOCK_FORMAT = "asrn-lock"
_MAX_LOCK_BYTES = 4096


class DirBusyError(UsageError):
    """Another live process holds the folder's :class:`DirLock`; ``holder`` is what it recorded."""

    def __init__(self, message: str, holder: dict[str, Any] | None = None):
        super().__init__(message)
        self.holder = holder or {}


class DirLock:
    """An exclusive lock on a folder for the length of one command.

    ``flock`` on ``DIR/.asrn-lock``, taken without waiting: when another live process holds it,
    :meth:`acquire` raises :class:`DirBusyError` naming that process's ``command``, pid and start
    time. The lock dies with its process (the kernel drops the ``flock``), so a killed command
    never blocks the next one. The file is removed on release; a file a killed process left is
    taken over. A file by that name that is not an asrn lock is refused, not overwritten.

    A second lock on the same folder is refused within one process too (two threads running a
    sweep into one folder). The folder must exist. Without ``fcntl`` (not POSIX) nothing is
    locked.
    """

    def __init__(self, path: str | os.PathLike[str], command: str = "asrn", option: str = "--out"):
        self.path = Path(path)
        self.command = str(command)
        self.option = option
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> DirLock:
        if self._fd is not None:
            raise RuntimeError("this DirLock is held already")
        shown = repr(os.fspath(self.path))
        try:
            st = os.stat(self.path)
        except OSError as err:
            raise UsageError(f"{self.option} {shown}: cannot lock the folder: {err.strerror or err}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise UsageError(f"{self.option} {shown} exists and is not a folder")
        self._fd = self._take()
        return self

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        path = self.path / LOCK_NAME
        try:
            if fd >= 0 and _same_file(fd, path):
                # Unlinked while the flock is held: a process that opened it meanwhile sees, once
                # it gets the flock, that the name no longer leads to its file, and starts over.
                with contextlib.suppress(OSError):
                    path.unlink()
        finally:
            if fd >= 0:
                os.close(fd)

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()

    def _take(self) -> int:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no protection against a second command
            return -1
        path = self.path / LOCK_NAME
        shown = repr(os.fspath(path))
        flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        for _ in range(100):
            try:
                fd = os.open(path, flags, 0o644)
            except OSError as err:
                if err.errno == errno.ELOOP:
                    raise UsageError(f"{shown} is a symbolic link, not an asrn lock; move it away") from None
                raise UsageError(
                    f"{self.option} {os.fspath(self.path)!r}: cannot lock the folder: {err.strerror or err}"
                ) from None
            try:
                if not stat.S_ISREG(os.fstat(fd).st_mode):
                    raise UsageError(f"{shown} is in the way: it is not a file asrn wrote; move it away")
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise self._busy(_read_holder(fd)) from None
                if not _same_file(fd, path):
                    os.close(fd)  # its holder removed it between our open and our flock
                    continue
                if _read_holder(fd) is None:
                    raise UsageError(f"{shown} is in the way: it is not a lock asrn wrote; move it away")
                self._write_holder(fd)
                return fd
            except BaseException:
                with contextlib.suppress(OSError):
                    os.close(fd)
                raise
        raise UsageError(f"{self.option} {os.fspath(self.path)!r}: could not take the folder's lock")

    def _write_holder(self, fd: int) -> None:
        holder = {
            "format": LOCK_FORMAT,
            "command": clean_terminal(self.command)[:200],
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        }
        data = (json.dumps(holder) + "\n").encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)

    def _busy(self, holder: dict[str, Any] | None) -> DirBusyError:
        shown = repr(os.fspath(self.path))
        if holder and holder.get("pid"):
            who = clean_terminal(holder.get("command") or "an asrn command")[:200]
            where = f" on {clean_terminal(holder['host'])[:80]}" if holder.get("host") else ""
            since = f", since {clean_terminal(holder['started'])[:40]}" if holder.get("started") else ""
            detail = f"{who} (process {clean_terminal(holder['pid'])[:20]}{where}{since})"
        else:
            detail = "another asrn command"
        return DirBusyError(
            f"{shown} is in use by {detail}; wait for it to finish, or choose another {self.option}", holder
        )


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_holder(fd: int) -> dict[str, Any] | None:
    """What the lock file says about its holder: ``{}`` when empty or unreadable mid-write, ``None``
    when it holds something other than an asrn lock."""
    try:
        data = os.pread(fd, _MAX_LOCK_BYTES + 1, 0)
    except OSError:
        return {}
    if not data.strip():
        return {}
    try:
        holder = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None if len(data) > _MAX_LOCK_BYTES or not data.startswith(b"{") else {}
    if not isinstance(holder, dict) or holder.get("format") != LOCK_FORMAT:
        return None
    return holder


@contextlib.contextmanager
def locked_dir(path: str | os.PathLike[str], command: str = "asrn", option: str = "--out") -> Iterator[DirLock]:
    """Hold the :class:`DirLock` of ``path`` for the ``with`` block."""
    with DirLock(path, command=command, option=option) as lock:
        yield lock


__all__ = [
    "DirBusyError",
    "DirLock",
    "LOCK_FORMAT",
    "LOCK_NAME",
    "locked_dir",
]
