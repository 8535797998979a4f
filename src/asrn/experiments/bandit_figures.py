"""The paper's bandit figures (1-5): experiment configs, runners and plots.

An experiment is data, a runner and a plot, kept apart (SPEC section 3):

- :class:`BanditPreset` holds one frozen config per figure. ``reference`` (the default) has the
  values the authors' program ran, which made the published images; ``paper`` has the values the
  paper's text states where it differs (fig 1's arms, learner and smoothing, fig 2's right arm).
- ``run_fig*`` run the fast simulator (:mod:`asrn.learners.fast`) and write, into one folder per
  figure, a tidy CSV of the unsmoothed per-pull data and a ``summary.json`` of its key numbers
  with 95% intervals (Wilson for fractions, bootstrap over agents for means);
- ``plot_fig*`` read only those files and draw the figure like the published one (PNG and PDF),
  smoothing with the box filter in 'valid' mode as the reference program did. A figure can be
  redrawn without rerunning.

Every agent learns with the reference learner of :mod:`asrn.learners.tabular`; with ASRN on, it
owns an ASRN instance calibrated on its own first tenth of the pulls (K = T / 10, quantile
binning, 10 bins, frozen fit). "Without" and "with ASRN" runs use the same seed, so they are the
same agents on the same draws until calibration ends.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from asrn._validate import check_int, check_real
from asrn.envs.bandit import BanditArms
from asrn.learners.fast import FastRun, simulate
from asrn.learners.tabular import TabularConfig
from asrn.reporting import save_figure
from asrn.scheme import ASRNConfig, read_json, write_json_atomic
from asrn.stats import Estimate, bootstrap_ci, wilson_interval

FIGURES = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig5-asrn")
Progress = Callable[[int], None]
"""Called with a number of agent-steps just simulated."""

_SEED_KEYS = {"fig1": 1, "fig2": 2, "fig3": 2, "fig4": 4, "fig5": 5, "fig5-asrn": 5}
"""Figures that share a key share their agents: fig 3 plots fig 2's runs; fig5-asrn is fig 5's grid
with ASRN on."""


# --------------------------------------------------------------------------------------------
# Configs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CurveFigure:
    """Agents followed pull by pull, without and with ASRN (figs 1, 2 and 3)."""

    agents: int
    """Independent agents per run."""
    pulls: int
    """Pulls per agent (T); ASRN calibrates on the first T / 10."""
    arms: BanditArms
    learner: TabularConfig
    box: int
    """Width of the box filter the plot smooths with ('valid' mode)."""
    n_bins: int = 10
    """ASRN bins (B)."""

    def __post_init__(self) -> None:
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=10 * self.n_bins)
        check_int("box", self.box, minimum=1)
        check_int("n_bins", self.n_bins, minimum=1)

    @property
    def asrn(self) -> ASRNConfig:
        return ASRNConfig(calibration=self.pulls // 10, n_bins=self.n_bins)

    @property
    def box_used(self) -> int:
        """The box width actually used: at most a fifth of the pulls, so a short run still plots."""
        return max(1, min(self.box, self.pulls // 5))


@dataclass(frozen=True)
class TrapFigure:
    """One agent without exploration, its two Q values pull by pull (fig 4)."""

    pulls: int = 400
    arms: BanditArms = BanditArms(0.0, 0.5, 1.0, 7.0)
    learner: TabularConfig = TabularConfig(epsilon=0.0)
    candidates: int = 1000
    """Agents run to find one that enters and leaves the trap (the figure shows one)."""

    def __post_init__(self) -> None:
        check_int("pulls", self.pulls, minimum=1)
        check_int("candidates", self.candidates, minimum=1)


@dataclass(frozen=True)
class GridFigure:
    """The heat map: agents preferring right after the last pull, per (sigma_left, sigma_right)
    cell (fig 5). ``sigma_left = i * left_step``, ``sigma_right = j * right_step``."""

    agents: int = 50
    pulls: int = 10000
    n_left: int = 50
    left_step: float = 0.2
    n_right: int = 50
    right_step: float = 0.4
    mu_left: float = 0.0
    mu_right: float = 1.0
    learner: TabularConfig = TabularConfig()
    n_bins: int = 10

    def __post_init__(self) -> None:
        check_int("agents", self.agents, minimum=1)
        check_int("pulls", self.pulls, minimum=10 * self.n_bins)
        check_int("n_left", self.n_left, minimum=1)
        check_int("n_right", self.n_right, minimum=1)
        check_real("left_step", self.left_step, low=0.0, low_open=True)
        check_real("right_step", self.right_step, low=0.0, low_open=True)

    @property
    def sigma_left(self) -> np.ndarray:
        return np.round(np.arange(self.n_left) * self.left_step, 10)

    @property
    def sigma_right(self) -> np.ndarray:
        return np.round(np.arange(self.n_right) * self.right_step, 10)

    @property
    def asrn(self) -> ASRNConfig:
        return ASRNConfig(calibration=self.pulls // 10, n_bins=self.n_bins)

    @property
    def agent_steps(self) -> int:
        return self.n_left * self.n_right * self.agents * self.pulls

    def row(self, i: int) -> list[BanditArms]:
        """The cells of row ``i`` (one sigma_left), in sigma_right order."""
        sl = float(self.sigma_left[i])
        return [BanditArms(self.mu_left, sl, self.mu_right, float(sr)) for sr in self.sigma_right]


@dataclass(frozen=True)
class BanditPreset:
    """One config per figure. Fig 3 plots the runs of fig 2; fig5-asrn is fig 5 with ASRN on."""

    name: str
    fig1: CurveFigure
    fig2: CurveFigure
    fig4: TrapFigure = field(default_factory=TrapFigure)
    fig5: GridFigure = field(default_factory=GridFigure)

    def scaled(self, agents: int | None = None, pulls: int | None = None, grid: int | None = None) -> BanditPreset:
        """The preset with ``agents`` in figs 1, 2, 3 and per cell of 5; ``pulls`` in every figure;
        a ``grid`` x ``grid`` fig-5 grid over the same sigma ranges."""
        p = self
        if agents is not None:
            agents = check_int("agents", agents, minimum=1)
            p = replace(p, fig1=replace(p.fig1, agents=agents), fig2=replace(p.fig2, agents=agents))
            p = replace(p, fig5=replace(p.fig5, agents=agents))
        if pulls is not None:
            pulls = check_int("pulls", pulls, minimum=100)
            p = replace(p, fig1=replace(p.fig1, pulls=pulls), fig2=replace(p.fig2, pulls=pulls))
            p = replace(p, fig4=replace(p.fig4, pulls=pulls), fig5=replace(p.fig5, pulls=pulls))
        if grid is not None:
            grid = check_int("grid", grid, minimum=2)
            g = p.fig5
            p = replace(
                p,
                fig5=replace(
                    g,
                    n_left=grid,
                    left_step=g.left_step * g.n_left / grid,
                    n_right=grid,
                    right_step=g.right_step * g.n_right / grid,
                ),
            )
        return p

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


_FIG2_LEARNER = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999)

REFERENCE = BanditPreset(
    name="reference",
    fig1=CurveFigure(
        agents=10,
        pulls=2000,
        arms=BanditArms(0.0, 0.0, 1.0, 8.0),
        learner=TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.99),
        box=300,
    ),
    fig2=CurveFigure(agents=100, pulls=10000, arms=BanditArms(0.0, 0.0, 1.0, 10.0), learner=_FIG2_LEARNER, box=300),
)
"""SPEC section 3 as the reference program ran it: the values that made the published figures."""

PAPER = replace(
    REFERENCE,
    name="paper",
    fig1=CurveFigure(
        agents=10,
        pulls=2000,
        arms=BanditArms(0.0, 0.0, 1.0, 2.5),
        learner=TabularConfig(alpha=0.05, gamma=0.95, epsilon=1.0, epsilon_decay=0.999),
        box=50,
    ),
    fig2=replace(REFERENCE.fig2, arms=BanditArms(0.0, 0.0, 1.0, 2.5)),
)
"""The values the paper's text states (the bracketed ones of SPEC section 3); the rest as in
``reference``. The learner semantics (self bootstrap, quantile bins) stay the reference program's."""

