"""Errors and files: the one leaf every other module of the package writes through.

It imports nothing of ``asrn`` outside itself, so any module may use it without an import cycle,
the command line included. Every file the package writes goes through :func:`atomic_write`: a temporary file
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

Every name is importable from here; each concern is a module of its own, which imports only those
above it in this list:

- :mod:`asrn._io.text`: text for terminals and spreadsheets (:func:`clean_terminal`, :func:`csv_text`);
- :mod:`asrn._io.errors`: :class:`UsageError` and :func:`os_error_message`;
- :mod:`asrn._io.atomic`: :func:`atomic_write` and the writers built on it, :func:`save_figure`;
- :mod:`asrn._io.read`: :func:`read_json`;
- :mod:`asrn._io.lock`: :class:`DirLock`, :func:`locked_dir`;
- :mod:`asrn._io.outdir`: :class:`OutputDir`, :func:`settling_outputs`.
"""

from asrn._io.atomic import (
    atomic_write,
    is_temporary_of,
    save_figure,
    write_bytes_atomic,
    write_csv_atomic,
    write_json_atomic,
    write_text_atomic,
)
from asrn._io.errors import UsageError, os_error_message
from asrn._io.lock import LOCK_FORMAT, LOCK_NAME, DirBusyError, DirLock, locked_dir
from asrn._io.outdir import WRITTEN_FORMAT, WRITTEN_LIST, WRITTEN_VERSION, OutputDir, settling_outputs
from asrn._io.read import read_json
from asrn._io.text import clean_terminal, csv_string, csv_text, csv_untext

__all__ = [
    "LOCK_FORMAT",
    "LOCK_NAME",
    "WRITTEN_FORMAT",
    "WRITTEN_LIST",
    "WRITTEN_VERSION",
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
    "settling_outputs",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
