"""The bandit figures' runs: the fast simulator, then a tidy CSV and a ``summary.json`` per figure.

The simulator (:func:`asrn.learners.fast.simulate`, compiled with numba) is imported when a run
starts, so that the command line's help and the table of figures import no compiler.

Each run takes the preset, the folders of the figures it should write (``{name: folder}``), the
:class:`numpy.random.SeedSequence` of its agents (from :mod:`asrn.experiments.bandit.figures`,
which gives figures that share runs one seed) and a progress callback. "Without" and "with ASRN"
runs use the same seed, so they are the same agents on the same draws until ASRN starts noising.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from asrn.experiments.bandit.config import BanditPreset, CurveFigure, GridFigure
from asrn.experiments.bandit.measures import fig3_windows, fig5_border, fraction, pooled_ratio, trap_events
from asrn.experiments.bandit.published import FIG5_REGIONS
from asrn.experiments.bandit.tidy import write_csv, write_summary
from asrn.learners.tabular import initial_q

if TYPE_CHECKING:
    from asrn.learners.fast import FastRun

Progress = Callable[[int], None]
"""Called with a number of agent-steps just simulated."""
Summaries = dict[str, dict[str, Any]]
"""Figure name -> its summary (as written to ``summary.json``)."""


def _no_progress(n: int) -> None:
    pass


def _simulate(*args, **kwargs) -> FastRun:
    from asrn.learners.fast import simulate

    return simulate(*args, **kwargs)


def _run_curves(fig: CurveFigure, seed: np.random.SeedSequence, record: str, windows=()) -> tuple[FastRun, FastRun]:
    common = dict(seed=seed, record=record, windows=windows)
    without = _simulate(fig.learner, fig.arms, fig.agents, fig.pulls, **common)
    with_ = _simulate(fig.learner, fig.arms, fig.agents, fig.pulls, asrn=fig.asrn, **common)
    return without, with_


def _curve_common(preset: BanditPreset, fig: CurveFigure) -> dict[str, Any]:
    return {
        "preset": preset.name,
        "agents": fig.agents,
        "pulls": fig.pulls,
        "box": fig.box_used,
        "arms": asdict(fig.arms),
        "learner": asdict(fig.learner),
        "asrn": asdict(fig.asrn),
    }


def _both(without: np.ndarray, with_: np.ndarray) -> dict[str, Any]:
    return {"without_asrn": without, "with_asrn": with_}


def run_fig1(
    preset: BanditPreset, dirs: Mapping[str, Path], seed: np.random.SeedSequence, progress: Progress = _no_progress
) -> Summaries:
    """Fig 1: every agent's raw reward per pull, without and with ASRN (traces)."""
    fig, fig_dir = preset.fig1, dirs["fig1"]
    without, with_ = _run_curves(fig, seed, record="trace")
    progress(2 * fig.agents * fig.pulls)
    T, A = fig.pulls, fig.agents
    columns = {"pull": np.repeat(np.arange(T), A), "agent": np.tile(np.arange(A), T)}
    write_csv(
        fig_dir / "fig1.csv", {**columns, "reward_without": without.reward.ravel(), "reward_with": with_.reward.ravel()}
    )
    k = fig.box_used
    # "Ends at reward 0": the last smoothing window holds only zero rewards (the agent pulls the
    # deterministic left arm every time: it is in the trap).
    at_zero = [int(np.all(run.reward[-k:] == 0.0, axis=0).sum()) for run in (without, with_)]
    summary = {
        "figure": "fig1",
        **_curve_common(preset, fig),
        "fraction_at_zero_reward_end": _both(fraction(at_zero[0], A), fraction(at_zero[1], A)),
        "final_fraction_right": _both(
            float(without.final_prefers_right.mean()), float(with_.final_prefers_right.mean())
        ),
    }
    return {"fig1": write_summary(fig_dir, summary)}


def _fig2_files(fig_dir: Path, common: dict[str, Any], without: FastRun, with_: FastRun) -> dict[str, Any]:
    pulls = np.arange(len(without.fraction_right))
    columns = {"pull": pulls, "fraction_right_without": without.fraction_right}
    write_csv(fig_dir / "fig2.csv", {**columns, "fraction_right_with": with_.fraction_right})
    agents = common["agents"]
    summary = {
        "figure": "fig2",
        **common,
        "final_fraction_right": _both(
            float(without.final_prefers_right.mean()), float(with_.final_prefers_right.mean())
        ),
        "final_fraction_right_ci": _both(
            fraction(without.final_prefers_right.sum(), agents), fraction(with_.final_prefers_right.sum(), agents)
        ),
    }
    return write_summary(fig_dir, summary)


