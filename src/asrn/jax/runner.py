"""A resumable runner for batches of runs: chunks of seeds times conditions, each written atomically.

A batch of runs is every (condition, seed) pair of a study. The runner lays it out as chunks, each
a run of consecutive seeds times a list of conditions, which a caller computes together (one call
of a compiled program) and which is written the moment it is done. A killed study loses at most
the chunks in flight; the same command run again computes only the chunks that are missing. The
runner knows nothing of what a run is: a chunk is rows (JSON data, one per run), arrays (numpy)
and meta (JSON data), so any experiment, in any process, can use it.

Layout of ``DIR/<folder>`` (``DIR`` an :class:`asrn._io.OutputDir`, so everything written there is
listed in ``DIR/.asrn-written.json`` with its SHA-256)::

    manifest.json        the study's identity: its settings (``spec``, ``spec_sha256``) and the code
                         that computes its chunks (``code_sha256``; ``code_files``: each module's)
    chunks/<name>.npz    a finished chunk's arrays (written first)
    chunks/<name>.json   its record: rows, meta, the arrays' SHA-256, the spec's and the code's digests
                         (written last: a chunk counts as done once this file exists)

The rules (:class:`ChunkStore`), each checked before anything is computed:

- :meth:`ChunkStore.check` decides, reading only, what :meth:`ChunkStore.prepare` will do: start a
  new study (no manifest), resume one (the same settings and the same code), or, with
  ``force``, discard every chunk and start over. A folder that holds a study of other settings,
  or chunks computed by other code, is refused naming what changed (the settings' keys, the
  modules whose source changed); so chunks of two code versions are never mixed. Nothing is
  created when a command is refused: call it before the output folder is made.
- :meth:`ChunkStore.check_free` refuses, by name and even with ``force``, a file at a chunk's
  path that asrn did not write or that was changed since; a link or a file where a folder is due
  is refused too. Call it with every chunk's name before the first compile.
- :meth:`ChunkStore.read` returns a finished chunk of this study (its record agrees with the
  manifest, the arrays with their digest, the meta with what the caller expects), or ``None``;
  :meth:`ChunkStore.write` writes one.
- :meth:`ChunkStore.attach` rebuilds a store in another process (a sweep worker) from the folder
  and the driver's :attr:`ChunkStore.digest`, refusing a folder whose study changed meanwhile, so
  that a worker writes its own chunk.

Size and memory (:func:`check_runs`, :func:`check_batch`) are checked before seeds are laid out
and before XLA allocates, and refused with the estimate and the largest size that fits; chunks
are never padded (:func:`layout`: the last one holds the seeds that are left). :func:`run` is
the loop: every chunk not on disk is computed and written, with a progress bar.

Refusals raise :class:`UsageError` (the package's error for input a command refuses: one line
and exit status 2 at the command line). The caller holds the output folder's lock
(:func:`asrn._io.locked_dir`) while it prepares and writes. Folders of format ``asrn-jax-chunks``
version 1 (the JAX consultant's chunks before this runner, with a code digest per chunk and none
in the manifest) are read as they are (:meth:`ChunkStore.open`), never resumed or written.
"""

from __future__ import annotations

import hashlib
import importlib.util
import io
import json
import math
import os
import re
import stat
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, is_temporary_of, read_json
from asrn._validate import available_memory, check_int, check_seed, format_bytes

FORMAT = "asrn-chunks"
VERSION = 2
RECORD_FORMAT = "asrn-chunk"
LEGACY_FORMAT = "asrn-jax-chunks"
"""Version 1: the JAX consultant's chunks before this runner (read only)."""
MANIFEST = "manifest.json"
CHUNKS = "chunks"
MAX_RUNS = 100_000
"""Runs (seeds times conditions) one call takes: the number of units a sweep and the SB3 engine take."""
MEMORY_FRACTION = 0.9
"""Share of the available memory a batch may take (:func:`check_batch`)."""
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


# --------------------------------------------------------------------------------------------
# Digests
# --------------------------------------------------------------------------------------------


def canonical_json(data: Any) -> str:
    """The one JSON text of ``data`` that its digests are taken over (sorted keys, no spaces)."""
    return json.dumps(data, sort_keys=True, allow_nan=True, separators=(",", ":"))


def spec_digest(spec: Mapping[str, Any]) -> str:
    """SHA-256 of a study's settings (:func:`canonical_json`)."""
    return hashlib.sha256(canonical_json(spec).encode()).hexdigest()