PRESETS = {"reference": REFERENCE, "paper": PAPER}


def figure_seed(seed: int, figure: str) -> np.random.SeedSequence:
    """The seed of one figure's runs, from the root seed (figures sharing runs share it)."""
    return np.random.SeedSequence([check_int("seed", seed), _SEED_KEYS[figure]])


# --------------------------------------------------------------------------------------------
# Tidy files
# --------------------------------------------------------------------------------------------


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """One column per key, all the same length; floats with 10 significant digits, ``nan`` as is."""
    arrays = [np.asarray(v) for v in columns.values()]
    n = len(arrays[0])
    if any(len(a) != n for a in arrays):
        raise ValueError("CSV columns must have one length")
    formatted = []
    for a in arrays:
        if a.dtype.kind in "iub":
            formatted.append([str(int(x)) for x in a])
        else:
            formatted.append([f"{x:.10g}" for x in a.astype(np.float64)])
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(list(columns))
        writer.writerows(zip(*formatted, strict=True))
    tmp.replace(path)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV written by :func:`write_csv`, as float arrays."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path} is empty")
    header, body = rows[0], rows[1:]
    data = np.array(body, dtype=np.float64).reshape(len(body), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def box_filter(x: np.ndarray, k: int) -> np.ndarray:
    """Mean over a sliding window of ``k`` ('valid' mode: ``len(x) - k + 1`` points).

    A window holding a NaN (an empty group) is NaN, so a curve stops where its group empties.
    """
    return np.convolve(np.asarray(x, dtype=np.float64), np.ones(k) / k, mode="valid")


def _write_summary(fig_dir: Path, summary: dict[str, Any]) -> dict[str, Any]:
    write_json_atomic(fig_dir / "summary.json", summary)
    return summary


def _estimate(e: Estimate) -> dict[str, float | str]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in e.to_dict().items()}


