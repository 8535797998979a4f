"""Reports of experiment results: one Markdown file and one self-contained HTML file.

A report is a title and a list of :class:`Section` s, each with free text, figures and an
optional table (rows of strings keyed by column name). :func:`write_report` writes

- ``report.md``: figures linked by their path relative to the report, tables as pipe tables,
  so that it reads well on a code host next to the result folders;
- ``report.html``: a single file with the figures embedded (base64 data URIs) and the tables as
  HTML tables, so that it can be mailed or archived without the folders beside it. All text is
  HTML-escaped, then its inline Markdown is rendered (`code`, **bold**, *emphasis*), so that a
  sentence reads the same in both files; a code span's content is shown literally.

Numbers with their confidence intervals are written by :func:`format_estimate`, so that every
report shows them alike. Both files are written atomically through :mod:`asrn._io`, which also
holds the figure writer (:func:`asrn._io.save_figure`, importable from here as before).
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from asrn._io import save_figure, write_text_atomic
from asrn.stats import Estimate

__all__ = ["Section", "format_estimate", "save_figure", "write_report"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml", ".gif": "image/gif"}
"""Figure formats a browser shows inline; others (PDF) are linked, as in the Markdown."""

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 64rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .3rem; }
h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; }
figure { margin: 1rem 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: .85rem; color: #666; }
table { border-collapse: collapse; margin: 1rem 0; font-size: .92rem; }
th, td { border: 1px solid #ccc; padding: .3rem .6rem; text-align: left; vertical-align: top; }
th { background: #f4f4f4; }
code { background: #f4f4f4; padding: 0 .2rem; }
"""


@dataclass
class Section:
    """One part of a report: a heading, text (paragraphs split by blank lines), figures, a table."""

    title: str
    text: str = ""
    figures: list[Path] = field(default_factory=list)
    """Image files (PNG, JPEG, SVG shown inline in the HTML; others linked)."""
    table: list[dict[str, str]] = field(default_factory=list)
    """Rows; the columns are the keys of all rows, in first-seen order. Missing cells are empty."""


def format_estimate(estimate: Estimate, digits: int = 3) -> str:
    """``value [low, high]`` with ``digits`` decimals, e.g. ``0.805 [0.780, 0.829]``.

    A NaN value (an empty group, say) is written ``n/a``; magnitudes of a million and more in
    scientific notation (``1.000e+308``, not 309 digits).
    """
    if not math.isfinite(estimate.value):
        return "n/a"

    def one(x: float) -> str:
        return f"{x:.{digits}e}" if math.isfinite(x) and abs(x) >= LARGE else f"{x:.{digits}f}"

    return f"{one(estimate.value)} [{one(estimate.low)}, {one(estimate.high)}]"


LARGE = 1e6
"""From this magnitude on :func:`format_estimate` writes numbers in scientific notation."""


def write_report(out_dir: Path, title: str, sections: list[Section]) -> tuple[Path, Path]:
    """Write ``out_dir/report.md`` and ``out_dir/report.html``; return their paths.

    Figure paths may be absolute or relative to the current directory; the Markdown links them
    relative to ``out_dir``. A missing figure file raises :class:`ValueError` before anything is
    written.
    """
    out_dir = Path(out_dir)
    for section in sections:
        for fig in section.figures:
            if not Path(fig).is_file():
                raise ValueError(f"report figure {os.fspath(fig)!r} (section {section.title!r}) does not exist")
    out_dir.mkdir(parents=True, exist_ok=True)
    md_path = out_dir / "report.md"
    html_path = out_dir / "report.html"
    write_text_atomic(md_path, _markdown(out_dir, title, sections))
    write_text_atomic(html_path, _html(out_dir, title, sections))
    return md_path, html_path


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------


def _columns(table: list[dict[str, str]]) -> list[str]:
    cols: list[str] = []
    for row in table:
        for key in row:
            if key not in cols:
                cols.append(key)
    return cols


