"""Text for people: terminals and spreadsheets.

:func:`clean_terminal` strips control characters (ANSI/OSC escapes) from anything echoed to a
terminal; :func:`csv_text` / :func:`csv_untext` neutralise spreadsheet formulas in CSV text cells
reversibly (numbers stay numbers); :func:`csv_string` is a CSV table's text, its cells so
neutralised.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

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


__all__ = [
    "clean_terminal",
    "csv_string",
    "csv_text",
    "csv_untext",
]