def _fraction(successes: int, n: int) -> dict[str, Any]:
    return {**_estimate(wilson_interval(int(successes), int(n))), "successes": int(successes), "n": int(n)}


def _pooled_ratio(num: np.ndarray, den: np.ndarray, seed: int) -> dict[str, Any]:
    """``sum(num) / sum(den)`` over agents, with a bootstrap interval resampling agents.

    NaN (written ``null``) when no agent contributes.
    """
    keep = den > 0
    if not keep.any():
        return {"value": None, "low": None, "high": None, "method": "bootstrap-percentile", "agents": 0}
    num, den = num[keep], den[keep]

    def ratio(idx: np.ndarray, axis: int | None = None) -> np.ndarray:
        idx = idx.astype(np.intp)
        if axis is None:
            return num[idx].sum() / den[idx].sum()
        return num[idx].sum(axis=axis) / den[idx].sum(axis=axis)

    est = bootstrap_ci(np.arange(num.size, dtype=np.float64), ratio, n_resamples=2000, seed=seed)
    return {**_estimate(est), "agents": int(num.size)}


# --------------------------------------------------------------------------------------------
# Runners
# --------------------------------------------------------------------------------------------


def _run_curves(fig: CurveFigure, seed: np.random.SeedSequence, record: str, windows=()) -> tuple[FastRun, FastRun]:
    without = simulate(fig.learner, fig.arms, fig.agents, fig.pulls, seed=seed, record=record, windows=windows)
    with_ = simulate(
        fig.learner, fig.arms, fig.agents, fig.pulls, seed=seed, asrn=fig.asrn, record=record, windows=windows
    )
    return without, with_


