"""``asrn report DIR``: per-cell statistics over seeds, figures and a Markdown + HTML report.

It reads only the sweep directory (``manifest.json`` and ``results.csv``), so a report can be
redrawn at any time without rerunning anything. For every result column, per cell of the grid:

- success fractions: a ``(count, trials)`` pair the experiment declares (``n_right`` of
  ``n_agents`` for the bandit) pools the counts of all seeds into one Wilson interval; a boolean
  column is a success per seed, also with a Wilson interval;
- numbers: the mean and the median with percentile-bootstrap intervals over seeds, and the
  interquartile mean (IQM) with its bootstrap interval.

No statistic is pooled across cells: the cells are different settings, and a number over all of
them would describe none. A smoke sweep (a ``smoke`` parameter set) is marked as one.

Figures: for a one-parameter grid, a line with the interval as a band when the parameter is a
number, points with interval bars when it is categorical (``asrn`` on/off, a variant's name); a
heat map of the point estimates for a two-parameter grid; larger grids get the tables only.

The report folder is an :class:`asrn._io.OutputDir`: a file asrn did not write there is never
replaced, and an earlier report only with ``--force``. The table is checked against the manifest
before anything is computed. Text from the spec (its name, description, text parameters) and
from failed units' errors is shown literally, as code, in both the Markdown and the HTML.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError
from asrn.stats import Estimate, bootstrap_ci, iqm_ci, median_ci, wilson_interval
from asrn.sweep.figures import _value_text, plot_heatmap, plot_line

NAN_ESTIMATE = Estimate(math.nan, math.nan, math.nan, "none")


@dataclass(frozen=True)
class CellStats:
    """One metric's statistics in one cell."""

    cell: int
    values: dict[str, Any]
    """The cell's grid values."""
    n: int
    """Seeds with a result."""
    estimates: dict[str, Estimate]
    """``"fraction"`` (Wilson), or ``"mean"``, ``"median"`` and ``"iqm"`` (bootstrap)."""


@dataclass(frozen=True)
class MetricSummary:
    name: str
    label: str
    kind: str
    """``"fraction"`` or ``"number"``."""
    cells: list[CellStats]

    @property
    def main(self) -> str:
        return "fraction" if self.kind == "fraction" else "mean"


