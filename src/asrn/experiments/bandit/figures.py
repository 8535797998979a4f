"""The table of bandit figures, and the loop that runs, plots and reports what it lists.

:data:`RUNS` lists the simulations (fig 2 and fig 3 share one pair of runs, fig5-asrn is fig 5's
grid with ASRN on), :data:`FIGURES` the figures: the run that makes each, its plot, its report
and so the files it writes. Everything else reads these two tables: the names the command line
accepts, the progress bar's total, the seeds, the files a run may replace
(:func:`planned_files`), the report. Adding a figure is one entry in each.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from asrn._validate import check_int
from asrn.experiments.bandit import plot, run
from asrn.experiments.bandit.config import BanditPreset
from asrn.experiments.bandit.report import (
    FigureReport,
    fig4_rows,
    fig5_asrn_rows,
    fig5_rows,
    outcome_rows,
    write_figures_report,
)


@dataclass(frozen=True)
class Run:
    """One simulation of the fast simulator; it writes the data of one or more figures."""

    name: str
    """Its name in the wall times of ``reproduce.json``."""
    seed_key: int
    """Mixed with the root seed into the run's :class:`numpy.random.SeedSequence`."""
    agent_steps: Callable[[BanditPreset], int]
    """Pulls of all its agents together (the progress bar's share)."""
    simulate: Callable[..., run.Summaries]
    """``simulate(preset, dirs, seed_sequence, progress)``, with ``dirs`` ``{figure: folder}``."""

    def seed(self, seed: int) -> np.random.SeedSequence:
        """The run's seed from the root seed."""
        return np.random.SeedSequence([check_int("seed", seed), self.seed_key])


@dataclass(frozen=True)
class Combined:
    """A figure drawn from two figures' folders into the folder of the second, whenever a run
    writes either of them and both are there."""

    name: str
    """File stem of the image (PNG and PDF)."""
    needs: tuple[str, str]
    """The two figures it reads."""
    plot: Callable[[Path, Path], list[Path]]
    """``plot(first folder, second folder)``."""

    @property
    def files(self) -> tuple[Path, ...]:
        """The files it writes, relative to the results folder."""
        return tuple(Path(self.needs[1]) / f"{self.name}.{ext}" for ext in ("png", "pdf"))


@dataclass(frozen=True)
class Figure:
    """One figure: the run that makes it, how it is drawn and reported."""

    name: str
    """Its folder name and file stem."""
    run: Run
    """The run that writes its data."""
    plot: Callable[[Path], list[Path]]
    """Draws it from its folder."""
    report: FigureReport
    """Its section of the report."""

    @property
    def files(self) -> tuple[Path, ...]:
        """The files it writes, relative to the results folder."""
        return tuple(
            Path(self.name) / f for f in (f"{self.name}.csv", "summary.json", f"{self.name}.png", f"{self.name}.pdf")
        )


def _curve_steps(preset: BanditPreset, which: str) -> int:
    fig = getattr(preset, which)
    return 2 * fig.agents * fig.pulls


RUNS: dict[str, Run] = {
    r.name: r
    for r in (
        Run("fig1", 1, partial(_curve_steps, which="fig1"), run.run_fig1),
        Run("fig2+fig3", 2, partial(_curve_steps, which="fig2"), run.run_fig23),
        Run("fig4", 4, lambda p: p.fig4.candidates * p.fig4.pulls, run.run_fig4),
        Run("fig5", 5, lambda p: p.fig5.agent_steps, run.run_fig5),
        Run("fig5-asrn", 5, lambda p: p.fig5.agent_steps, partial(run.run_fig5, with_asrn=True)),
    )
}
"""The simulations, in the order they run. fig5-asrn shares fig 5's seed: the same agents."""

FIG5_BESIDE = Combined("fig5-beside", ("fig5", "fig5-asrn"), plot.plot_fig5_beside)

_FIG5_ABOUT = (
    "Agents preferring right after the last pull, per (sigma_left, sigma_right) cell, without ASRN. Wilson "
    "intervals pool the agents of a region's cells. The border is the sigma_right where a row's fraction first "
    "falls below 1/2."
)

