"""The sweep report's figures: a line (or points, for categories) with its interval for a
one-parameter grid, a heat map of the point estimates for a two-parameter one, with values of
magnitude 1e15 and more plotted on a scaled axis (matplotlib's axes overflow near 1e308)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir


def _axis_scale(*arrays: np.ndarray) -> tuple[float, str]:
    """A power of ten to plot values of magnitude 1e15 and more by (matplotlib's axes overflow near
    1e308), and the label's note: ``(1.0, "")`` for every other figure."""
    finite = np.concatenate([np.ravel(a)[np.isfinite(np.ravel(a))] for a in arrays])
    top = float(np.max(np.abs(finite))) if finite.size else 0.0
    if top < 1e15:
        return 1.0, ""
    exponent = int(math.floor(math.log10(top)))
    return 10.0**exponent, f" (x 1e{exponent})"


def _value_text(value: Any) -> str:
    # as the spec and the table write it
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _plot_text(value: Any) -> str:
    # Matplotlib reads text between dollar signs as maths; a label is shown as it is.
    return _value_text(value).replace("$", r"\$")


def _axis_labels(values: list[Any]) -> tuple[list[float], list[str], bool]:
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    if numeric:
        return [float(v) for v in values], [_value_text(v) for v in values], True
    return list(range(len(values))), [_plot_text(v) for v in values], False


def plot_line(summary: Any, key: str, path: Path, owner: OutputDir | None = None) -> Path:
    """One metric of a one-parameter grid against the parameter ``key``: a line with its 95% band
    for a numeric parameter, points with interval bars for a categorical one. ``summary``: a
    :class:`asrn.sweep.report.MetricSummary`. Written to ``path`` (through ``owner`` if given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs_raw = [cs.values[key] for cs in summary.cells]
    xs, labels, numeric = _axis_labels(xs_raw)
    est = [cs.estimates[summary.main] for cs in summary.cells]
    y = np.array([e.value for e in est])
    lo = np.array([e.low for e in est])
    hi = np.array([e.high for e in est])
    unit, note = _axis_scale(y, lo, hi)
    y, lo, hi = y / unit, lo / unit, hi / unit
    x_unit, x_note = _axis_scale(np.array(xs)) if numeric else (1.0, "")
    xs = [x / x_unit for x in xs]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    if numeric:
        ax.plot(xs, y, marker="o", color="C0", label=summary.main)
        ax.fill_between(xs, lo, hi, color="C0", alpha=0.25, label="95% interval")
    else:  # categories (on/off, names): no line between them, each its own point and interval
        err = np.nan_to_num(np.vstack([y - lo, hi - y]))
        ax.errorbar(xs, y, yerr=err, fmt="o", color="C0", capsize=5, label=f"{summary.main}, 95% interval")
        ax.set_xticks(xs, labels)
        ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_xlabel(key + x_note)
    ax.set_ylabel(summary.label + note)
    ax.set_title(summary.name)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path, owner)


def plot_heatmap(summary: Any, keys: list[str], path: Path, owner: OutputDir | None = None) -> Path:
    """The point estimates of one metric over a two-parameter grid (``keys``: rows, columns) as a
    heat map, the values written in the cells of a grid of up to 64. ``summary``: a
    :class:`asrn.sweep.report.MetricSummary`. Written to ``path`` (through ``owner`` if given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows_key, cols_key = keys
    row_vals = list(dict.fromkeys(cs.values[rows_key] for cs in summary.cells))
    col_vals = list(dict.fromkeys(cs.values[cols_key] for cs in summary.cells))
    grid = np.full((len(row_vals), len(col_vals)), np.nan)
    for cs in summary.cells:
        grid[row_vals.index(cs.values[rows_key]), col_vals.index(cs.values[cols_key])] = cs.estimates[
            summary.main
        ].value
    unit, note = _axis_scale(grid)
    grid = grid / unit
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    limits = {"vmin": 0.0, "vmax": 1.0} if summary.kind == "fraction" else {}
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", interpolation="nearest", **limits)
    fig.colorbar(image, ax=ax, label=f"{summary.main} of {summary.label}{note}")
    _, rlabels, _ = _axis_labels(row_vals)
    _, clabels, _ = _axis_labels(col_vals)
    every_r = max(1, len(row_vals) // 10)
    every_c = max(1, len(col_vals) // 10)
    ax.set_yticks(range(0, len(row_vals), every_r), rlabels[::every_r])
    ax.set_xticks(range(0, len(col_vals), every_c), clabels[::every_c], rotation=45)
    ax.set_ylabel(rows_key)
    ax.set_xlabel(cols_key)
    ax.set_title(summary.name)
    if grid.size <= 64:
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if np.isfinite(grid[i, j]):
                    # dark text on the bright end of the colour map, light text on the dark end
                    shade = image.norm(grid[i, j])
                    colour = "k" if shade > 0.6 else "w"
                    ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", color=colour, fontsize=8)
    fig.tight_layout()
    return _save(fig, path, owner)


def _save(fig: Any, path: Path, owner: OutputDir | None) -> Path:
    if owner is not None:
        return owner.save_figure(fig, path.name)
    from asrn._io import save_figure

    return save_figure(fig, path)


__all__ = ["plot_heatmap", "plot_line"]