def run_fig1(preset: BanditPreset, fig_dir: Path, seed: int, progress: Progress = lambda n: None) -> dict[str, Any]:
    """Fig 1: every agent's raw reward per pull, without and with ASRN (traces)."""
    fig = preset.fig1
    without, with_ = _run_curves(fig, figure_seed(seed, "fig1"), record="trace")
    progress(2 * fig.agents * fig.pulls)
    T, A = fig.pulls, fig.agents
    write_csv(
        fig_dir / "fig1.csv",
        {
            "pull": np.repeat(np.arange(T), A),
            "agent": np.tile(np.arange(A), T),
            "reward_without": without.reward.ravel(),
            "reward_with": with_.reward.ravel(),
        },
    )
    k = fig.box_used
    # "Ends at reward 0": the last smoothing window holds only zero rewards (the agent pulls the
    # deterministic left arm every time: it is in the trap).
    at_zero = {
        name: int(np.all(run.reward[-k:] == 0.0, axis=0).sum()) for name, run in (("without", without), ("with", with_))
    }
    summary = {
        "figure": "fig1",
        "preset": preset.name,
        "agents": A,
        "pulls": T,
        "box": k,
        "arms": asdict(fig.arms),
        "learner": asdict(fig.learner),
        "asrn": asdict(fig.asrn),
        "fraction_at_zero_reward_end": {
            "without_asrn": _fraction(at_zero["without"], A),
            "with_asrn": _fraction(at_zero["with"], A),
        },
        "final_fraction_right": {
            "without_asrn": float(without.final_prefers_right.mean()),
            "with_asrn": float(with_.final_prefers_right.mean()),
        },
    }
    return _write_summary(fig_dir, summary)


def fig3_windows(pulls: int) -> dict[str, tuple[int, int]]:
    """Pull windows over which fig 3's loss levels are measured.

    ``mid`` (30-60% of the pulls) is where the published no-ASRN right-preferring curve still has
    agents; ``late`` (the last 20%) is where every curve has settled.
    """
    return {"mid": (int(0.3 * pulls), int(0.6 * pulls)), "late": (int(0.8 * pulls), pulls)}


def run_fig23(
    preset: BanditPreset, dirs: dict[str, Path], seed: int, progress: Progress = lambda n: None
) -> dict[str, dict[str, Any]]:
    """Figs 2 and 3 from one pair of runs: fraction preferring right, and mean loss by preference.

    ``dirs`` maps ``"fig2"`` and/or ``"fig3"`` to their folders.
    """
    fig = preset.fig2
    windows = fig3_windows(fig.pulls)
    without, with_ = _run_curves(fig, figure_seed(seed, "fig2"), record="summary", windows=list(windows.values()))
    progress(2 * fig.agents * fig.pulls)
    pulls = np.arange(fig.pulls)
    common = {
        "preset": preset.name,
        "agents": fig.agents,
        "pulls": fig.pulls,
        "box": fig.box_used,
        "arms": asdict(fig.arms),
        "learner": asdict(fig.learner),
        "asrn": asdict(fig.asrn),
    }
    out: dict[str, dict[str, Any]] = {}
    if "fig2" in dirs:
        write_csv(
            dirs["fig2"] / "fig2.csv",
            {
                "pull": pulls,
                "fraction_right_without": without.fraction_right,
                "fraction_right_with": with_.fraction_right,
            },
        )
        final = {
            "without_asrn": float(without.final_prefers_right.mean()),
            "with_asrn": float(with_.final_prefers_right.mean()),
        }
        out["fig2"] = _write_summary(
            dirs["fig2"],
            {
                "figure": "fig2",
                **common,
                "final_fraction_right": final,
                "final_fraction_right_ci": {
                    "without_asrn": _fraction(without.final_prefers_right.sum(), fig.agents),
                    "with_asrn": _fraction(with_.final_prefers_right.sum(), fig.agents),
                },
            },
        )
    if "fig3" in dirs:
        lr_wo, ll_wo = without.mean_loss()
        lr_w, ll_w = with_.mean_loss()
        write_csv(
            dirs["fig3"] / "fig3.csv",
            {
                "pull": pulls,
                "loss_right_without": lr_wo,
                "loss_left_without": ll_wo,
                "loss_right_with": lr_w,
                "loss_left_with": ll_w,
            },
        )
        levels: dict[str, Any] = {}
        for w, (name, (lo, hi)) in enumerate(windows.items()):
            for label, run in (("without_asrn", without), ("with_asrn", with_)):
                st = run.window_stats[:, w]
                levels[f"{label}_{name}"] = {
                    "pulls": [lo, hi],
                    "right": _pooled_ratio(st[:, 0], st[:, 1], seed=w),
                    "left": _pooled_ratio(st[:, 2], st[:, 3], seed=w + 10),
                }
        last_right = np.flatnonzero(without.n_right > 0)
        out["fig3"] = _write_summary(
            dirs["fig3"],
            {
                "figure": "fig3",
                **common,
                "loss_levels": levels,
                "last_pull_with_right_preferring_agent_without_asrn": int(last_right[-1]) if last_right.size else None,
            },
        )
    return out