def code_files(module_names: Iterable[str]) -> dict[str, str]:
    """Module name -> SHA-256 of its source file, for each of ``module_names`` (sorted). The modules
    are found, not imported (a package above one is); one without a source file is refused."""
    out = {}
    for name in sorted(set(module_names)):
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        origin = getattr(spec, "origin", None)
        if not origin or not os.path.isfile(origin):
            raise ValueError(f"code_files: module {name!r} has no source file")
        out[name] = hashlib.sha256(Path(origin).read_bytes()).hexdigest()
    return out


def files_digest(files: Mapping[str, str]) -> str:
    """The digest of a :func:`code_files` mapping: one SHA-256 for the code as a whole."""
    return hashlib.sha256(canonical_json(dict(sorted(files.items()))).encode()).hexdigest()


def code_digest(module_names: Iterable[str]) -> str:
    """SHA-256 of the source of ``module_names`` (the code that computes a study's chunks): a
    study resumed under another digest is refused (:meth:`ChunkStore.check`)."""
    return files_digest(code_files(module_names))


# --------------------------------------------------------------------------------------------
# Size, memory and the layout of chunks
# --------------------------------------------------------------------------------------------


def check_runs(seeds: int, conditions: int, max_runs: int = MAX_RUNS, option: str = "--seeds") -> int:
    """``seeds * conditions``, refused (:class:`UsageError`) above ``max_runs`` with the largest
    ``option`` that fits; call it before any seed is laid out."""
    seeds = check_int(option, seeds, minimum=1)
    conditions = check_int("conditions", conditions, minimum=1)
    runs = seeds * conditions
    if runs > max_runs:
        raise UsageError(
            f"{option} {seeds} x {conditions} condition(s) = {runs} runs, more than the {max_runs} one call takes "
            f"(at most {option} {max(max_runs // conditions, 1)}); run the seeds in parts (--seed-start) "
            "into separate --out folders"
        )
    return runs


def largest_batch(estimate: Callable[[int], float], budget: float, limit: int) -> int:
    """The largest ``n <= limit`` with ``estimate(n) <= budget`` (0 if none); ``estimate`` must grow with ``n``."""
    if estimate(1) > budget:
        return 0
    low, high = 1, max(int(limit), 1)
    if estimate(high) <= budget:
        return high
    while high - low > 1:
        mid = (low + high) // 2
        if estimate(mid) <= budget:
            low = mid
        else:
            high = mid
    return low


def check_batch(
    estimate: Callable[[int], float],
    batch: int,
    what: str,
    per: int = 1,
    option: str = "--chunk",
    available: int | None = None,
) -> float:
    """Refuse a batch of ``batch`` runs whose memory ``estimate(batch)`` (bytes) exceeds
    :data:`MEMORY_FRACTION` of what is available, before XLA allocates it: the message gives the
    estimate, what is available and the largest ``option`` that fits (a batch is ``per`` runs per
    unit of ``option``: the conditions of a chunk of seeds). Returns the estimate."""
    needed = float(estimate(batch))
    available = available_memory() if available is None else available
    if available is None or needed <= MEMORY_FRACTION * available:
        return needed
    fits = largest_batch(estimate, MEMORY_FRACTION * available, batch) // max(per, 1)
    hint = f"the largest that fits is {option} {fits}" if fits else f"not even {option} 1 fits"
    raise UsageError(
        f"{what}: a batch of {batch} runs needs about {format_bytes(needed)} of memory, "
        f"{format_bytes(available)} is available; {hint}"
    )


@dataclass(frozen=True)
class Chunk:
    """One chunk: consecutive ``seeds`` times ``conditions`` (JSON-able labels), stored as ``name``."""

    name: str
    seeds: tuple[int, ...]
    conditions: tuple[Any, ...]

    @property
    def runs(self) -> int:
        return len(self.seeds) * len(self.conditions)

    def seed_array(self) -> np.ndarray:
        return np.array(self.seeds, dtype=np.int64)

    def expect(self) -> dict[str, Any]:
        """What its record's meta must hold (:meth:`ChunkStore.read`)."""
        return {"seeds": list(self.seeds), "conditions": list(self.conditions)}


