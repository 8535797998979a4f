"""The suite's output files, written from its runs: runs.csv, summary.json, summary.md, report.html
and the figures."""

from __future__ import annotations

from typing import Any

from asrn._io import OutputDir
from asrn.experiments.suite import plot, report

OUTPUTS = (
    "runs.csv",
    "summary.json",
    "summary.md",
    "report.html",
    "figures/forest-dqn.png",
    "figures/forest-ppo.png",
    "figures/curves-dqn.png",
    "figures/curves-ppo.png",
    "figures/aggregate-iqm.png",
    "figures/profiles.png",
)
"""Every file :func:`write_outputs` may write (checked before a suite runs)."""


def write_outputs(outdir: OutputDir, config: Any, result: Any, wall_seconds: float) -> list[str]:
    """Write every output of a finished suite; returns the names written."""
    rows = result.rows
    meta = {
        **config.to_dict(),
        "runs": len(rows),
        "train_seconds": result.seconds,
        "wall_seconds_this_call": wall_seconds,
        "chunks_computed_this_call": result.computed,
        "left_out": list(result.left_out),
    }
    summary = report.summarise(rows, result.r_random, result.sigmas, meta)
    names = ["runs.csv", "summary.json", "summary.md"]
    outdir.write_csv("runs.csv", rows, report.COLUMNS)
    outdir.write_json("summary.json", summary, allow_nan=False)
    outdir.write_text("summary.md", report.summary_markdown(summary))
    figures = []
    for algo in config.algos:
        if any(t["algo"] == algo for t in summary["tasks"]):
            figures.append((f"figures/forest-{algo}.png", plot.forest(summary, algo)))
            figures.append((f"figures/curves-{algo}.png", plot.curves(result.curves, algo)))
    if summary["aggregate"]:
        figures.append(("figures/aggregate-iqm.png", plot.aggregate_iqm(summary)))
        figures.append(("figures/profiles.png", plot.profiles(summary)))
    for name, fig in figures:
        outdir.save_figure(fig, name)
        names.append(name)
    outdir.write_text("report.html", report.report_html(summary, [n for n, _ in figures]))
    names.append("report.html")
    return names


__all__ = ["OUTPUTS", "write_outputs"]