def trap_events(q: np.ndarray) -> tuple[list[int], list[int]]:
    """Pulls after which the greedy preference flips: into the trap (right -> left) and out of it.

    ``q`` has shape ``(1 + pulls, 2)``: the initial Q, then Q after each pull; pull indices count
    from 0.
    """
    right = q[:, 1] > q[:, 0]
    flips = np.flatnonzero(right[1:] != right[:-1]) + 1
    entries = [int(t) - 1 for t in flips if not right[t]]
    exits = [int(t) - 1 for t in flips if right[t]]
    return entries, exits


def run_fig4(preset: BanditPreset, fig_dir: Path, seed: int, progress: Progress = lambda n: None) -> dict[str, Any]:
    """Fig 4: one agent's Q_right and Q_left without exploration, its entries into and exits from the trap.

    One run of 400 pulls enters the trap only sometimes, so ``candidates`` agents run and the figure
    shows the first of them (by index) that enters the trap in the first half of the pulls and
    later leaves it (else the first that enters and leaves, else the first that enters, else
    agent 0); how often agents do so is reported with Wilson intervals.
    """
    from asrn.learners.tabular import initial_q

    fig = preset.fig4
    run = simulate(fig.learner, fig.arms, fig.candidates, fig.pulls, seed=figure_seed(seed, "fig4"), record="trace")
    progress(fig.candidates * fig.pulls)
    q0 = initial_q(fig.learner, fig.arms, 1, np.random.default_rng(0))
    events = [trap_events(np.vstack([q0, run.q[:, a]])) for a in range(fig.candidates)]
    entered = [bool(e) for e, _ in events]
    left_again = [bool(e) and any(x > e[0] for x in xs) for e, xs in events]
    early = [ok and events[a][0][0] < fig.pulls // 2 for a, ok in enumerate(left_again)]
    shown = next((a for flags in (early, left_again, entered) for a, ok in enumerate(flags) if ok), 0)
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
        "fraction_entering_trap": _fraction(sum(entered), fig.candidates),
        "fraction_entering_and_leaving": _fraction(sum(left_again), fig.candidates),
        "median_first_entry_pull": float(np.median(first_entries)) if first_entries else None,
    }
    return _write_summary(fig_dir, summary)


def fig5_border(sigma_right: np.ndarray, fraction: np.ndarray) -> float:
    """The sigma_right where a row's fraction preferring right first falls below one half
    (linear interpolation between cells); NaN if it never does."""
    below = np.flatnonzero(fraction < 0.5)
    if below.size == 0:
        return float("nan")
    j = int(below[0])
    if j == 0:
        return float(sigma_right[0])
    f0, f1 = fraction[j - 1], fraction[j]
    return float(sigma_right[j - 1] + (f0 - 0.5) / (f0 - f1) * (sigma_right[j] - sigma_right[j - 1]))


def fig5_regions(grid: GridFigure) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """Regions of the published outcome, as ((sigma_left range), (sigma_right range)), half-open."""
    return {
        "small_sigma_right": ((0.0, 10.0), (0.0, 4.0)),
        "sigma_left_much_smaller": ((0.0, 1.0), (12.0, 20.0)),
    }


