"""What the paper and its published figures state, as checkable outcomes.

Each :class:`Outcome` is one published statement, the range of values it means and where its
measured counterpart sits in a figure's ``summary.json``. :func:`read_heatmap` reads a heat map
like fig 5 back from its image, so that the published ``Fig5.png`` can be compared cell by cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn.stats import wilson_interval


@dataclass(frozen=True)
class Outcome:
    """One published outcome and how to read its measured counterpart."""

    quantity: str
    """What is measured, in words."""
    published: str
    """As the paper or its figure states it."""
    accepted: tuple[float, float] | None
    """The range of values the published statement means; ``None`` for a qualitative check."""
    measured: Callable[[dict[str, Any]], dict[str, Any] | None]
    """Estimate (value, low, high) from the figure's summary.json."""


def summary_path(*keys: str) -> Callable[[dict[str, Any]], dict[str, Any] | None]:
    """A reader of ``summary[k0][k1]...``; ``None`` where a key is missing."""

    def read(summary: dict[str, Any]) -> dict[str, Any] | None:
        node: Any = summary
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                return None
            node = node[k]
        return node

    return read


def wilson_range(k: int, n: int) -> tuple[float, float]:
    """A published count out of a small sample means a range of fractions: its Wilson interval."""
    e = wilson_interval(k, n)
    return (e.low, e.high)


def _wilson_text(k: int, n: int) -> str:
    lo, hi = wilson_range(k, n)
    return f"[{lo:.3f}, {hi:.3f}]"


_ABOUT_1_5 = "about 1.5 (read as 1.4-1.6)"
_ABOUT_0_8 = "about 0.8 (read as 0.75-0.85)"

OUTCOMES: dict[str, tuple[Outcome, ...]] = {
    "fig1": (
        Outcome(
            "fraction of agents at reward 0 at the end, without ASRN",
            "10 of 10 agents (Wilson 95%: " + _wilson_text(10, 10) + ")",
            wilson_range(10, 10),
            summary_path("fraction_at_zero_reward_end", "without_asrn"),
        ),
        Outcome(
            "fraction of agents at reward 0 at the end, with ASRN",
            "below 1/2 (most stay near 1)",
            (0.0, 0.5),
            summary_path("fraction_at_zero_reward_end", "with_asrn"),
        ),
    ),
    "fig2": (
        Outcome(
            "final fraction choosing right, without ASRN",
            "0 of 100 agents (Wilson 95%: " + _wilson_text(0, 100) + ")",
            wilson_range(0, 100),
            summary_path("final_fraction_right_ci", "without_asrn"),
        ),
        Outcome(
            "final fraction choosing right, with ASRN",
            _ABOUT_0_8,
            (0.75, 0.85),
            summary_path("final_fraction_right_ci", "with_asrn"),
        ),
    ),
    "fig3": (
        Outcome(
            "mean loss choosing right, without ASRN (30-60% of pulls)",
            _ABOUT_0_8,
            (0.75, 0.85),
            summary_path("loss_levels", "without_asrn_mid", "right"),
        ),
        Outcome(
            "mean loss choosing left, without ASRN (last 20%)",
            "decays to 0 (read as below 0.05)",
            (0.0, 0.05),
            summary_path("loss_levels", "without_asrn_late", "left"),
        ),
        Outcome(
            "mean loss choosing right, with ASRN (last 20%)",
            _ABOUT_1_5,
            (1.4, 1.6),
            summary_path("loss_levels", "with_asrn_late", "right"),
        ),
        Outcome(
            "mean loss choosing left, with ASRN (last 20%)",
            _ABOUT_1_5,
            (1.4, 1.6),
            summary_path("loss_levels", "with_asrn_late", "left"),
        ),
    ),
    "fig5": (
        Outcome(
            "fraction choosing right, sigma_right < 4 (all sigma_left)",
            "1 (all 50 succeed; read as >= 0.98)",
            (0.98, 1.0),
            summary_path("regions", "small_sigma_right", "fraction_right"),
        ),
        Outcome(
            "fraction choosing right, sigma_left < 1 and sigma_right >= 12",
            "0 (all fail; read as <= 0.02)",
            (0.0, 0.02),
            summary_path("regions", "sigma_left_much_smaller", "fraction_right"),
        ),
    ),
}
"""Published outcomes by figure (fig 4's are the pulls below; fig5-asrn is not in the paper)."""

FIG4_ENTRY_PULL = 40
"""The pull at which the published fig 4 agent enters the trap."""
FIG4_EXIT_PULL = 320
"""The pull at which it leaves it (the complementary error)."""

FIG5_REGIONS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "small_sigma_right": ((0.0, 10.0), (0.0, 4.0)),
    "sigma_left_much_smaller": ((0.0, 1.0), (12.0, 20.0)),
}
"""Regions of fig 5's published outcome, as ((sigma_left range), (sigma_right range)), half-open."""

PUBLISHED_FIG5_GRID = (50, 0.2, 50, 0.4, 50)
"""The published fig 5: rows, sigma_left step, columns, sigma_right step, agents per cell."""


def _widest_run(cols: np.ndarray) -> tuple[int, int] | None:
    """The widest block ``[start, stop)`` of consecutive true entries, or ``None``."""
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
    return max(runs, key=lambda r: r[1] - r[0]) if runs else None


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
    nearest = d.argmin(axis=1)[inverse.ravel()].reshape(img.shape[:2])
    is_map = (d.min(axis=1)[inverse.ravel()] < 0.002).reshape(img.shape[:2])
    block = _widest_run(is_map.sum(axis=0) > 0.5 * is_map.sum(axis=0).max())
    if block is None:
        raise ValueError(f"{png}: no viridis heat map found")
    x0, x1 = block
    rows = np.flatnonzero(is_map[:, x0:x1].sum(axis=1) > 0.5 * (x1 - x0))
    y0, y1 = int(rows[0]), int(rows[-1]) + 1
    out = np.empty((n_rows, n_cols))
    for i in range(n_rows):
        y = int(y0 + (i + 0.5) * (y1 - y0) / n_rows)
        for j in range(n_cols):
            x = int(x0 + (j + 0.5) * (x1 - x0) / n_cols)
            out[n_rows - 1 - i, j] = np.median(nearest[y - 1 : y + 2, x - 1 : x + 2]) / 255.0 * vmax
    return out
