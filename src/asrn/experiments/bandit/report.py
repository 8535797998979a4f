"""The report of ``asrn reproduce``: each published outcome beside the measured one.

One section per figure folder found: what the figure shows, its parameters, its images and a
table whose rows come from the figure's :class:`FigureReport`. A published outcome that is a
count out of a small sample is compared through its own Wilson interval: consistent means the
two 95% intervals overlap. Every "no" says why, and a report of a ``--smoke`` run says first that
its numbers, from a handful of agents and pulls, cannot be compared with the paper's. The page
itself is written by :func:`asrn.reporting.write_report`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import read_json
from asrn.experiments.bandit.measures import fig5_border
from asrn.experiments.bandit.published import (
    FIG4_ENTRY_PULL,
    FIG4_EXIT_PULL,
    OUTCOMES,
    PUBLISHED_FIG5_GRID,
    Outcome,
    read_heatmap,
)
from asrn.experiments.bandit.tidy import read_csv, read_summary
from asrn.reporting import Section, write_report
from asrn.stats import format_estimate

Row = dict[str, str]


@dataclass(frozen=True)
class ReportInput:
    """What a figure's rows may read: the results folder, every figure's summary, the run record."""

    out: Path
    """The results folder."""
    summaries: dict[str, dict[str, Any]]
    """Figure name -> its ``summary.json``, for every figure folder found."""
    meta: dict[str, Any]
    """``reproduce.json`` (empty when absent)."""


@dataclass(frozen=True)
class FigureReport:
    """How one figure is reported: the text before its images, the rows of its table."""

    about: str
    """What the figure shows and how its outcomes are read."""
    rows: Callable[[str, ReportInput], list[Row]]
    """``rows(figure name, input)``: the table."""
    wall_time: bool = False
    """Add the run's wall time to the text (the grids)."""
    images: tuple[str, ...] = field(default=())
    """Images of the folder shown before the figure's own (``fig5-beside.png``)."""


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _interval(e: dict[str, Any]) -> str:
    return format_estimate(e, 3)


def outcome_row(outcome: Outcome, summary: dict[str, Any]) -> Row:
    """One published outcome beside its measured estimate, with the verdict (intervals overlap)."""
    est = outcome.measured(summary)
    if est is None or est.get("value") is None:
        measured, verdict = "n/a (empty group)", "-"
    else:
        measured = _interval(est)
        lo, hi = outcome.accepted if outcome.accepted else (-math.inf, math.inf)
        verdict = "yes" if est["low"] <= hi and est["high"] >= lo else _no_outside(est, lo, hi)
    return {
        "quantity": outcome.quantity,
        "published": outcome.published,
        "measured [95% CI]": measured,
        "consistent": verdict,
    }


def _no_outside(est: dict[str, Any], lo: float, hi: float) -> str:
    """A "no" with its reason: where the measured interval lies against the published range."""
    side = "above" if est["low"] > hi else "below"
    return f"no: the measured interval lies {side} the published range [{_fmt(lo)}, {_fmt(hi)}]"


def outcome_rows(name: str, data: ReportInput) -> list[Row]:
    """The rows of the figure's published outcomes (:data:`~asrn.experiments.bandit.published.OUTCOMES`)."""
    return [outcome_row(o, data.summaries[name]) for o in OUTCOMES[name]]


def _row(quantity: str, published: str, measured: str, consistent: str = "-") -> Row:
    return {"quantity": quantity, "published": published, "measured [95% CI]": measured, "consistent": consistent}


def fig4_rows(name: str, data: ReportInput) -> list[Row]:
    """The trap pulls of the agent shown, the qualitative pattern, and how often agents show it."""
    summary = data.summaries[name]
    entries, exits = summary["trap_entries"], summary["trap_exits"]
    if not entries:
        pattern = "no: the agent shown never enters the trap"
    elif not any(x > entries[0] for x in exits):
        pattern = "no: the agent shown never leaves the trap after entering it"
    else:
        pattern = "yes"
    agent = summary.get("agent", 0)
    rows = [
        _row(
            f"pulls where the agent shown (agent {agent}) enters the trap (Q_r < Q_l)",
            str(FIG4_ENTRY_PULL),
            ", ".join(map(str, entries)) or "none",
        ),
        _row(
            "pulls where it leaves it (complementary error)", str(FIG4_EXIT_PULL), ", ".join(map(str, exits)) or "none"
        ),
        _row("enters the trap early, leaves it later", "yes", pattern.split(":")[0], pattern),
    ]
    n = summary.get("candidates", 1)
    for key, label in (
        ("fraction_entering_trap", "fraction of agents entering the trap"),
        ("fraction_entering_and_leaving", "fraction entering and leaving it"),
    ):
        if key in summary:
            quantity = f"{label} within {summary['pulls']} pulls ({n} agents)"
            rows.append(_row(quantity, "- (one agent shown)", _interval(summary[key])))
    return rows