def run_fig5(
    preset: BanditPreset, fig_dir: Path, seed: int, with_asrn: bool = False, progress: Progress = lambda n: None
) -> dict[str, Any]:
    """Fig 5 (or fig5-asrn): agents preferring right after the last pull, per grid cell.

    The grid runs one sigma_left row per call (for the progress bar); agents are numbered over
    the whole grid, so the numbers are those of one call.
    """
    grid = preset.fig5
    name = "fig5-asrn" if with_asrn else "fig5"
    ss = figure_seed(seed, name)
    start = time.perf_counter()
    n_cells_row = grid.n_right
    counts = np.empty((grid.n_left, grid.n_right), dtype=np.int64)
    for i in range(grid.n_left):
        run = simulate(
            grid.learner,
            grid.row(i),
            grid.agents,
            grid.pulls,
            seed=ss,
            asrn=grid.asrn if with_asrn else None,
            record="final",
            agent_offset=i * n_cells_row * grid.agents,
        )
        counts[i] = run.final_prefers_right.reshape(n_cells_row, grid.agents).sum(axis=1)
        progress(n_cells_row * grid.agents * grid.pulls)
    wall = time.perf_counter() - start
    sl, sr = grid.sigma_left, grid.sigma_right
    write_csv(
        fig_dir / f"{name}.csv",
        {
            "sigma_left": np.repeat(sl, grid.n_right),
            "sigma_right": np.tile(sr, grid.n_left),
            "agents": np.full(counts.size, grid.agents),
            "n_right": counts.ravel(),
        },
    )
    frac = counts / grid.agents
    regions = {}
    for rname, ((l0, l1), (r0, r1)) in fig5_regions(grid).items():
        mask = ((sl >= l0) & (sl < l1))[:, None] & ((sr >= r0) & (sr < r1))[None, :]
        cells = int(mask.sum())
        regions[rname] = {
            "sigma_left": [l0, l1],
            "sigma_right": [r0, r1],
            "cells": cells,
            "fraction_right": _fraction(counts[mask].sum(), cells * grid.agents) if cells else None,
        }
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
        "border_sigma_right": [None if math.isnan(b) else b for b in (fig5_border(sr, f) for f in frac)],
        "regions": regions,
    }
    return _write_summary(fig_dir, summary)


# --------------------------------------------------------------------------------------------
# Plots: read only the saved files
# --------------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, fig_dir: Path, name: str) -> list[Path]:
    pdf = save_figure(fig, fig_dir / f"{name}.pdf", dpi=None, close=False)
    return [save_figure(fig, fig_dir / f"{name}.png", dpi=100), pdf]


def plot_fig1(fig_dir: Path, max_agents: int = 10) -> list[Path]:
    """Two panels like the published fig 1a/1b: smoothed reward of each agent (the first ten)."""
    plt = _pyplot()
    data = read_csv(fig_dir / "fig1.csv")
    summary = read_json(fig_dir / "summary.json")
    A, T, k = summary["agents"], summary["pulls"], summary["box"]
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 4.8), sharey=True)
    for ax, col, title in zip(axes, ("reward_without", "reward_with"), ("without", "with"), strict=True):
        rewards = data[col].reshape(T, A)
        for a in range(min(A, max_agents)):
            ax.plot(box_filter(rewards[:, a], k))
        ax.set_title(f"rewards {title} ASRN", fontsize=20)
        ax.set_xlabel("episode", fontsize=20)
    axes[0].set_ylabel("reward", fontsize=20)
    fig.tight_layout()
    return _save(fig, fig_dir, "fig1")


def plot_fig2(fig_dir: Path) -> list[Path]:
    plt = _pyplot()
    data = read_csv(fig_dir / "fig2.csv")
    k = read_json(fig_dir / "summary.json")["box"]
    fig, ax = plt.subplots()
    ax.plot(box_filter(data["fraction_right_without"], k), color="red", label="without ASRN")
    ax.plot(box_filter(data["fraction_right_with"], k), color="green", label="with ASRN")
    ax.set_xlabel("Episode", fontsize=18)
    ax.set_ylabel("%Chose right", fontsize=18)
    ax.set_ylim(-0.04, 1.0)
    ax.legend(fontsize=15, loc="center right")
    return _save(fig, fig_dir, "fig2")