def layout(
    seeds: int, seed_start: int, width: int, conditions: Sequence[Any], prefix: str = "", limit: int | None = None
) -> list[Chunk]:
    """Seeds ``seed_start .. seed_start + seeds - 1`` in chunks of ``width`` consecutive seeds (the
    last holds what is left: no chunk is padded), each times every condition; chunk ``k`` is named
    ``<prefix><k:04d>``. ``limit``: seeds must be below it (the engine's seed range)."""
    seeds = check_int("seeds", seeds, minimum=1)
    seed_start = check_seed(seed_start, "seed_start")
    width = check_int("chunk", width, minimum=1)
    last = check_seed(seed_start + seeds - 1, "seed_start + seeds - 1")
    if limit is not None and last >= limit:
        raise UsageError(f"seeds must be in [0, {_power(limit)}) on this engine, got up to {last}")
    conditions = tuple(conditions)
    if not conditions:
        raise ValueError("a chunk needs at least one condition")
    out = []
    for k, first in enumerate(range(seed_start, seed_start + seeds, width)):
        stop = min(first + width, seed_start + seeds)
        out.append(Chunk(f"{prefix}{k:04d}", tuple(range(first, stop)), conditions))
    return out


def _power(n: int) -> str:
    return f"2**{n.bit_length() - 1}" if n > 0 and n & (n - 1) == 0 else str(n)


# --------------------------------------------------------------------------------------------
# The store
# --------------------------------------------------------------------------------------------


def _folder(folder: str) -> str:
    p = PurePosixPath(str(folder))
    if not str(folder) or p.is_absolute() or any(part in ("", ".", "..") for part in p.parts):
        raise ValueError(f"folder must be a relative path inside the output folder, got {folder!r}")
    return p.as_posix()


def _chunk_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"a chunk name is letters, digits, '_', '-' and '.', got {name!r}")
    return name


def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(new) + [k for k in old if k not in new]
        return [d for k in keys for d in _differences(old.get(k), new.get(k), f"{prefix}{k}.")]
    return [] if canonical_json(old) == canonical_json(new) else [prefix.rstrip(".") or "the settings"]


def _shown(items: list[str], n: int = 6) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