FIGURES: dict[str, Figure] = {
    f.name: f
    for f in (
        Figure(
            "fig1",
            RUNS["fig1"],
            plot.plot_fig1,
            FigureReport(
                "Raw reward of each agent (the first ten drawn), smoothed. A published outcome that is a count "
                "out of a small sample (10 agents here, 100 in fig 2) is compared through its own Wilson interval: "
                "consistent means the two 95% intervals overlap. Published: every agent ends at reward 0 "
                "without ASRN; with it most stay near 1. An agent is counted at reward 0 when every reward in its "
                "last smoothing window is 0 (it pulls the deterministic left arm). The published panels label the "
                "axes the other way round (x 'reward', y 'episode'); here x is the pull.",
                outcome_rows,
            ),
        ),
        Figure(
            "fig2",
            RUNS["fig2+fig3"],
            plot.plot_fig2,
            FigureReport(
                "Fraction of agents whose greedy choice is the interesting (right) arm, per pull (smoothed); "
                "the bands and the table's intervals are Wilson 95% intervals of a fraction of the run's agents.",
                outcome_rows,
            ),
        ),
        Figure(
            "fig3",
            RUNS["fig2+fig3"],
            plot.plot_fig3,
            FigureReport(
                "Mean loss |Q_new - Q_old| among agents preferring right and among those preferring left, per pull "
                "(smoothed; a curve stops where its group is empty). Levels are pooled over agent-pulls in a "
                "window, with bootstrap intervals resampling agents.",
                outcome_rows,
            ),
        ),
        Figure(
            "fig4",
            RUNS["fig4"],
            plot.plot_fig4,
            FigureReport(
                "One agent, no exploration. Dotted lines mark the pulls after which its greedy preference flips. "
                "The published run is one draw: its pulls (40, 320) are not expected again, only the pattern. Most "
                "agents never enter the trap within 400 pulls, so many run and the figure shows the first (by "
                "index) that enters the trap and leaves it again; the table says how often that happens.",
                fig4_rows,
            ),
        ),
        Figure("fig5", RUNS["fig5"], plot.plot_fig5, FigureReport(_FIG5_ABOUT, fig5_rows, True)),
        Figure(
            "fig5-asrn",
            RUNS["fig5-asrn"],
            plot.plot_fig5_asrn,
            FigureReport(
                "The same grid and agents with ASRN on (not in the paper): where ASRN moves the border.",
                fig5_asrn_rows,
                True,
                (f"{FIG5_BESIDE.name}.png",),
            ),
        ),
    )
}
"""The figures, in the paper's order (and the report's)."""

NAMES = tuple(FIGURES)
"""Every figure name ``asrn reproduce`` accepts."""
RUN_FILES = ("reproduce.json", "report.md", "report.html")
"""Files a run writes at the top of its results folder, beside the figure folders."""


COMBINED = (FIG5_BESIDE,)
"""The figures drawn from two folders."""


def _combined(names: list[str], out: Path | None) -> list[Combined]:
    """The combined figures a run of ``names`` into ``out`` draws: one of their figures is run, and
    the other is run too or already in ``out``."""
    there = set(names) | ({n for n in NAMES if (out / n / "summary.json").is_file()} if out else set())
    return [c for c in COMBINED if set(c.needs) & set(names) and set(c.needs) <= there]


def planned_files(names: list[str], out: Path | None = None) -> list[Path]:
    """Every file a run of ``names`` into ``out`` writes, relative to ``out``: the one place that knows."""
    files = [f for n in names for f in FIGURES[n].files] + [f for c in _combined(names, out) for f in c.files]
    return files + [Path(f) for f in RUN_FILES]


def total_steps(preset: BanditPreset, names: list[str]) -> int:
    """Agent-steps of the runs ``names`` need (the progress bar's total)."""
    return sum(r.agent_steps(preset) for r in _runs(names))


def _runs(names: list[str]) -> list[Run]:
    wanted = {FIGURES[n].run.name for n in names}
    return [r for r in RUNS.values() if r.name in wanted]


def _compile_kernels(names: list[str]) -> None:
    """Compile (or load from numba's cache) the simulator kernels the runs ``names`` use, and only
    those, saying so before a compile (:func:`asrn.learners.fast.warm_up`)."""
    from asrn.learners.fast import warm_up

    wanted = {r.name for r in _runs(names)}
    if wanted & {"fig1", "fig2+fig3", "fig4"}:
        warm_up(2, full=True)  # traces and pull windows
    if "fig5" in wanted:
        warm_up(2, asrn=False)
    if "fig5-asrn" in wanted:
        warm_up(2, asrn=True)


def run_figures(
    preset: BanditPreset, names: list[str], out: Path, seed: int, progress: bool = True
) -> dict[str, float]:
    """Run and plot the figures ``names`` into ``out/<fig>/``; return the wall times: ``compile`` (the
    simulator's kernels compiled, or loaded from numba's cache, before the runs), each run's, and
    ``total`` (the compile included)."""
    from tqdm import tqdm

    start = time.perf_counter()
    _compile_kernels(names)  # before the bar: numba's first compile would show as 0% and an ETA of hours
    timings: dict[str, float] = {"compile": time.perf_counter() - start}
    bar_args = dict(unit="step", unit_scale=True, disable=not progress, desc="reproduce", file=sys.stderr)
    with tqdm(total=total_steps(preset, names), **bar_args) as bar:
        for r in _runs(names):
            t0 = time.perf_counter()
            bar.set_postfix_str(r.name)
            fig_dirs = {n: out / n for n in names if FIGURES[n].run is r}
            for d in fig_dirs.values():
                d.mkdir(parents=True, exist_ok=True)
            r.simulate(preset, fig_dirs, r.seed(seed), bar.update)
            for name, d in fig_dirs.items():
                FIGURES[name].plot(d)
            timings[r.name] = time.perf_counter() - t0
    for c in _combined(names, out):
        c.plot(*(out / n for n in c.needs))
    timings["total"] = time.perf_counter() - start
    return timings


def write_reproduce_report(out: Path) -> tuple[Path, Path]:
    """``out/report.md`` and ``out/report.html`` from every figure folder in ``out``."""
    return write_figures_report(out, [(f.name, f.report) for f in FIGURES.values()])