def _relative(out_dir: Path, fig: Path) -> str:
    # Forward slashes so that the link works on every platform and code host.
    return Path(os.path.relpath(Path(fig).resolve(), out_dir.resolve())).as_posix()


def _md_cell(value: object) -> str:
    # A pipe inside a cell would end it; a newline would end the row.
    return str(value).replace("|", "\\|").replace("\n", " ")


def _markdown(out_dir: Path, title: str, sections: list[Section]) -> str:
    lines = [f"# {title}", ""]
    for section in sections:
        lines += [f"## {section.title}", ""]
        if section.text.strip():
            lines += [section.text.strip(), ""]
        for fig in section.figures:
            rel = _relative(out_dir, fig)
            if Path(fig).suffix.lower() in _MIME:
                lines += [f"![{Path(fig).stem}]({rel})", ""]
            else:
                lines += [f"[{Path(fig).name}]({rel})", ""]
        if section.table:
            cols = _columns(section.table)
            lines.append("| " + " | ".join(_md_cell(c) for c in cols) + " |")
            lines.append("|" + "|".join("---" for _ in cols) + "|")
            for row in section.table:
                lines.append("| " + " | ".join(_md_cell(row.get(c, "")) for c in cols) + " |")
            lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# HTML
# --------------------------------------------------------------------------------------------


_CODE_SPAN = re.compile(r"`([^`]*)`")
_STRONG = re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*")
_EMPHASIS = re.compile(r"(?<![\w*])\*(?=[^\s*])(.+?)(?<=[^\s*])\*(?![\w*])")


def _inline_html(text: str) -> str:
    """One line of Markdown as HTML: escaped, with code spans, bold and emphasis rendered.

    Code spans are cut out first, so that nothing inside one is read as Markdown or as HTML.
    """
    out = []
    for i, piece in enumerate(_CODE_SPAN.split(str(text))):
        if i % 2:
            out.append(f"<code>{html.escape(piece)}</code>")
        else:
            piece = html.escape(piece)
            piece = _STRONG.sub(r"<strong>\1</strong>", piece)
            out.append(_EMPHASIS.sub(r"<em>\1</em>", piece))
    return "".join(out)


def _html_text(text: str) -> str:
    """Paragraphs split by blank lines; a paragraph whose lines all start with '- ' is a list."""
    parts = []
    for para in text.strip().split("\n\n"):
        lines = [ln.strip() for ln in para.strip().splitlines() if ln.strip()]
        if not lines:
            continue
        if all(ln.startswith("- ") for ln in lines):
            items = "".join(f"<li>{_inline_html(ln[2:])}</li>" for ln in lines)
            parts.append(f"<ul>{items}</ul>")
        else:
            parts.append(f"<p>{_inline_html(' '.join(lines))}</p>")
    return "\n".join(parts)


def _html_figure(out_dir: Path, fig: Path) -> str:
    fig = Path(fig)
    mime = _MIME.get(fig.suffix.lower())
    caption = html.escape(_relative(out_dir, fig))
    if mime is None:
        return f'<p><a href="{caption}">{html.escape(fig.name)}</a></p>'
    data = base64.b64encode(fig.read_bytes()).decode("ascii")
    return (
        f'<figure><img src="data:{mime};base64,{data}" alt="{html.escape(fig.stem)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _html_table(table: list[dict[str, str]]) -> str:
    cols = _columns(table)
    head = "".join(f"<th>{_inline_html(str(c))}</th>" for c in cols)
    body = "".join(
        "<tr>" + "".join(f"<td>{_inline_html(str(row.get(c, '')))}</td>" for c in cols) + "</tr>" for row in table
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _html(out_dir: Path, title: str, sections: list[Section]) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(_CODE_SPAN.sub(lambda m: m.group(1), title))}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_inline_html(title)}</h1>",
    ]
    for section in sections:
        parts.append(f"<section><h2>{_inline_html(section.title)}</h2>")
        if section.text.strip():
            parts.append(_html_text(section.text))
        parts += [_html_figure(out_dir, fig) for fig in section.figures]
        if section.table:
            parts.append(_html_table(section.table))
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