def _fig3_files(fig_dir: Path, common: dict[str, Any], without: FastRun, with_: FastRun) -> dict[str, Any]:
    (lr_wo, ll_wo), (lr_w, ll_w) = without.mean_loss(), with_.mean_loss()
    losses = {"loss_right_without": lr_wo, "loss_left_without": ll_wo, "loss_right_with": lr_w, "loss_left_with": ll_w}
    write_csv(fig_dir / "fig3.csv", {"pull": np.arange(len(lr_wo)), **losses})
    levels: dict[str, Any] = {}
    for w, (name, (lo, hi)) in enumerate(fig3_windows(common["pulls"]).items()):
        for label, run in (("without_asrn", without), ("with_asrn", with_)):
            st = run.window_stats[:, w]
            levels[f"{label}_{name}"] = {
                "pulls": [lo, hi],
                "right": pooled_ratio(st[:, 0], st[:, 1], seed=w),
                "left": pooled_ratio(st[:, 2], st[:, 3], seed=w + 10),
            }
    last_right = np.flatnonzero(without.n_right > 0)
    summary = {
        "figure": "fig3",
        **common,
        "loss_levels": levels,
        "last_pull_with_right_preferring_agent_without_asrn": int(last_right[-1]) if last_right.size else None,
    }
    return write_summary(fig_dir, summary)


def run_fig23(
    preset: BanditPreset, dirs: Mapping[str, Path], seed: np.random.SeedSequence, progress: Progress = _no_progress
) -> Summaries:
    """Figs 2 and 3 from one pair of runs: fraction preferring right, and mean loss by preference.

    ``dirs`` maps ``"fig2"`` and/or ``"fig3"`` to their folders.
    """
    fig = preset.fig2
    windows = list(fig3_windows(fig.pulls).values())
    without, with_ = _run_curves(fig, seed, record="summary", windows=windows)
    progress(2 * fig.agents * fig.pulls)
    common = _curve_common(preset, fig)
    files = {"fig2": _fig2_files, "fig3": _fig3_files}
    return {name: files[name](dirs[name], common, without, with_) for name in files if name in dirs}


