"""Errors and files: the one leaf every other module of the package writes through.

It imports nothing of ``asrn``, so any module may use it without an import cycle, the command
line included. Every file the package writes goes through :func:`atomic_write`: a temporary file
in the same folder, flushed and synced, then an atomic rename, so a crash, a kill or a full disk
never leaves half a file where a whole one is expected.

Output folders (``--out``) are owned through :class:`OutputDir`: asrn writes only inside it,
never overwrites or deletes a file it did not write (not even with ``force``), and replaces what
an earlier run wrote only with ``force``. What it wrote is listed, with each file's SHA-256, in
``DIR/.asrn-written.json``; a file changed since asrn wrote it counts as the user's. The list is
written ahead: a path claimed where no file is yet is listed (as pending) before anything is
written there, so a command killed after writing a file but before recording it (SIGKILL,
SIGTERM) leaves a file the list still names; it counts as an earlier run's. A command uses it as::

    out = OutputDir(args.out, force=args.force)    # refuses "", a plain file, a read-only folder
    out.claim("fig2/fig2.png", "fig2/fig2.csv")     # before the run: refuses foreign files by name
    out.write_text("report.md", text)               # or write_bytes / write_json / write_csv
    out.save_figure(fig, "fig2/fig2.png")
    out.record(path)                                # after writing a claimed path some other way
    out.settle()                                    # at the end: record what of the claimed exists

One command at a time per folder: :class:`DirLock` (or :func:`locked_dir`) holds an exclusive
``flock`` on ``DIR/.asrn-lock`` while a command writes there; a second command is refused at once
with a :class:`DirBusyError` naming the holder (its command, process and start time). The lock
file is removed when the lock is released; only a killed process leaves it behind, and the next
command takes it over (no process holds its ``flock`` any more)::

    with locked_dir(out.path, command="asrn reproduce"):
        ...

Text for people: :func:`clean_terminal` strips control characters (ANSI/OSC escapes) from anything
echoed to a terminal; :func:`csv_text` / :func:`csv_untext` neutralise spreadsheet formulas in CSV
text cells reversibly (numbers stay numbers).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import io
import json
import os
import re
import socket
import stat
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any


class UsageError(Exception):
    """Input a command refuses; the command line reports it in one line with exit status 2."""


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


def csv_string(rows: Iterable[Mapping[str, Any]] | Iterable[Sequence[Any]], fieldnames: Sequence[str]) -> str:
    """CSV text with a header row; text cells that a spreadsheet would run as a formula are
    neutralised by :func:`csv_text` (numbers, numeric strings included, are written as they are)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([csv_text(str(k)) for k in fieldnames])
    for row in rows:
        cells = [row.get(k, "") for k in fieldnames] if isinstance(row, Mapping) else list(row)
        writer.writerow([csv_text(c) if isinstance(c, str) else c for c in cells])
    return buf.getvalue()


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


# --------------------------------------------------------------------------------------------
# Text for people: terminals and spreadsheets
# --------------------------------------------------------------------------------------------

_ESCAPE_SEQUENCE = re.compile(
    r"\x1b\[[0-?]*[ -/]*[@-~]"  # CSI: colours, cursor moves
    r"|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)?"  # OSC: window titles, hyperlinks
    r"|\x1b[PX^_][^\x1b]*(?:\x1b\\)?"  # DCS, SOS, PM, APC strings
    r"|\x1b[@-_]?"  # any other escape
)
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def clean_terminal(text: Any, keep_newlines: bool = False) -> str:
    """``text`` with escape sequences and control characters removed, safe to echo to a terminal.

    Tabs are kept; newlines become spaces unless ``keep_newlines`` (one message, one line).
    Bidirectional overrides go too, so a file name cannot display as another.
    """
    text = _ESCAPE_SEQUENCE.sub("", str(text))
    if not keep_newlines:
        text = text.replace("\r\n", " ").replace("\n", " ").replace("\r", " ")
    return _CONTROL.sub("", text)


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "\n", "|", "%")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _formula_like(text: str) -> bool:
    body = text.lstrip("'")
    return body[:1] in _FORMULA_START and not _is_number(body) if body else False


def csv_text(text: str) -> str:
    """A text cell a spreadsheet shows as text: a leading ``'`` before ``=``, ``+``, ``-``, ``@``...

    Numbers (``-1.5``) are left alone. Reversible by :func:`csv_untext`: a text that already
    starts with quotes before such a character gets one more.
    """
    return "'" + text if _formula_like(text) else text


def csv_untext(text: str) -> str:
    """The inverse of :func:`csv_text`."""
    return text[1:] if text.startswith("'") and _formula_like(text[1:]) else text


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