def summarise(
    rows: list[dict[str, Any]],
    types: dict[str, str],
    grid: list[str],
    success_metrics: tuple[tuple[str, str], ...] = (),
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[MetricSummary]:
    """Per-cell statistics over seeds for every result column of a sweep's table."""
    fixed = {"unit", "cell", "seed", "status", "error", *grid}
    metrics = [c for c in types if c not in fixed and types[c] != "str"]
    cells: dict[int, list[dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault(row["cell"], []).append(row)
    ok = {c: [r for r in rs if r["status"] == "ok"] for c, rs in cells.items()}
    values = {c: {k: rs[0][k] for k in grid} for c, rs in cells.items()}
    out = []
    pair_columns = set()
    for count, trials in success_metrics:
        if count in metrics and trials in metrics:
            pair_columns |= {count, trials}
            stats = []
            for c in sorted(cells):
                k = sum(int(r[count]) for r in ok[c])
                n = sum(int(r[trials]) for r in ok[c])
                est = wilson_interval(k, n) if n > 0 else NAN_ESTIMATE
                stats.append(CellStats(c, values[c], len(ok[c]), {"fraction": est}))
            out.append(MetricSummary(count, f"{count} / {trials} (pooled over seeds)", "fraction", stats))
    for m in metrics:
        if m in pair_columns:
            continue
        stats = []
        for c in sorted(cells):
            x = np.array([float(r[m]) for r in ok[c] if r[m] is not None])
            x = x[np.isfinite(x)]
            if types[m] == "bool":
                est = wilson_interval(int(x.sum()), x.size) if x.size else NAN_ESTIMATE
                stats.append(CellStats(c, values[c], int(x.size), {"fraction": est}))
            else:
                stats.append(CellStats(c, values[c], int(x.size), _number_estimates(x, n_resamples, seed)))
        if types[m] == "bool":
            out.append(MetricSummary(m, f"{m} (fraction of seeds)", "fraction", stats))
        else:
            out.append(MetricSummary(m, m, "number", stats))
    return out


def _number_estimates(x: np.ndarray, n_resamples: int, seed: int) -> dict[str, Estimate]:
    if x.size == 0:
        return {"mean": NAN_ESTIMATE, "median": NAN_ESTIMATE, "iqm": NAN_ESTIMATE}
    # Values near the float range's end (1e308): their sums and differences would overflow. Every
    # statistic here scales with the values, so they are computed on the values divided by a power
    # of two (exact) and multiplied back; other values are used as they are.
    k = _scale_exponent(x)
    xs = np.ldexp(x, -k)
    estimates = {
        "mean": bootstrap_ci(xs, np.mean, n_resamples=n_resamples, seed=seed),
        "median": median_ci(xs, n_resamples=n_resamples, seed=seed),
        "iqm": iqm_ci(xs, n_resamples=n_resamples, seed=seed),
    }
    if k == 0:
        return estimates
    return {
        name: Estimate(*(float(np.ldexp(v, k)) for v in (e.value, e.low, e.high)), e.method)
        for name, e in estimates.items()
    }


def _scale_exponent(x: np.ndarray) -> int:
    """0, or for values of magnitude 2**960 (1e289) and more the power of two that brings them below 1."""
    top = float(np.max(np.abs(x)))
    return int(np.frexp(top)[1]) if top >= 2.0**960 else 0


def md_literal(value: Any) -> str:
    """``value`` as a Markdown code span: shown literally (no Markdown, no HTML) on a code host and
    in the HTML report alike."""
    text = " ".join(str(value).split()).replace("`", "'")
    return f"`{text}`" if text else "``"


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


def summary_rows(summaries: list[MetricSummary], grid: list[str]) -> tuple[list[list[Any]], list[str]]:
    """Every statistic as plain data: one row per (metric, cell, statistic), and the header."""
    header = ["metric", "cell", *grid, "n", "statistic", "value", "low", "high", "method"]
    rows = []
    for s in summaries:
        for cs in s.cells:
            for stat, est in cs.estimates.items():
                vals = [cs.values[k] for k in grid]
                rows.append(
                    [s.name, cs.cell, *vals, cs.n, stat, *(repr(float(x)) for x in (est.value, est.low, est.high))]
                    + [est.method]
                )
    return rows, header


def write_summary_csv(path: Path, summaries: list[MetricSummary], grid: list[str]) -> Path:
    """Write :func:`summary_rows` to ``path`` (atomically; text cells safe in a spreadsheet)."""
    from asrn._io import write_csv_atomic

    rows, header = summary_rows(summaries, grid)
    write_csv_atomic(path, rows, header)
    return path


def build_report(
    sweep_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    n_resamples: int = 2000,
    force: bool = False,
) -> tuple[Path, Path]:
    """Write the report of a finished sweep; return the Markdown and HTML paths.

    ``out`` (default ``sweep_dir/report``) is an :class:`~asrn._io.OutputDir`: an earlier report
    there is replaced only with ``force``, a file asrn did not write never.
    """
    from asrn.experiments.registry import get_experiment
    from asrn.sweep.store import read_manifest
    from asrn.sweep.table import read_results

    if not 1 <= n_resamples <= MAX_RESAMPLES:
        raise UsageError(f"--resamples must be in [1, {MAX_RESAMPLES}], got {n_resamples}")
    sweep_dir = Path(sweep_dir)
    manifest = read_manifest(sweep_dir)
    rows, types = read_results(sweep_dir)
    spec = manifest["spec"]
    grid = list(spec["grid"])
    try:
        success = get_experiment(spec["experiment"]).success_metrics
    except ValueError:  # the experiment's extra is not installed here: the table is still data
        success = ()
    owner = OutputDir(out if out is not None else sweep_dir / "report", force=force, link_ok=out is not None)
    summaries = summarise(rows, types, grid, success, n_resamples=n_resamples)
    figures = _figure_names(summaries, grid)
    owner.claim("summary.csv", "report.md", "report.html", *figures.values())
    summary, header = summary_rows(summaries, grid)
    owner.write_csv("summary.csv", summary, header)
    sections = [_intro_section(manifest, rows, n_resamples)]
    sections += [_metric_section(s, grid, owner, figures.get(s.name)) for s in summaries]
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        sections.append(_failed_section(failed))
    return _write_report(owner, f"Sweep {md_literal(spec['name'] or spec['experiment'])}", sections)


MAX_RESAMPLES = 1_000_000


def _figure_names(summaries: list[MetricSummary], grid: list[str]) -> dict[str, str]:
    if len(grid) not in (1, 2):
        return {}
    names: dict[str, str] = {}
    for s in summaries:
        stem = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in s.name)
        name = f"{stem}.png"
        while name in names.values():  # two non-ASCII names may map to one stem
            name = f"{stem}_{len(names)}.png"
        names[s.name] = name
    return names


def _intro_section(manifest: dict[str, Any], rows: list[dict[str, Any]], n_resamples: int):
    from asrn.reporting import Section

    spec = manifest["spec"]
    n_ok = sum(r["status"] == "ok" for r in rows)
    n_failed = len(rows) - n_ok
    intro = [
        f"Experiment {md_literal(spec['experiment'])}, {manifest['n_cells']} cell(s) x {len(spec['seeds'])} seeds = "
        f"{len(rows)} units: {n_ok} finished, {n_failed} failed. asrn {md_literal(manifest['asrn_version'])}, "
        f"spec digest {manifest['spec_digest'][:12]}, seeding {md_literal(spec['seeding'])}.",
    ]
    if spec.get("description"):
        intro.append(f"Description: {md_literal(spec['description'])}")
    fixed = ", ".join(f"{k} = {md_literal(repr(v))}" for k, v in spec["params"].items()) or "none (experiment defaults)"
    varied = ", ".join(f"{k} ({len(v)} values)" for k, v in spec["grid"].items()) or "none"
    intro.append(f"Fixed parameters: {fixed}. Grid: {varied}.")
    intro.append(
        "Intervals are 95%. Fractions: Wilson score intervals. Numbers: percentile bootstrap over "
        f"seeds ({n_resamples} resamples) for the mean, the median and the interquartile mean (IQM), "
        "per cell: the cells are different settings, so no number is pooled across them. Every "
        "number is in summary.csv beside this report."
    )
    return Section("Sweep", text="\n\n".join([*_marks(manifest, spec), *intro]))


def _marks(manifest: dict[str, Any], spec: dict[str, Any]) -> list[str]:
    """The first words for a smoke sweep and for a resumed one (a pass finished what an earlier one left)."""
    marks = []
    if bool(spec["params"].get("smoke")) or any(bool(v) for v in spec["grid"].get("smoke", [])):
        smoke = "it checks that the units run; its numbers, from runs of seconds, say nothing about the experiment"
        marks.append(f"**This is a smoke sweep** (`smoke = true`): {smoke}.")
    passes = manifest.get("passes")
    for i, p in enumerate(passes if isinstance(passes, list) else []):
        kept, ran = (p.get("kept"), p.get("ran")) if isinstance(p, dict) else (None, None)
        if isinstance(kept, int) and isinstance(ran, int) and kept > 0 and (ran > 0 or i == 0):
            marks.append(
                f"**Resumed**: the table was completed over more than one pass of `asrn sweep` ({kept} units kept "
                f"from an earlier pass, {ran} run by a later one, with `--resume`); it is the table an "
                "uninterrupted sweep writes."
            )
            break
    return marks


def _metric_section(s: MetricSummary, grid: list[str], owner: OutputDir, figure: str | None):
    from asrn.reporting import Section, format_estimate

    figures = []
    if figure is not None and len(grid) == 1:
        figures.append(plot_line(s, grid[0], owner.path / figure, owner))
    elif figure is not None:
        figures.append(plot_heatmap(s, grid, owner.path / figure, owner))
    table = []
    for cs in s.cells:
        row = {k: _cell_text(cs.values[k]) for k in grid}
        row["seeds"] = str(cs.n)
        for stat, est in cs.estimates.items():
            row[stat] = format_estimate(est)
        table.append(row)
    text = f"{s.label}, per cell over seeds."
    if len(grid) > 2:
        text += " Figures are drawn for grids of one or two parameters; this one has more."
    return Section(s.name, text=text, figures=figures, table=table)


def _cell_text(value: Any) -> str:
    return md_literal(value) if isinstance(value, str) else _value_text(value)


def _failed_section(failed: list[dict[str, Any]]):
    from asrn.reporting import Section

    shown = failed[:50]
    more = f" (first {len(shown)} of {len(failed)})" if len(failed) > len(shown) else ""
    return Section(
        "Failed units",
        text=f"Units without a result{more}; `asrn sweep ... --resume` retries them.",
        table=[{"unit": md_literal(r["unit"]), "error": md_literal(r["error"] or "")} for r in shown],
    )


def _write_report(owner: OutputDir, title: str, sections: list) -> tuple[Path, Path]:
    from asrn.reporting import write_report

    try:
        return write_report(owner.path, title, sections)
    finally:  # list what was written, even when the second file failed (a full disk)
        owner.settle()


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="turn a sweep directory into a figure + table report (statistics over seeds)",
        description="Read DIR/manifest.json and DIR/results.csv; write report.md, report.html, summary.csv "
        "and figures to DIR/report (or --out).",
        epilog="examples:\n  asrn report runs/fig5-small\n"
        "  asrn report runs/fig5-small --out /tmp/fig5-report --resamples 500 --force",
    )
    p.add_argument("dir", metavar="DIR", help="a sweep directory written by `asrn sweep`")
    p.add_argument("--out", default=None, metavar="DIR", help="where to write the report (default DIR/report)")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples per interval (default 2000)")
    p.add_argument("--force", action="store_true", help="replace a report an earlier run wrote there")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from asrn._io import clean_terminal

    md, html = build_report(args.dir, args.out, n_resamples=args.resamples, force=args.force)
    print(clean_terminal(f"wrote {md} and {html}"))
    return 0