def _shown_agent(events: list[tuple[list[int], list[int]]], pulls: int) -> tuple[int, list[bool], list[bool]]:
    entered = [bool(e) for e, _ in events]
    left_again = [bool(e) and any(x > e[0] for x in xs) for e, xs in events]
    early = [ok and events[a][0][0] < pulls // 2 for a, ok in enumerate(left_again)]
    shown = next((a for flags in (early, left_again, entered) for a, ok in enumerate(flags) if ok), 0)
    return shown, entered, left_again


def run_fig4(
    preset: BanditPreset, dirs: Mapping[str, Path], seed: np.random.SeedSequence, progress: Progress = _no_progress
) -> Summaries:
    """Fig 4: one agent's Q_right and Q_left without exploration, its entries into and exits from the trap.

    One run of 400 pulls enters the trap only sometimes, so ``candidates`` agents run and the figure
    shows the first of them (by index) that enters the trap in the first half of the pulls and
    later leaves it (else the first that enters and leaves, else the first that enters, else
    agent 0); how often agents do so is reported with Wilson intervals.
    """
    fig, fig_dir = preset.fig4, dirs["fig4"]
    run = _simulate(fig.learner, fig.arms, fig.candidates, fig.pulls, seed=seed, record="trace")
    progress(fig.candidates * fig.pulls)
    q0 = initial_q(fig.learner, fig.arms, 1, np.random.default_rng(0))
    events = [trap_events(np.vstack([q0, run.q[:, a]])) for a in range(fig.candidates)]
    shown, entered, left_again = _shown_agent(events, fig.pulls)
    q = run.q[:, shown]
    write_csv(fig_dir / "fig4.csv", {"pull": np.arange(fig.pulls), "q_right": q[:, 1], "q_left": q[:, 0]})
    first_entries = [e[0] for e, _ in events if e]
    summary = {
        "figure": "fig4",
        "preset": preset.name,
        "agents": 1,
        "candidates": fig.candidates,
        "agent": shown,
        "selection": "first agent entering the trap in the first half of the pulls and leaving it later",
        "pulls": fig.pulls,
        "arms": asdict(fig.arms),
        "learner": asdict(fig.learner),
        "trap_entries": events[shown][0],
        "trap_exits": events[shown][1],
        "fraction_entering_trap": fraction(sum(entered), fig.candidates),
        "fraction_entering_and_leaving": fraction(sum(left_again), fig.candidates),
        "median_first_entry_pull": float(np.median(first_entries)) if first_entries else None,
    }
    return {"fig4": write_summary(fig_dir, summary)}


def _grid_counts(grid: GridFigure, seed: np.random.SeedSequence, with_asrn: bool, progress: Progress) -> np.ndarray:
    """Agents preferring right per cell. One sigma_left row per call (for the progress bar); agents
    are numbered over the whole grid, so the numbers are those of one call."""
    from asrn._validate import check_memory

    # the counts, and the figure's and table's copies of them
    check_memory(32.0 * grid.n_left * grid.n_right, f"fig 5's grid of {grid.n_left} x {grid.n_right} cells")
    counts = np.empty((grid.n_left, grid.n_right), dtype=np.int64)
    for i in range(grid.n_left):
        run = _simulate(
            grid.learner,
            grid.row(i),
            grid.agents,
            grid.pulls,
            seed=seed,
            asrn=grid.asrn if with_asrn else None,
            record="final",
            agent_offset=i * grid.n_right * grid.agents,
        )
        counts[i] = run.final_prefers_right.reshape(grid.n_right, grid.agents).sum(axis=1)
        progress(grid.n_right * grid.agents * grid.pulls)
    return counts


def _regions(grid: GridFigure, counts: np.ndarray) -> dict[str, Any]:
    sl, sr = grid.sigma_left, grid.sigma_right
    regions = {}
    for name, ((l0, l1), (r0, r1)) in FIG5_REGIONS.items():
        mask = ((sl >= l0) & (sl < l1))[:, None] & ((sr >= r0) & (sr < r1))[None, :]
        cells = int(mask.sum())
        regions[name] = {
            "sigma_left": [l0, l1],
            "sigma_right": [r0, r1],
            "cells": cells,
            "fraction_right": fraction(counts[mask].sum(), cells * grid.agents) if cells else None,
        }
    return regions


def run_fig5(
    preset: BanditPreset,
    dirs: Mapping[str, Path],
    seed: np.random.SeedSequence,
    progress: Progress = _no_progress,
    with_asrn: bool = False,
) -> Summaries:
    """Fig 5 (or fig5-asrn, ``with_asrn=True``): agents preferring right after the last pull, per grid cell."""
    grid = preset.fig5
    name = "fig5-asrn" if with_asrn else "fig5"
    start = time.perf_counter()
    counts = _grid_counts(grid, seed, with_asrn, progress)
    wall = time.perf_counter() - start
    sl, sr = grid.sigma_left, grid.sigma_right
    cells = {"sigma_left": np.repeat(sl, grid.n_right), "sigma_right": np.tile(sr, grid.n_left)}
    write_csv(
        dirs[name] / f"{name}.csv", {**cells, "agents": np.full(counts.size, grid.agents), "n_right": counts.ravel()}
    )
    summary = {
        "figure": name,
        "preset": preset.name,
        "asrn": asdict(grid.asrn) if with_asrn else None,
        "agents": grid.agents,
        "pulls": grid.pulls,
        "learner": asdict(grid.learner),
        "mu_left": grid.mu_left,
        "mu_right": grid.mu_right,
        "grid": {"sigma_left": sl.tolist(), "sigma_right": sr.tolist()},
        "agent_steps": grid.agent_steps,
        "wall_time_s": wall,
        "agent_steps_per_s": grid.agent_steps / wall,
        # null where a row never falls below one half (the border lies beyond the grid)
        "border_sigma_right": [None if np.isnan(b) else b for b in (fig5_border(sr, f) for f in counts / grid.agents)],
        "regions": _regions(grid, counts),
    }
    return {name: write_summary(dirs[name], summary)}
