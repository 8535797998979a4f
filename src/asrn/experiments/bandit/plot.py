"""The bandit figures, drawn like the published ones from the saved files only (PNG and PDF).

Every plot reads a figure folder's CSV and ``summary.json`` (never a run in memory), so a figure
can be redrawn without rerunning; curves are smoothed with the box filter in 'valid' mode, as
the reference program did. Images are written through :func:`asrn._io.save_figure`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import save_figure
from asrn.experiments.bandit.tidy import read_csv, read_summary


def box_filter(x: np.ndarray, k: int) -> np.ndarray:
    """Mean over a sliding window of ``k`` ('valid' mode: ``len(x) - k + 1`` points).

    A window holding a NaN (an empty group) is NaN, so a curve stops where its group empties.
    """
    return np.convolve(np.asarray(x, dtype=np.float64), np.ones(k) / k, mode="valid")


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
    summary = read_summary(fig_dir)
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


WILSON_Z = 1.959963984540054
"""The standard normal's 97.5% quantile: Wilson 95% intervals."""


def wilson_band(p: np.ndarray, n: int, z: float = WILSON_Z) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval of each fraction ``p`` of ``n`` (vectorised; NaN stays NaN)."""
    p = np.asarray(p, dtype=np.float64)
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * np.sqrt(np.maximum(p * (1 - p) / n + z**2 / (4 * n**2), 0.0))
    with np.errstate(invalid="ignore"):  # NaN in, NaN out
        return np.minimum(p, np.clip(centre - half, 0.0, 1.0)), np.maximum(p, np.clip(centre + half, 0.0, 1.0))


def plot_fig2(fig_dir: Path) -> list[Path]:
    """The fraction of agents whose greedy choice is the interesting (right) arm, per pull, without
    and with ASRN, smoothed, each with the Wilson 95% band of a fraction of the run's agents."""
    plt = _pyplot()
    data = read_csv(fig_dir / "fig2.csv")
    summary = read_summary(fig_dir)
    k, agents = summary["box"], summary["agents"]
    fig, ax = plt.subplots()
    for which, color, label in (("without", "red", "without ASRN"), ("with", "green", "with ASRN")):
        curve = box_filter(data[f"fraction_right_{which}"], k)
        pulls = np.arange(len(curve)) + (k - 1)  # a smoothed point is the mean of the k pulls up to it
        low, high = wilson_band(curve, agents)
        ax.fill_between(pulls, low, high, color=color, alpha=0.2, lw=0)
        ax.plot(pulls, curve, color=color, label=label)
    ax.fill_between([], [], [], color="grey", alpha=0.2, lw=0, label=f"Wilson 95% interval, {agents} agents")
    ax.set_xlabel("pull", fontsize=14)
    ax.set_ylabel("fraction choosing the interesting arm", fontsize=12)
    ax.set_ylim(-0.04, 1.04)
    ax.legend(fontsize=11, loc="center right")
    fig.tight_layout()
    return _save(fig, fig_dir, "fig2")


def plot_fig3(fig_dir: Path) -> list[Path]:
    """The mean loss among agents preferring right and among those preferring left."""
    plt = _pyplot()
    data = read_csv(fig_dir / "fig3.csv")
    k = read_summary(fig_dir)["box"]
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
    """One agent's two Q values, with its entries into the trap and exits from it."""
    plt = _pyplot()
    data = read_csv(fig_dir / "fig4.csv")
    summary = read_summary(fig_dir)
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


def _heatmap(ax, fig_dir: Path, name: str) -> tuple[Any, np.ndarray, dict[str, Any]]:
    """Draw a fig-5 grid's counts on ``ax``; return the image, the rows' sigma_left and the summary."""
    data = read_csv(fig_dir / f"{name}.csv")
    summary = read_summary(fig_dir)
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
    return im, sl, summary


def plot_fig5(fig_dir: Path, name: str = "fig5") -> list[Path]:
    """The heat map of agents preferring right per (sigma_left, sigma_right) cell."""
    plt = _pyplot()
    fig, ax = plt.subplots()
    im, sl, summary = _heatmap(ax, fig_dir, name)
    sr = np.asarray(summary["grid"]["sigma_right"])
    dl = sl[1] - sl[0] if sl.size > 1 else 1.0
    dr = sr[1] - sr[0] if sr.size > 1 else 1.0
    fig.colorbar(im, ax=ax)
    # Ticks as in the published figure: every 4 on the right arm, every 2 on the left.
    ax.set_xticks(np.arange(0.0, sr[-1] + dr / 2, 4.0))
    ax.set_yticks(np.arange(2.0, sl[-1] + dl / 2, 2.0))
    ax.set_xlabel("Right arm", fontsize=18)
    ax.set_ylabel("Left arm", fontsize=18)
    if summary.get("asrn"):
        ax.set_title("with ASRN")
    return _save(fig, fig_dir, name)


def plot_fig5_asrn(fig_dir: Path) -> list[Path]:
    """Fig 5's heat map with ASRN on (``fig5-asrn``)."""
    return plot_fig5(fig_dir, "fig5-asrn")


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
        im, sl, summary = _heatmap(ax, d, name)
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