class ChunkStore:
    """The chunks of one study in ``out/folder`` (see the module's docstring for the rules).

    ``spec`` is the study's settings as JSON data (what makes its numbers: every setting, the
    layout of its chunks); ``code`` the digest of the code that computes them: a string
    (:func:`code_digest`) or a :func:`code_files` mapping, which lets a refusal name the modules
    that changed. Constructing a store reads and writes nothing.
    """

    def __init__(
        self,
        out: str | os.PathLike[str] | OutputDir,
        folder: str,
        spec: Mapping[str, Any],
        code: str | Mapping[str, str],
    ):
        self.root = Path(out.path if isinstance(out, OutputDir) else out)
        self.folder = _folder(folder)
        self.spec = json.loads(canonical_json(dict(spec)))
        if isinstance(code, Mapping):
            self.code_files: dict[str, str] | None = dict(sorted(code.items()))
            self.code_sha256 = files_digest(self.code_files)
        else:
            if not isinstance(code, str) or not _HEX64.match(code):
                raise ValueError(f"code must be a SHA-256 (64 hex digits) or a code_files mapping, got {code!r}")
            self.code_files, self.code_sha256 = None, code
        self.spec_sha256 = spec_digest(self.spec)
        self.version = VERSION
        self.state: str | None = None
        """What :meth:`prepare` did: ``"new"``, ``"resume"`` or ``"restart"`` (``None`` before)."""
        self._legacy_digest: str | None = None
        self._writer: OutputDir | None = None

    # -- identity ----------------------------------------------------------------------------

    @property
    def digest(self) -> str:
        """The study's identity, settings and code together: what :meth:`attach` checks."""
        return hashlib.sha256(f"{self.spec_sha256}:{self.code_sha256}".encode()).hexdigest()

    @property
    def path(self) -> Path:
        return self.root / self.folder

    def manifest(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "spec": self.spec,
            "spec_sha256": self.spec_sha256,
            "code_sha256": self.code_sha256,
            "code_files": self.code_files,
        }

    def _rel(self, *parts: str) -> str:
        return "/".join((self.folder, *parts))

    def _shown(self, rel: str = "") -> str:
        return repr(os.fspath(self.root / rel if rel else self.path))

    # -- reading the folder, read-only -------------------------------------------------------

    def _owner(self) -> OutputDir | None:
        """An :class:`OutputDir` over an existing root, its list of written files read afresh (what
        other processes wrote counts), for reading only; ``None`` when there is no root."""
        if not (self.root.exists() or self.root.is_symlink()):
            return None
        return OutputDir(self.root, force=True)

    def _check_folders(self) -> None:
        """Every folder down to ``chunks/`` that exists must be a real folder (no link, no file);
        the root may be a link the user named, to a folder."""
        if self.root.exists() and not self.root.is_dir():
            raise UsageError(f"{os.fspath(self.root)!r} exists and is not a folder")
        if self.root.is_symlink() and not self.root.exists():
            raise UsageError(f"{os.fspath(self.root)!r} is a broken symbolic link")
        here = self.root
        for part in (*PurePosixPath(self.folder).parts, CHUNKS):
            here = here / part
            try:
                st = here.lstat()
            except (FileNotFoundError, NotADirectoryError):
                return
            if stat.S_ISLNK(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is a symbolic link; asrn writes only into real folders")
            if not stat.S_ISDIR(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is in the way: a folder is due there")

    def _files(self) -> list[str]:
        """Every file under the folder (relative to the root), temporaries of a killed writer apart."""
        if not self.path.is_dir():
            return []
        out = []
        for p in sorted(self.path.rglob("*")):
            if p.is_dir() and not p.is_symlink():
                continue
            if not _temporary(p.name):
                out.append(p.relative_to(self.root).as_posix())
        return out

    def _check_owned(self, owner: OutputDir | None, rel: str, why: str) -> None:
        path = self.root / rel
        try:
            st = path.lstat()
        except FileNotFoundError:
            return
        if not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{os.fspath(path)!r} is in the way: asrn did not write it and will not replace it")
        if owner is None or not owner.owned(rel):
            raise UsageError(f"{os.fspath(path)!r} was not written by asrn, or was changed since; {why}")

    def _read_manifest(self, owner: OutputDir | None) -> dict[str, Any] | None:
        rel = self._rel(MANIFEST)
        if _lstat(self.root / rel) is None:
            return None
        self._check_owned(owner, rel, "move it away (asrn will not use or replace it, even with --force)")
        try:
            data = read_json(self.root / rel, "chunk manifest")
        except ValueError as err:
            raise UsageError(str(err)) from None
        if not isinstance(data, dict) or not isinstance(data.get("spec"), dict):
            raise UsageError(f"{self._shown(rel)} is not a manifest of chunks")
        return data

    def check(self, force: bool = False) -> str:
        """What :meth:`prepare` will do, deciding and refusing without writing anything: ``"new"``
        (nothing there), ``"resume"`` (this study) or, with ``force``, ``"restart"`` (whatever is
        there, every file of it asrn's: a file it did not write is refused even then)."""
        self._check_folders()
        owner = self._owner()
        old = self._read_manifest(owner)
        files = [f for f in self._files() if f != self._rel(MANIFEST)]
        if old is None:
            if not files:
                return "new"
            reason = f"holds chunks but no manifest ({_shown(files)})"
        else:
            reason = self._changed(old)
            if not reason and not force:
                return "resume"
        if not force:
            raise UsageError(f"{self._shown()} {reason}; pass --force to discard its chunks and start over")
        why = "asrn will not delete it, even with --force; move it away"
        for rel in files:
            self._check_owned(owner, rel, why)
        return "restart"

    def _changed(self, old: dict[str, Any]) -> str:
        """Why the study in the folder is not this one (``""``: it is)."""
        fmt, version = old.get("format"), old.get("version")
        if _legacy(old):
            return "holds chunks of an earlier format, with no code digest to check them by"
        if (fmt, version) != (FORMAT, VERSION):
            return f"holds chunks of another format ({_short(fmt)} version {_short(version)})"
        if old.get("spec_sha256") != spec_digest(old["spec"]):
            return "holds a manifest whose settings do not match their digest"
        if old["spec_sha256"] != self.spec_sha256:
            what = _differences(old["spec"], self.spec)
            return f"holds a study with other settings (it differs in {_shown(what)})"
        if old.get("code_sha256") != self.code_sha256:
            before, now = old.get("code_files"), self.code_files
            if isinstance(before, dict) and now is not None:
                changed = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
                what = f"{_shown(changed)} changed since"
            else:
                what = f"digest {_short(old.get('code_sha256'))[:14]}, now {self.code_sha256[:12]}"
            return f"holds chunks computed by other code ({what})"
        return ""

    # -- writing -----------------------------------------------------------------------------

    def prepare(self, force: bool = False) -> str:
        """Start, resume or (``force``) restart the study; returns :attr:`state`. Makes the output
        folder if needed; on restart removes every file the folder held (all asrn's, checked first)."""
        state = self.check(force)
        if self.version != VERSION:
            raise UsageError(f"{self._shown()} holds chunks of an earlier format; they are read, not written")
        self._writer = OutputDir(self.root, force=True)
        self._check_folders()
        if state == "restart":
            for rel in [self._rel(MANIFEST), *self._files()]:
                self._writer.remove(rel)
        self._remove_temporaries()
        if state != "resume":
            self._writer.write_json(self._rel(MANIFEST), self.manifest(), allow_nan=False)
        self.state = state
        return state

    def _remove_temporaries(self) -> None:
        chunks = self.path / CHUNKS
        for folder in (self.path, chunks):
            if not folder.is_dir() or folder.is_symlink():
                continue
            for p in folder.iterdir():
                if _temporary(p.name) and p.is_file() and not p.is_symlink():
                    p.unlink(missing_ok=True)

    def check_free(self, names: Iterable[str]) -> None:
        """Refuse, by name and even with ``force``, a file at one of these chunks' paths that asrn
        did not write or that was changed since it wrote it (a user's file, an edited chunk)."""
        self._check_folders()
        owner = self._owner()
        why = "asrn will not use or replace it, even with --force; move it away to have the chunk computed"
        for name in names:
            for ext in (".json", ".npz"):
                self._check_owned(owner, self._rel(CHUNKS, _chunk_name(name) + ext), why)

    def write(
        self,
        name: str,
        rows: Sequence[Mapping[str, Any]],
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        """Write chunk ``name``: its arrays first, then the record that marks it done."""
        if self._writer is None:
            raise RuntimeError("ChunkStore.write before prepare() or attach()")
        name = _chunk_name(name)
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        data = buf.getvalue()
        record = {
            "format": RECORD_FORMAT,
            "version": VERSION,
            "name": name,
            "spec_sha256": self.spec_sha256,
            "code_sha256": self.code_sha256,
            "arrays_sha256": hashlib.sha256(data).hexdigest(),
            "arrays": sorted(arrays),
            "meta": dict(meta or {}),
            "rows": [dict(r) for r in rows],
        }
        text = json.dumps(record, indent=None, allow_nan=True) + "\n"  # refuses what JSON cannot hold, first
        self._writer.write_bytes(self._rel(CHUNKS, name + ".npz"), data)
        self._writer.write_text(self._rel(CHUNKS, name + ".json"), text)

    def read(self, name: str, expect: Mapping[str, Any] | None = None) -> dict[str, Any] | None:
        """Chunk ``name`` of this study, ``{"rows", "arrays", "meta"}``, or ``None`` when it is not
        done (absent, half-written, of another study or code, or its meta differs from ``expect``)."""
        name = _chunk_name(name)
        json_rel, npz_rel = self._rel(CHUNKS, name + ".json"), self._rel(CHUNKS, name + ".npz")
        if _lstat(self.root / json_rel) is None or _lstat(self.root / npz_rel) is None:
            return None
        owner = self._owner()
        why = "asrn will not use it; move it away to have the chunk computed"
        self._check_owned(owner, json_rel, why)
        self._check_owned(owner, npz_rel, why)
        try:
            record = read_json(self.root / json_rel, "chunk")
        except ValueError:
            return None
        data = (self.root / npz_rel).read_bytes()
        got = self._legacy(record, data) if self._legacy_digest else self._current(record, data)
        if got is None:
            return None
        meta = got["meta"]
        if expect and any(canonical_json(meta.get(k)) != canonical_json(v) for k, v in expect.items()):
            return None
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (ValueError, OSError, KeyError):
            return None
        if sorted(arrays) != sorted(got["arrays"]):
            return None
        return {"rows": got["rows"], "arrays": arrays, "meta": meta}

    def _current(self, record: Any, data: bytes) -> dict[str, Any] | None:
        ok = (
            isinstance(record, dict)
            and (record.get("format"), record.get("version")) == (RECORD_FORMAT, VERSION)
            and record.get("spec_sha256") == self.spec_sha256
            and record.get("code_sha256") == self.code_sha256
            and record.get("arrays_sha256") == hashlib.sha256(data).hexdigest()
            and isinstance(record.get("rows"), list)
            and isinstance(record.get("meta"), dict)
            and isinstance(record.get("arrays"), list)
        )
        return record if ok else None

    def _legacy(self, record: Any, data: bytes) -> dict[str, Any] | None:
        ok = (
            isinstance(record, dict)
            and record.get("digest") == self._legacy_digest
            and record.get("curves_sha256") == hashlib.sha256(data).hexdigest()
            and isinstance(record.get("rows"), list)
        )
        if not ok:
            return None
        keys = ("seeds", "conditions", "seconds", "code_sha256")
        return {"rows": record["rows"], "arrays": ["curves"], "meta": {k: record.get(k) for k in keys}}

    # -- a store from the folder alone -------------------------------------------------------

    @classmethod
    def open(cls, out: str | os.PathLike[str] | OutputDir, folder: str) -> ChunkStore:
        """The study in ``out/folder`` as its manifest describes it (settings and code as recorded),
        for reading its chunks (:meth:`read`): what a report of the chunks on disk uses. Folders of
        the legacy format (version 1) open too; they can be read, not written."""
        probe = cls(out, folder, {}, "0" * 64)
        probe._check_folders()
        old = probe._read_manifest(probe._owner())
        if old is None:
            raise UsageError(f"{probe._shown()} holds no chunks (no {MANIFEST})")
        if _legacy(old):
            if old.get("digest") != hashlib.sha256(json.dumps(old["spec"], sort_keys=True).encode()).hexdigest():
                raise UsageError(f"{probe._shown(probe._rel(MANIFEST))}: its settings do not match their digest")
            store = cls(out, folder, old["spec"], "0" * 64)
            store.version, store._legacy_digest = 1, old["digest"]
            store.code_sha256 = ""
            return store
        if (old.get("format"), old.get("version")) != (FORMAT, VERSION) or not _HEX64.match(
            str(old.get("code_sha256"))
        ):
            raise UsageError(f"{probe._shown(probe._rel(MANIFEST))} is not a manifest of chunks this asrn reads")
        files = old.get("code_files")
        store = cls(out, folder, old["spec"], files if isinstance(files, dict) else old["code_sha256"])
        if store.spec_sha256 != old.get("spec_sha256") or store.code_sha256 != old["code_sha256"]:
            raise UsageError(f"{probe._shown(probe._rel(MANIFEST))}: its digests do not match its contents")
        return store

    @classmethod
    def attach(
        cls,
        out: str | os.PathLike[str],
        folder: str,
        digest: str,
        code: str | Mapping[str, str] | None = None,
    ) -> ChunkStore:
        """The store of the study ``digest`` (:attr:`digest`) in ``out/folder``, ready to write, in
        a process other than the one that prepared it (a sweep worker). Refused when the folder
        holds another study now, or (``code`` given: this process's :func:`code_digest`) when this
        process runs other code than the study's."""
        store = cls.open(out, folder)
        if store.version != VERSION or store.digest != digest:
            raise UsageError(f"{store._shown()} no longer holds the study this worker was given; rerun the command")
        if code is not None:
            mine = files_digest(code) if isinstance(code, Mapping) else code
            if mine != store.code_sha256:
                raise UsageError(f"this process runs other code than the study in {store._shown()} was computed with")
        store._writer = OutputDir(store.root, force=True)
        store.state = "resume"
        return store


def _legacy(manifest: dict[str, Any]) -> bool:
    """Whether a manifest is of the legacy format (version 1: format and version inside its spec)."""
    spec = manifest.get("spec")
    return isinstance(spec, dict) and (spec.get("format"), spec.get("version")) == (LEGACY_FORMAT, 1)


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return path.lstat()
    except FileNotFoundError:
        return None


def _temporary(name: str) -> bool:
    """A temporary that :func:`asrn._io.atomic_write` leaves when killed mid-write, of a file here."""
    m = re.match(r"^\.(.+)\.tmp\d+(\.json|\.npz)?$", name)
    return bool(m) and is_temporary_of(name, m.group(1) + (m.group(2) or ""))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


# --------------------------------------------------------------------------------------------
# Output files beside the chunks, checked before anything is created
# --------------------------------------------------------------------------------------------


def check_outputs(out: str | os.PathLike[str], names: Iterable[str], replace: bool) -> None:
    """Refuse, reading only, what :meth:`asrn._io.OutputDir.claim` would refuse for ``names``
    (relative to ``out``): a file asrn did not write there or that changed since (always), one an
    earlier run wrote (unless ``replace``), a link or a file where a folder is due. An ``out``
    that does not exist passes (nothing is created)."""
    root = Path(out)
    if not (root.exists() or root.is_symlink()):
        return
    owner = OutputDir(root, force=True)  # an existing folder: reads only
    for name in names:
        rel = PurePosixPath(name)
        here = root
        for part in rel.parts[:-1]:
            here = here / part
            st = _lstat(here)
            if st is None:
                break
            if stat.S_ISLNK(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is a symbolic link; asrn writes only into real folders")
            if not stat.S_ISDIR(st.st_mode):
                raise UsageError(f"{os.fspath(here)!r} is in the way: a folder is due there")
        path = root / rel
        st = _lstat(path)
        if st is None:
            continue
        shown = os.fspath(path)
        if not stat.S_ISREG(st.st_mode):
            raise UsageError(f"{shown!r} is in the way: asrn did not write it and will not replace it")
        if not owner.owned(rel.as_posix()):
            raise UsageError(
                f"{shown!r} exists and was not written by asrn, or was changed since; "
                "refusing to overwrite it (even with --force)"
            )
        if not replace:
            raise UsageError(f"{shown!r} exists from an earlier run; pass --force to replace it")


# --------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------


@dataclass
class Done:
    """A chunk of a :func:`run`: its rows, arrays and meta, and whether this call computed it."""

    chunk: Chunk
    rows: list[dict[str, Any]]
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    computed: bool


def run(
    store: ChunkStore,
    chunks: Sequence[Chunk],
    compute: Callable[[Chunk], tuple[Sequence[Mapping[str, Any]], Mapping[str, np.ndarray], Mapping[str, Any]]],
    progress: bool = True,
    label: str = "chunks",
    bar: Any = None,
) -> list[Done]:
    """Every chunk of ``chunks``, in order: read from the store when done, else computed by
    ``compute(chunk) -> (rows, arrays, meta)`` and written at once (with the seconds it took and
    the chunk's seeds and conditions in its meta). The store must be prepared, and its chunk paths
    checked (:meth:`ChunkStore.check_free`) before the first compile. ``bar``: a progress bar of
    the caller's (:func:`progress_bar`) to advance, kept open; else one of its own."""
    if store._writer is None:
        raise RuntimeError("run() needs a prepared store (ChunkStore.prepare)")
    own = bar is None
    bar = progress_bar(len(chunks), progress, label) if own else bar
    out = []
    try:
        for chunk in chunks:
            got = store.read(chunk.name, chunk.expect())
            computed = got is None
            if got is None:
                t0 = time.perf_counter()
                rows, arrays, meta = compute(chunk)
                meta = {**dict(meta), **chunk.expect(), "seconds": time.perf_counter() - t0}
                store.write(chunk.name, rows, arrays, meta)
                got = {"rows": [dict(r) for r in rows], "arrays": {k: np.asarray(v) for k, v in arrays.items()},
                       "meta": json.loads(json.dumps(meta, allow_nan=True))}  # fmt: skip
            out.append(Done(chunk, got["rows"], got["arrays"], got["meta"], computed))
            bar.update(1)
    finally:
        if own:
            bar.close()
    return out


def progress_bar(total: int, enabled: bool, desc: str) -> Any:
    """A progress bar on stderr with the elapsed time and an ETA."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="chunk", disable=not enabled, file=sys.stderr, dynamic_ncols=True)


def notice(text: str) -> None:
    """One line for the user on stderr (a compile about to start, say)."""
    print(text, file=sys.stderr, flush=True)


def fsum_rows(rows: Iterable[Mapping[str, Any]], key: str) -> float:
    """The exact sum (:func:`math.fsum`, correctly rounded, so independent of order and of how the
    rows were chunked) of ``float(row[key])`` over ``rows``."""
    return math.fsum(float(r[key]) for r in rows)


__all__ = [
    "CHUNKS",
    "FORMAT",
    "MANIFEST",
    "MAX_RUNS",
    "VERSION",
    "Chunk",
    "ChunkStore",
    "Done",
    "UsageError",
    "canonical_json",
    "check_batch",
    "check_outputs",
    "check_runs",
    "code_digest",
    "code_files",
    "files_digest",
    "fsum_rows",
    "largest_batch",
    "layout",
    "notice",
    "progress_bar",
    "run",
    "spec_digest",
]