def plot_fig3(fig_dir: Path) -> list[Path]:
    plt = _pyplot()
    data = read_csv(fig_dir / "fig3.csv")
    k = read_json(fig_dir / "summary.json")["box"]
    fig, ax = plt.subplots()
    curves = {name: box_filter(data[name], k) for name in data if name != "pull"}
    ax.plot(curves["loss_right_without"], color="green", label="Chose right")
    ax.plot(curves["loss_left_without"], color="red", label="Chose left")
    every = max(1, len(curves["loss_right_with"]) // 400)
    ax.plot(curves["loss_right_with"], color="green", marker="+", markevery=every, label="Chose right ASRN")
    ax.plot(curves["loss_left_with"], color="red", marker="+", markevery=every, label="Chose left ASRN")
    top = np.nanmax(np.concatenate([c for c in curves.values() if np.isfinite(c).any()]))
    ax.set_ylim(-0.1, max(2.1, 1.35 * top))
    ax.set_xlabel("Episode", fontsize=18)
    ax.set_ylabel("Loss", fontsize=18)
    ax.legend(fontsize=14, ncol=2, loc="upper center")
    return _save(fig, fig_dir, "fig3")


def plot_fig4(fig_dir: Path) -> list[Path]:
    plt = _pyplot()
    data = read_csv(fig_dir / "fig4.csv")
    summary = read_json(fig_dir / "summary.json")
    fig, ax = plt.subplots()
    ax.plot(data["pull"], data["q_right"], label="Q r")
    ax.plot(data["pull"], data["q_left"], label="Q l")
    for i, t in enumerate(summary["trap_entries"]):
        ax.axvline(t, color="red", ls=":", lw=1, label="enters trap" if i == 0 else None)
    for i, t in enumerate(summary["trap_exits"]):
        ax.axvline(t, color="green", ls=":", lw=1, label="leaves trap" if i == 0 else None)
    ax.set_title(f"Q table values without ASRN (agent {summary['agent']})")
    ax.legend(loc="upper center")
    return _save(fig, fig_dir, "fig4")


def plot_fig5(fig_dir: Path, name: str = "fig5") -> list[Path]:
    plt = _pyplot()
    data = read_csv(fig_dir / f"{name}.csv")
    summary = read_json(fig_dir / "summary.json")
    sl = np.asarray(summary["grid"]["sigma_left"])
    sr = np.asarray(summary["grid"]["sigma_right"])
    counts = data["n_right"].reshape(sl.size, sr.size)
    dl = sl[1] - sl[0] if sl.size > 1 else 1.0
    dr = sr[1] - sr[0] if sr.size > 1 else 1.0
    fig, ax = plt.subplots()
    im = ax.imshow(
        counts,
        origin="lower",
        extent=(sr[0] - dr / 2, sr[-1] + dr / 2, sl[0] - dl / 2, sl[-1] + dl / 2),
        aspect="auto",
        vmin=0,
        vmax=summary["agents"],
        cmap="viridis",
        interpolation="nearest",
    )
    fig.colorbar(im, ax=ax)
    # Ticks as in the published figure: every 4 on the right arm, every 2 on the left.
    ax.set_xticks(np.arange(0.0, sr[-1] + dr / 2, 4.0))
    ax.set_yticks(np.arange(2.0, sl[-1] + dl / 2, 2.0))
    ax.set_xlabel("Right arm", fontsize=18)
    ax.set_ylabel("Left arm", fontsize=18)
    if summary.get("asrn"):
        ax.set_title("with ASRN")
    return _save(fig, fig_dir, name)


def plot_fig5_beside(plain_dir: Path, asrn_dir: Path) -> list[Path]:
    """Fig 5 without and with ASRN side by side, each with both borders drawn: where ASRN moves it.

    Written into ``asrn_dir`` as ``fig5-beside.png`` and ``.pdf``.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 4.8), sharey=True, layout="constrained")
    borders = {}
    for ax, (d, name, title) in zip(
        axes, ((plain_dir, "fig5", "without ASRN"), (asrn_dir, "fig5-asrn", "with ASRN")), strict=True
    ):
        data = read_csv(d / f"{name}.csv")
        summary = read_json(d / "summary.json")
        sl = np.asarray(summary["grid"]["sigma_left"])
        sr = np.asarray(summary["grid"]["sigma_right"])
        dl = sl[1] - sl[0] if sl.size > 1 else 1.0
        dr = sr[1] - sr[0] if sr.size > 1 else 1.0
        im = ax.imshow(
            data["n_right"].reshape(sl.size, sr.size),
            origin="lower",
            extent=(sr[0] - dr / 2, sr[-1] + dr / 2, sl[0] - dl / 2, sl[-1] + dl / 2),
            aspect="auto",
            vmin=0,
            vmax=summary["agents"],
            cmap="viridis",
            interpolation="nearest",
        )
        borders[title] = (sl, np.array([np.nan if b is None else b for b in summary["border_sigma_right"]]))
        ax.set_title(title, fontsize=16)
        ax.set_xlabel("Right arm", fontsize=16)
    for ax in axes:
        for (title, (sl, b)), style in zip(borders.items(), ("w-", "r.--"), strict=True):
            inside = np.isfinite(b).any()
            ax.plot(b, sl, style, lw=1.5, label=f"border {title}" + ("" if inside else ": beyond the grid"))
        ax.legend(loc="lower right", fontsize=9)
    axes[0].set_ylabel("Left arm", fontsize=16)
    fig.colorbar(im, ax=axes)
    return _save(fig, asrn_dir, "fig5-beside")


def read_heatmap(png: Path, n_rows: int, n_cols: int, vmax: float) -> np.ndarray:
    """Cell values of a viridis heat map image drawn like fig 5 (ours or the published one).

    The heat map is the widest block of columns whose pixels are viridis colours (the colour bar is
    the narrower one); each cell's value is read at its centre by the nearest of viridis's 256
    colours, scaled to ``[0, vmax]`` (a reading error of ``vmax / 510``). Rows come back in
    ascending sigma_left order (the image draws the first row at the bottom).
    """
    import matplotlib.image as mimg
    from matplotlib import colormaps

    img = np.asarray(mimg.imread(png), dtype=np.float64)[..., :3]
    if img.max() > 1.0:
        img = img / 255.0
    palette = colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3]
    # A plot has few distinct colours: match each distinct colour once.
    colours, inverse = np.unique(np.round(img.reshape(-1, 3) * 255).astype(np.int64), axis=0, return_inverse=True)
    d = ((colours[:, None, :] / 255.0 - palette[None]) ** 2).sum(axis=-1)
    nearest = d.argmin(axis=1)[inverse.ravel()]
    dist = d.min(axis=1)[inverse.ravel()]
    nearest = nearest.reshape(img.shape[:2])
    is_map = (dist < 0.002).reshape(img.shape[:2])
    cols = is_map.sum(axis=0) > 0.5 * is_map.sum(axis=0).max()
    runs, j = [], 0
    while j < cols.size:
        if cols[j]:
            k = j
            while k < cols.size and cols[k]:
                k += 1
            runs.append((j, k))
            j = k
        else:
            j += 1
    if not runs:
        raise ValueError(f"{png}: no viridis heat map found")
    x0, x1 = max(runs, key=lambda r: r[1] - r[0])
    rows = np.flatnonzero(is_map[:, x0:x1].sum(axis=1) > 0.5 * (x1 - x0))
    y0, y1 = int(rows[0]), int(rows[-1]) + 1
    out = np.empty((n_rows, n_cols))
    for i in range(n_rows):
        y = int(y0 + (i + 0.5) * (y1 - y0) / n_rows)
        for j in range(n_cols):
            x = int(x0 + (j + 0.5) * (x1 - x0) / n_cols)
            out[n_rows - 1 - i, j] = np.median(nearest[y - 1 : y + 2, x - 1 : x + 2]) / 255.0 * vmax
    return out


PLOTS: dict[str, Callable[[Path], list[Path]]] = {
    "fig1": plot_fig1,
    "fig2": plot_fig2,
    "fig3": plot_fig3,
    "fig4": plot_fig4,
    "fig5": plot_fig5,
    "fig5-asrn": lambda d: plot_fig5(d, "fig5-asrn"),
}
"""Figure name -> plot function of its folder."""
