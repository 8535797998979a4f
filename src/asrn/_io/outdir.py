"""Output folders that asrn owns (``--out``): :class:`OutputDir`.

asrn writes only inside the folder, never overwrites or deletes a file it did not write (not even
with ``force``), and replaces what an earlier run wrote only with ``force``. What it wrote is
listed, with each file's SHA-256, in ``DIR/.asrn-written.json`` (:data:`WRITTEN_LIST`), written
ahead of the files; :func:`settling_outputs` settles every folder opened in its block.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import stat
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from asrn._io.atomic import save_figure, write_bytes_atomic, write_json_atomic
from asrn._io.errors import UsageError
from asrn._io.lock import LOCK_NAME
from asrn._io.read import read_json
from asrn._io.text import csv_string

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


__all__ = [
    "OutputDir",
    "WRITTEN_FORMAT",
    "WRITTEN_LIST",
    "WRITTEN_VERSION",
    "settling_outputs",
]