# --------------------------------------------------------------------------------------------
# Output folders that asrn owns
# --------------------------------------------------------------------------------------------

WRITTEN_LIST = ".asrn-written.json"
WRITTEN_FORMAT = "asrn-written"
WRITTEN_VERSION = 1
_NOT_WRITABLE = (errno.EACCES, errno.EPERM, errno.EROFS)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _pending(entry: Any) -> bool:
    return isinstance(entry, dict) and entry.get("pending") is True and "sha256" not in entry


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return path.lstat()
    except FileNotFoundError:
        return None


@contextlib.contextmanager
def _folder_lock(path: Path) -> Iterator[None]:
    """An exclusive lock on the folder itself (``flock`` on its descriptor; none where unsupported)."""
    try:
        import fcntl

        fd = os.open(path, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


_COLLECTED: list[list[OutputDir]] = []
"""The folders opened while :func:`settling_outputs` is active (innermost last)."""


@contextlib.contextmanager
def settling_outputs() -> Iterator[None]:
    """Settle (:meth:`OutputDir.settle`) every folder opened inside the block when it ends,
    however it ends: the command line wraps each command in it, so that no claimed path stays
    pending because a command stopped between its claim and its write. A folder that cannot be
    settled (gone, read-only) is left as it is: its pending entries are what a rerun with
    ``--force`` relies on. A process killed outright settles nothing; write-ahead covers that."""
    opened: list[OutputDir] = []
    _COLLECTED.append(opened)
    try:
        yield
    finally:
        _COLLECTED.remove(opened)
        for owner in opened:
            with contextlib.suppress(OSError, UsageError):
                owner.settle()


class OutputDir:
    """The folder a command writes into (``--out``), and the list of what asrn wrote there.

    - ``path`` must not be empty, a plain file, or a folder this process cannot write; it is
      created (with its parents) if missing. The folder itself may be a symbolic link when the
      user named it (``link_ok``: not for a folder asrn chose); every folder asrn creates or
      enters below it must be a real folder.
    - :meth:`claim` checks paths before anything is written: a file there that asrn did not
      write (or that changed since) is refused, naming it, whatever ``force`` says; a file an
      earlier run wrote is refused without ``force``, replaced with it. Files this object wrote
      may always be rewritten. A claimed path where no file is yet is listed as pending at once
      (write-ahead): whatever is found there later counts as written by asrn; :meth:`settle`
      (or :meth:`record`) replaces the pending entries by the files' digests.
    - :meth:`own_tree` gives a subfolder whose files all belong to one tool (a sweep's units).
    - Every write is atomic, and the list ``.asrn-written.json`` is rewritten atomically after it.

    Errors are :class:`UsageError` (exit status 2 at the command line).
    """

    def __init__(
        self, path: str | os.PathLike[str] | None, force: bool = False, option: str = "--out", link_ok: bool = True
    ):
        if path is None or os.fspath(path).strip() == "":
            raise UsageError(f"{option}: empty path; name the folder to write into")
        self.path = Path(path)
        if not link_ok and self.path.is_symlink():
            raise UsageError(f"{os.fspath(path)!r} is a symbolic link; asrn writes only into real folders")
        self.force = bool(force)
        self.option = option
        self._mine: set[str] = set()
        self._claimed: set[str] = set()
        self._changed: dict[str, dict[str, Any] | None] = {}
        self._make_root()
        self._written = self._read_list()
        if _COLLECTED:
            _COLLECTED[-1].append(self)

    # -- checks ------------------------------------------------------------------------------

    def _make_root(self) -> None:
        shown = os.fspath(self.path)
        if self.path.exists() and not self.path.is_dir():
            raise UsageError(f"{self.option} {shown!r} exists and is not a folder")
        if self.path.is_symlink() and not self.path.exists():
            raise UsageError(f"{self.option} {shown!r} is a broken symbolic link")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UsageError(f"{self.option} {shown!r}: cannot create the folder: {err.strerror or err}") from None
        if not os.access(self.path, os.W_OK | os.X_OK):
            raise UsageError(f"{self.option} {shown!r} is not writable")

    def _read_list(self) -> dict[str, dict[str, Any]]:
        path = self.path / WRITTEN_LIST
        st = _lstat(path)
        if st is None:
            return {}
        bad = UsageError(f"{os.fspath(path)!r} is not a list of files asrn wrote; remove it or choose another folder")
        if not stat.S_ISREG(st.st_mode):
            raise bad
        try:
            data = read_json(path, "list of written files")
        except ValueError:
            raise bad from None
        files = data.get("files") if isinstance(data, dict) else None
        if not isinstance(files, dict) or (data.get("format"), data.get("version")) != (
            WRITTEN_FORMAT,
            WRITTEN_VERSION,
        ):
            raise bad
        return {
            k: v
            for k, v in files.items()
            if isinstance(k, str) and isinstance(v, dict) and (isinstance(v.get("sha256"), str) or _pending(v))
        }

    def _relative(self, name: str | os.PathLike[str]) -> str:
        p = Path(name)
        if p.is_absolute():
            try:
                p = Path(os.path.abspath(p)).relative_to(os.path.abspath(self.path))
            except ValueError:
                p = Path("..")
        parts = p.parts
        if not parts or any(part in ("", ".", "..") for part in parts) or p.as_posix() in (WRITTEN_LIST, LOCK_NAME):
            raise UsageError(f"{os.fspath(name)!r} is not a file name inside {self.option} {os.fspath(self.path)!r}")
        return p.as_posix()

    def _folders(self, rel: str) -> None:
        """Create the folders above ``rel``, each a real folder (no link, no plain file)."""
        here = self.path
        for part in Path(rel).parts[:-1]:
            here = here / part
            st = _lstat(here)
            if st is None:
                here.mkdir()
            elif stat.S_ISLNK(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is a symbolic link; asrn writes only into real folders")
            elif not stat.S_ISDIR(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is in the way: a folder is due there")

    def owned(self, name: str | os.PathLike[str]) -> bool:
        """Whether the file at ``name`` is one asrn wrote there and nobody changed since."""
        rel = self._relative(name)
        entry = self._written.get(rel)
        path = self.path / rel
        st = _lstat(path)
        if entry is None or st is None or not stat.S_ISREG(st.st_mode):
            return False
        if _pending(entry):  # claimed where nothing was, by a run that stopped before recording it
            return True
        # "previous": the content before a write that may not have completed (see write_bytes)
        versions = [entry, entry.get("previous") or {}]
        sizes = {v.get("size") for v in versions}
        if st.st_size not in sizes:
            return False
        return _sha256_file(path) in {v.get("sha256") for v in versions}

    def claim(self, *names: str | os.PathLike[str]) -> list[Path]:
        """Check that asrn may write each of ``names`` (relative to the folder); return the paths.

        Refuses, naming the file, a path held by something asrn did not write; one an earlier run
        wrote unless ``force``. Creates the folders above each path. Paths where no file is yet
        are listed as pending before this returns (write-ahead).
        """
        return self._claim(names, ahead=True)

    def _claim(self, names: Iterable[str | os.PathLike[str]], ahead: bool) -> list[Path]:
        self._written = self._merged()  # what other asrn processes wrote here meanwhile counts too
        out, absent = [], []
        for name in names:
            rel = self._relative(name)
            self._folders(rel)
            path = self.path / rel
            st = _lstat(path)
            if st is None:
                absent.append(rel)
            elif rel not in self._mine:
                self._check_replace(rel, path, st)
            out.append(path)
            self._claimed.add(rel)
        if ahead and absent:
            for rel in absent:
                self._set(rel, {"pending": True})
                self._mine.add(rel)
            self._save_list()
        return out

    def _check_replace(self, rel: str, path: Path, st: os.stat_result) -> None:
        shown = os.fspath(path)
        if stat.S_ISDIR(st.st_mode) or stat.S_ISLNK(st.st_mode) or not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{shown!r} is in the way: asrn did not write it and will not replace it")
        if rel not in self._written:
            raise UsageError(
                f"{shown!r} exists and was not written by asrn; refusing to overwrite it (even with --force)"
            )
        if not self.owned(rel):
            raise UsageError(f"{shown!r} was changed since asrn wrote it; refusing to overwrite it (even with --force)")
        if not self.force:
            raise UsageError(f"{shown!r} exists from an earlier run; pass --force to replace it")

    # -- writing -----------------------------------------------------------------------------

    def record(self, *names: str | os.PathLike[str]) -> None:
        """Add files this process has just written (at claimed paths) to the list, atomically."""
        for name in names:
            rel = self._relative(name)
            path = self.path / rel
            self._set(rel, {"sha256": _sha256_file(path), "size": path.stat().st_size})
            self._mine.add(rel)
        self._save_list()

    def settle(self) -> None:
        """Record every path this object claimed that now holds a file (:meth:`record`), and
        drop the pending entries of those that hold none: the list then names exactly what the
        command wrote. Call it when a command ends, however it ends."""
        changed = False
        for rel in sorted(self._claimed):
            path = self.path / rel
            st = _lstat(path)
            if st is not None and stat.S_ISREG(st.st_mode):  # claim() checked asrn may write there
                self._set(rel, {"sha256": _sha256_file(path), "size": st.st_size})
                self._mine.add(rel)
                changed = True
            elif st is None and _pending(self._written.get(rel)):
                self._set(rel, None)
                changed = True
        if changed:
            self._save_list()

    def _set(self, rel: str, entry: dict[str, Any] | None) -> None:
        if entry is None:
            self._written.pop(rel, None)
        else:
            self._written[rel] = entry
        self._changed[rel] = entry

    def _save_list(self) -> None:
        """Write the list atomically, merged with what other asrn processes listed meanwhile (two
        runs writing into one folder at once, say): under a lock on the folder, reread it and
        apply only this object's changes."""
        with _folder_lock(self.path):
            merged = self._merged()
            data = {"format": WRITTEN_FORMAT, "version": WRITTEN_VERSION, "files": dict(sorted(merged.items()))}
            write_json_atomic(self.path / WRITTEN_LIST, data)
        self._written = merged

    def _merged(self) -> dict[str, dict[str, Any]]:
        """The list on disk with this object's changes over it."""
        merged = self._read_list()
        for rel, entry in self._changed.items():
            if entry is None:
                merged.pop(rel, None)
            else:
                merged[rel] = entry
        return merged

    def write_bytes(self, name: str | os.PathLike[str], data: bytes) -> Path:
        """Write ``data`` at ``name`` atomically and list it.

        The list names the new content before the file is replaced (keeping the old content as
        ``previous``) and drops ``previous`` after: whichever step a crash or a full disk stops,
        the file on disk is one the list owns.
        """
        (path,) = self._claim([name], ahead=False)  # the list is written ahead here below
        rel = self._relative(name)
        entry = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
        old = self._written.get(rel)
        if old is not None and "sha256" in old and (path.is_file() and not path.is_symlink()):
            self._set(rel, {**entry, "previous": {"sha256": old["sha256"], "size": old.get("size")}})
        else:
            self._set(rel, entry)
        self._save_list()
        write_bytes_atomic(path, data)
        self._set(rel, entry)
        self._mine.add(rel)
        self._save_list()
        return path

    def write_text(self, name: str | os.PathLike[str], text: str) -> Path:
        return self.write_bytes(name, text.encode("utf-8"))

    def write_json(
        self, name: str | os.PathLike[str], data: Any, indent: int | None = 1, allow_nan: bool = True
    ) -> Path:
        return self.write_text(name, json.dumps(data, indent=indent, allow_nan=allow_nan) + "\n")

    def write_csv(
        self,
        name: str | os.PathLike[str],
        rows: Iterable[Mapping[str, Any]] | Iterable[Sequence[Any]],
        fieldnames: Sequence[str],
    ) -> Path:
        return self.write_text(name, csv_string(rows, fieldnames))

    def save_figure(self, fig: Any, name: str | os.PathLike[str], dpi: int | None = 120, close: bool = True) -> Path:
        (path,) = self.claim(name)  # listed as pending first: a kill mid-save leaves a file asrn owns
        save_figure(fig, path, dpi=dpi, close=close)
        self.record(name)
        return path

    def remove(self, name: str | os.PathLike[str]) -> None:
        """Delete a file asrn wrote (refused, naming it, for anything else); absent is fine."""
        rel = self._relative(name)
        path = self.path / rel
        st = _lstat(path)
        if st is None:
            if rel in self._written:
                self._set(rel, None)
                self._save_list()
            return
        if rel not in self._mine:
            if rel not in self._written or not self.owned(rel):
                raise UsageError(f"{os.fspath(path)!r} was not written by asrn; refusing to delete it")
        path.unlink()
        self._set(rel, None)
        self._mine.discard(rel)
        self._save_list()

    def own_tree(self, name: str | os.PathLike[str]) -> Path:
        """A subfolder whose files one tool owns wholly (created if missing; must be a real folder)."""
        rel = self._relative(name)
        self._folders(rel + "/x")
        return self.path / rel


# --------------------------------------------------------------------------------------------
# One command at a time per folder
# --------------------------------------------------------------------------------------------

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
    "LOCK_NAME",
    "DirBusyError",
    "DirLock",
    "OutputDir",
    "UsageError",
    "atomic_write",
    "clean_terminal",
    "csv_string",
    "csv_text",
    "csv_untext",
    "is_temporary_of",
    "locked_dir",
    "os_error_message",
    "read_json",
    "save_figure",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