def _border_picks(summary: dict[str, Any]) -> list[int]:
    n = len(summary["grid"]["sigma_left"])
    return sorted({0, n // 4, n // 2, (3 * n) // 4, n - 1})


def _border_rows(plain: dict[str, Any] | None, noised: dict[str, Any] | None) -> list[Row]:
    source = plain or noised
    assert source is not None
    sl = source["grid"]["sigma_left"]
    beyond = f"> {source['grid']['sigma_right'][-1]:g} (beyond the grid)"
    rows = []
    for i in _border_picks(source):
        row = {"sigma_left": f"{sl[i]:g}"}
        for label, summary in (("no ASRN", plain), ("ASRN", noised)):
            if summary:
                b = summary["border_sigma_right"][i]
                row[f"border sigma_right, {label}"] = beyond if b is None else _fmt(b, 2)
        rows.append(row)
    return rows


def _border_moves_row(summary: dict[str, Any]) -> Row:
    border = _border_rows(summary, None)
    # A row whose border lies beyond the grid counts as further right than any inside it.
    values = [math.inf if b is None else b for b in (summary["border_sigma_right"][i] for i in _border_picks(summary))]
    path = ", ".join(f"{r['sigma_left']} -> {r['border sigma_right, no ASRN']}" for r in border)
    if not math.isfinite(values[0]):
        moving = "no: at the smallest sigma_left the border already lies beyond the grid"
    elif not all(b >= a for a, b in zip(values, values[1:], strict=False)):
        moving = "no: the border moves left somewhere along sigma_left"
    else:
        moving = "yes"
    return _row(f"border moves right as sigma_left grows: {path}", "yes", moving.split(":")[0], moving)


def _border_difference(pub: np.ndarray, ours: np.ndarray, sr: np.ndarray, agents: int, rng) -> np.ndarray:
    """Published - measured border of one row under a parametric bootstrap (binomial cell counts)."""
    n_pub = PUBLISHED_FIG5_GRID[4]
    diffs = [
        fig5_border(sr, rng.binomial(n_pub, pub) / n_pub) - fig5_border(sr, rng.binomial(agents, ours) / agents)
        for _ in range(1000)
    ]
    diffs = np.asarray(diffs)
    return diffs[np.isfinite(diffs)]


def published_fig5_rows(fig_dir: Path, summary: dict[str, Any], png: Path) -> list[Row]:
    """Fig 5's border beside the published image's, read by colour (50 agents per cell there).

    The interval is that of the difference published - measured under a parametric bootstrap
    (each cell's count redrawn from a binomial at its observed fraction, for both grids). Empty
    unless the grid is the published one.
    """
    rows_n, left_step, cols_n, right_step, n_pub = PUBLISHED_FIG5_GRID
    sl = np.asarray(summary["grid"]["sigma_left"])
    sr = np.asarray(summary["grid"]["sigma_right"])
    if (sl.size, sr.size) != (rows_n, cols_n) or not (
        np.allclose(sr[1] - sr[0], right_step) and np.allclose(sl[1] - sl[0], left_step)
    ):
        return []
    pub = np.clip(np.round(read_heatmap(png, rows_n, cols_n, vmax=n_pub)), 0, n_pub) / n_pub
    ours = read_csv(fig_dir / "fig5.csv")["n_right"].reshape(rows_n, cols_n) / summary["agents"]
    rng = np.random.default_rng(0)
    rows = []
    for i in _border_picks(summary):
        b_pub, b_ours = fig5_border(sr, pub[i]), fig5_border(sr, ours[i])
        diffs = _border_difference(pub[i], ours[i], sr, summary["agents"], rng)
        if not (math.isfinite(b_pub) and math.isfinite(b_ours)) or diffs.size < 500:
            continue
        lo, hi = np.quantile(diffs, [0.025, 0.975])
        rows.append(
            _row(
                f"border sigma_right at sigma_left = {sl[i]:g} (published read from {png.name})",
                f"{b_pub:.2f}",
                f"{b_ours:.2f} (published - measured {b_pub - b_ours:+.2f}, 95% interval [{lo:+.2f}, {hi:+.2f}])",
                "yes" if lo <= 0.0 <= hi else "no: the interval of the difference excludes 0",
            )
        )
    return rows


def fig5_rows(name: str, data: ReportInput) -> list[Row]:
    """Fig 5's published outcomes, the border's direction, and the published image's border if given."""
    summary = data.summaries[name]
    rows = [*outcome_rows(name, data), _border_moves_row(summary)]
    png = data.meta.get("published_fig5")
    if png and Path(png).is_file():
        rows += published_fig5_rows(data.out / name, summary, Path(png))
    return rows


def fig5_asrn_rows(name: str, data: ReportInput) -> list[Row]:
    """The border with ASRN beside the one without (when fig 5 was run too)."""
    return _border_rows(data.summaries.get("fig5"), data.summaries[name])


def _params(summary: dict[str, Any]) -> str:
    parts = [f"preset {summary['preset']}", f"{summary['agents']} agent(s) x {summary['pulls']} pulls"]
    if "arms" in summary:
        a = summary["arms"]
        parts.append(
            f"arms mu/sigma {a['mu_left']:g}/{a['sigma_left']:g} (left), {a['mu_right']:g}/{a['sigma_right']:g} (right)"
        )
    lr = summary["learner"]
    parts.append(
        f"alpha {lr['alpha']:g}, gamma {lr['gamma']:g}, epsilon {lr['epsilon']:g} decayed by {lr['epsilon_decay']:g}, "
        f"bootstrap {lr['bootstrap']}, init {lr['init']}"
    )
    if summary.get("asrn"):
        parts.append(
            f"ASRN K = {summary['asrn']['calibration']}, {summary['asrn']['n_bins']} {summary['asrn']['binning']} bins"
        )
    if "box" in summary:
        parts.append(f"box filter {summary['box']}")
    return "; ".join(parts) + "."


SMOKE_NOTE = (
    "**This is a smoke run** (`--smoke`: 4 agents, 200 pulls, a 3 x 3 grid). It checks that every figure's "
    "code runs; its numbers mean nothing: the trap needs thousands of pulls to close and 4 agents give "
    "intervals almost as wide as [0, 1], so its yes and no below are not a comparison with the paper. "
    "Run `asrn reproduce all` for that."
)
"""The first section of a report of ``asrn reproduce --smoke``."""


def wall_time_lines(wall: dict[str, float]) -> list[str]:
    """The report's lines of wall times: the compile apart from the runs, and the total split in two."""
    compile_s = wall.get("compile")
    lines = []
    for key, value in wall.items():
        if key == "compile":
            lines.append(f"- compile: {value:.1f} s (the simulator's kernels: compiled, or loaded from numba's cache)")
        elif key == "total" and compile_s is not None:
            lines.append(f"- total: {value:.1f} s ({compile_s:.1f} s compile, {value - compile_s:.1f} s running)")
        else:
            lines.append(f"- {key}: {value:.1f} s")
    return lines


def _run_section(meta: dict[str, Any]) -> Section:
    lines = wall_time_lines(meta.get("wall_time_s", {}))
    text = (
        f"Command: `{meta.get('command') or 'asrn reproduce'}` (seed {meta.get('seed')}, "
        f"{meta.get('threads')} thread(s)).\n\n" + "\n".join(lines)
    )
    return Section("Run", text=text)


def _figure_section(name: str, spec: FigureReport, data: ReportInput) -> Section:
    s = data.summaries[name]
    text = spec.about + "\n\n" + _params(s)
    if spec.wall_time:
        text += f"\n\nWall time of the grid: {s['wall_time_s']:.1f} s ({s['agent_steps'] / 1e9:.3g}e9 agent-steps)."
    fig_dir = data.out / name
    images = [fig_dir / f for f in spec.images] + [fig_dir / f"{name}.png", fig_dir / f"{name}.pdf"]
    return Section(name, text=text, figures=[p for p in images if p.is_file()], table=spec.rows(name, data))


def write_figures_report(out: Path, figures: Sequence[tuple[str, FigureReport]]) -> tuple[Path, Path]:
    """``out/report.md`` and ``out/report.html`` from every figure folder of ``figures`` found in ``out``."""
    summaries = {name: read_summary(out / name) for name, _ in figures if (out / name / "summary.json").is_file()}
    meta = read_json(out / "reproduce.json") if (out / "reproduce.json").is_file() else {}
    data = ReportInput(out=out, summaries=summaries, meta=meta)
    sections = [_run_section(meta)] if meta else []
    if "--smoke" in str(meta.get("command", "")).split():
        sections.insert(0, Section("Smoke run", text=SMOKE_NOTE))
    sections += [_figure_section(name, spec, data) for name, spec in figures if name in summaries]
    return write_report(out, "Bandit figures of the paper, reproduced", sections)
