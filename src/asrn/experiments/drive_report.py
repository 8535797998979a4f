"""Analysis of the driving experiment: reads only the run folders' CSV and JSON files.

Per variant, over its finished runs (seeds): the interquartile mean of the greedy-evaluation score
``eval_mean_seconds`` (primary, SPEC 7) and of the paper's ``final_metric`` with stratified-bootstrap
intervals, means of the tail statistics, and for ``asrn`` the probability of improvement over each
other variant on the primary score (rliable's definitions). Figures: ``drive.png`` (the paper's
metric, the mean drive length and the greedy evaluations over training) and ``drive-seeds.png``
(every seed's scores with each variant's IQM and interval).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json
from asrn.experiments.drive import (
    BOX,
    DRIVE_VARIANTS,
    ENV_ID,
    EPISODE_FIELDS,
    EVAL_FIELDS,
    LAST_EPISODES,
    LAST_EVALUATIONS,
    TAIL,
    metric_curve,
)

_COLOURS = {
    "none": "tab:blue",
    "uniform": "tab:green",
    "uniform-matched": "tab:olive",
    "normalized": "tab:purple",
    "asrn": "tab:red",
}
_INT_FIELDS = ("seed", "episode", "steps", "step", "crashed")
REPORT_FILES = ("episodes.csv", "evaluations.csv", "summary.json", "summary.md", "drive.png", "drive-seeds.png")
"""The files the report writes at the top of the experiment directory."""


def _read_csv(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for line, row in enumerate(rows, start=2):
        try:
            for k in row:
                row[k] = int(row[k]) if k in _INT_FIELDS else (row[k] if k == "variant" else float(row[k]))
        except (TypeError, ValueError):
            raise ValueError(f"{os.fspath(path)!r} line {line}: a malformed value in {row!r}") from None
    return rows


def read_runs(out_dir: str | os.PathLike[str]) -> dict[tuple[str, int], dict[str, Any]]:
    """Every run under ``out_dir/runs``: its episodes, evaluations and ``done.json`` (or None)."""
    runs: dict[tuple[str, int], dict[str, Any]] = {}
    for run_dir in sorted((Path(out_dir) / "runs").glob("*_s*")):
        episodes = _read_csv(run_dir / "episodes.csv")
        if not episodes:
            continue
        done_file = run_dir / "done.json"
        runs[(episodes[0]["variant"], episodes[0]["seed"])] = {
            "episodes": episodes,
            "evaluations": _read_csv(run_dir / "evaluations.csv"),
            "done": read_json(done_file, what="run summary") if done_file.exists() else None,
        }
    return runs


def _seed_entry(run: dict[str, Any]) -> dict[str, Any]:
    done = run["done"]
    seconds = np.array([r["seconds"] for r in run["episodes"]])
    crashed = np.array([r["crashed"] for r in run["episodes"]], dtype=bool)
    curve = metric_curve(seconds)
    return {
        "finished": done is not None,
        "steps": int(done["steps"]) if done else None,
        "episodes": len(seconds),
        "duration_limit_s": float(done["config"]["duration"]) if done else None,
        "final_metric": float(curve[-1]) if curve.size else None,
        "eval_mean_seconds": _finite_or_none(done["eval_mean_seconds"]) if done else None,
        "tail_mean_seconds": float(seconds[-TAIL:].mean()),
        "tail_crash_fraction": float(crashed[-TAIL:].mean()),
        "asrn_noised": int(done.get("asrn_noised", 0)) if done else None,
        "asrn_noise_var_sum": float(done.get("asrn_noise_var_sum", 0.0)) if done else None,
        "wall_seconds": float(done["seconds"]) if done else None,
    }


def _finite_or_none(x: Any) -> float | None:
    return float(x) if x is not None and np.isfinite(float(x)) else None


def _iqm_estimate(values: np.ndarray) -> dict[str, Any]:
    from asrn.stats import stratified_bootstrap_ci

    return stratified_bootstrap_ci(values[:, None], seed=0).to_dict()


def _variant_summary(seeds: dict[str, dict[str, Any]]) -> dict[str, Any]:
    from asrn.stats import bootstrap_ci

    finished = [s for s in seeds.values() if s["finished"]]
    entry: dict[str, Any] = {"seeds": seeds, "n_seeds": len(finished)}
    for key in ("eval_mean_seconds", "final_metric"):
        values = np.array([s[key] for s in finished if s[key] is not None])
        if values.size:
            entry[key] = _iqm_estimate(values)
    for key in ("tail_mean_seconds", "tail_crash_fraction"):
        values = np.array([s[key] for s in finished])
        if values.size:
            entry[key] = bootstrap_ci(values, np.mean, seed=0).to_dict()
    return entry


def _primary(entry: dict[str, Any]) -> np.ndarray:
    return np.array(
        [
            s["eval_mean_seconds"]
            for s in entry["seeds"].values()
            if s["finished"] and s["eval_mean_seconds"] is not None
        ]
    )


def _comparisons(variants: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Probability of improvement of ``asrn`` over each other variant, and what the design detects."""
    from asrn.stats import detectable_difference, probability_of_improvement

    out: dict[str, Any] = {}
    scores = {v: _primary(e) for v, e in variants.items()}
    if "asrn" in scores and scores["asrn"].size:
        poi = {
            other: probability_of_improvement(scores["asrn"], x, seed=0).to_dict()
            for other, x in scores.items()
            if other != "asrn" and x.size
        }
        variants["asrn"]["probability_of_improvement"] = poi
    sizes = [x.size for x in scores.values() if x.size > 1]
    if sizes:
        pooled_sd = float(np.sqrt(np.mean([x.var(ddof=1) for x in scores.values() if x.size > 1])))
        n = min(sizes)
        out["detectable_difference_s"] = detectable_difference(pooled_sd, n)
        out["detectable_difference_note"] = (
            f"with {n} seeds per variant and a between-seed standard deviation of {pooled_sd:.1f} s in "
            f"eval_mean_seconds, a difference of means of about {out['detectable_difference_s']:.1f} s is "
            "detected with 80% power by a two-sided test at the 5% level (normal approximation); "
            "smaller true effects are likely to go unseen"
        )
    return out


def summarise(runs: dict[tuple[str, int], dict[str, Any]]) -> dict[str, Any]:
    """The ``summary.json`` object of a set of runs."""
    summary: dict[str, Any] = {
        "env": ENV_ID,
        "primary_score": f"eval_mean_seconds: mean greedy drive (s) over the last {LAST_EVALUATIONS} evaluations",
        "final_metric": f"longest drive (s) in the last {LAST_EPISODES} training episodes, box filter {BOX}, final",
        "estimate": "interquartile mean over the finished seeds, 95% stratified-bootstrap interval",
        "tail_episodes": TAIL,
        "variants": {},
    }
    by_variant: dict[str, dict[str, dict[str, Any]]] = {}
    for (variant, seed), run in sorted(runs.items()):
        by_variant.setdefault(variant, {})[str(seed)] = _seed_entry(run)
    for variant in [v for v in DRIVE_VARIANTS if v in by_variant]:
        summary["variants"][variant] = _variant_summary(by_variant[variant])
    summary.update(_comparisons(summary["variants"]))
    matched = _matched_source(by_variant.get("asrn", {}))
    if matched is not None:
        summary["matched_sigma"] = matched
    return summary


def _matched_source(seeds: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """The ``uniform-matched`` sigma these ASRN runs give, and where it came from (SPEC 7)."""
    from asrn.experiments.deep import matched_sigma

    records = {s: e for s, e in seeds.items() if e["finished"] and e["asrn_noised"]}
    if not records:
        return None
    return {
        "sigma": matched_sigma(records.values()),
        "definition": "RMS of N_b over every reward noised, pooled over the finished asrn runs",
        "source_runs": [f"runs/asrn_s{s}" for s in sorted(records, key=int)],
        "noised_rewards": int(sum(e["asrn_noised"] for e in records.values())),
    }


def write_report(out: OutputDir | str | os.PathLike[str]) -> dict[str, Any]:
    """Gather the runs in ``out`` into ``episodes.csv``, ``evaluations.csv``, ``summary.json`` and
    the figures ``drive.png`` and ``drive-seeds.png``. Only finished runs enter the estimates."""
    out = out if isinstance(out, OutputDir) else OutputDir(out, force=True)
    runs = read_runs(out.path)
    if not runs:
        raise ValueError(f"no runs found under {os.fspath(out.path / 'runs')!r}")
    out.claim(*REPORT_FILES)
    keys = sorted(runs)
    out.write_csv("episodes.csv", [r for k in keys for r in runs[k]["episodes"]], EPISODE_FIELDS)
    out.write_csv("evaluations.csv", [r for k in keys for r in runs[k]["evaluations"]], EVAL_FIELDS)
    summary = summarise(runs)
    out.write_json("summary.json", summary)
    out.write_text("summary.md", markdown_table(summary))
    out.save_figure(_plot_curves(runs), "drive.png")
    out.save_figure(_plot_seeds(summary), "drive-seeds.png")
    return summary


def _stack(series: list[np.ndarray]) -> np.ndarray:
    n = min(len(c) for c in series)
    return np.stack([c[:n] for c in series])


def _plot_curves(runs: dict[tuple[str, int], dict[str, Any]]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from asrn.experiments.drive import mean_curve

    fig, axes = plt.subplots(1, 3, figsize=(16, 4))
    for variant in DRIVE_VARIANTS:
        done = [r for (v, _), r in sorted(runs.items()) if v == variant and r["done"] is not None]
        seconds = [np.array([e["seconds"] for e in r["episodes"]]) for r in done]
        metric = [c for c in map(metric_curve, seconds) if c.size]
        lengths = [c for c in map(mean_curve, seconds) if c.size]
        label = f"{variant} ({len(done)} seed{'s' if len(done) != 1 else ''})"
        colour = _COLOURS[variant]
        for ax, curves, offset in ((axes[0], metric, LAST_EPISODES + BOX - 1), (axes[1], lengths, BOX)):
            if curves:
                stack = _stack(curves)
                x = np.arange(stack.shape[1]) + offset
                ax.plot(x, stack.mean(axis=0), color=colour, label=label)
                ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=colour, alpha=0.15)
        _plot_evaluations(axes[2], done, colour, label)
    titles = (
        f"paper's metric: longest of last {LAST_EPISODES} drives, box {BOX}",
        f"mean drive length, box {BOX}",
        "greedy evaluation: mean drive per evaluation",
    )
    for ax, title, xlabel in zip(axes, titles, ("episode", "episode", "training step"), strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("seconds")
        if ax.lines:
            ax.legend(fontsize=8)
    fig.suptitle(f"DQN on {ENV_ID}: mean over seeds, band min..max", fontsize=11)
    fig.tight_layout()
    return fig


def _plot_evaluations(ax, done: list[dict[str, Any]], colour: str, label: str) -> None:
    per_step: dict[int, list[float]] = {}
    for run in done:
        for e in run["evaluations"]:
            per_step.setdefault(int(e["step"]), []).append(float(e["seconds"]))
    if per_step:
        steps = sorted(per_step)
        ax.plot(steps, [np.mean(per_step[s]) for s in steps], "o-", color=colour, label=label)


def _plot_seeds(summary: dict[str, Any]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 4), gridspec_kw={"width_ratios": [2, 2, 1.3]})
    _plot_improvement(axes[2], summary["variants"].get("asrn", {}).get("probability_of_improvement", {}))
    # Variants with no finished seed yet get no column.
    variants = [v for v, e in summary["variants"].items() if e["n_seeds"]]
    for ax, key in zip(axes[:2], ("eval_mean_seconds", "final_metric"), strict=True):
        for i, variant in enumerate(variants):
            entry = summary["variants"][variant]
            values = [s[key] for s in entry["seeds"].values() if s["finished"] and s[key] is not None]
            jitter = np.linspace(-0.15, 0.15, len(values)) if len(values) > 1 else np.zeros(len(values))
            ax.scatter(i + jitter, values, s=14, color=_COLOURS[variant], alpha=0.7)
            if key in entry:
                est = entry[key]
                ax.errorbar(
                    i + 0.3,
                    est["value"],
                    yerr=[[est["value"] - est["low"]], [est["high"] - est["value"]]],
                    fmt="D",
                    color="black",
                    capsize=4,
                )
        ticks = [f"{v}\n({summary['variants'][v]['n_seeds']} seeds)" for v in variants]
        ax.set_xticks(range(len(variants)), ticks)
        ax.set_xlim(-0.5, len(variants) - 0.4)
        ax.set_ylabel("seconds")
        ax.set_title(f"{key} per seed; black: IQM with 95% stratified-bootstrap interval", fontsize=9)
    fig.tight_layout()
    return fig


def _plot_improvement(ax, poi: dict[str, dict[str, float]]) -> None:
    """``P(asrn > other)`` on ``eval_mean_seconds`` with its interval, one row per other variant."""
    ax.axvline(0.5, color="grey", linestyle="--", linewidth=1)
    ax.set_xlim(0.0, 1.0)
    ax.set_title("P(asrn > variant), eval_mean_seconds, 95% interval", fontsize=9)
    if not poi:
        ax.text(0.5, 0.5, "no other variant finished yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
        return
    names = list(poi)
    for i, name in enumerate(names):
        e = poi[name]
        ax.errorbar(
            e["value"], i, xerr=[[e["value"] - e["low"]], [e["high"] - e["value"]]], fmt="o", color="black", capsize=4
        )
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.set_xlabel("probability of improvement")


def _ci(e: dict[str, float] | None, digits: int) -> str:
    from asrn.stats import format_estimate

    return "-" if e is None else format_estimate(e, digits)


def markdown_table(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table, one row per variant (``summary.md``, the README's table)."""
    rows = [
        "| variant | finished seeds | greedy evaluation `eval_mean_seconds`, IQM [95% CI] | paper's metric "
        f"`final_metric`, IQM [95% CI] | last {TAIL} episodes: mean drive (s), mean [95% CI] | crash fraction | "
        "P(asrn > variant) [95% CI] |",
        "|---|---|---|---|---|---|---|",
    ]
    poi = summary["variants"].get("asrn", {}).get("probability_of_improvement", {})
    for variant, e in summary["variants"].items():
        cells = [
            variant,
            str(e["n_seeds"]),
            _ci(e.get("eval_mean_seconds"), 1),
            _ci(e.get("final_metric"), 1),
            _ci(e.get("tail_mean_seconds"), 1),
            _ci(e.get("tail_crash_fraction"), 2),
            _ci(poi.get(variant), 2),
        ]
        rows.append("| " + " | ".join(cells) + " |")
    text = "\n".join(rows) + "\n"
    if "detectable_difference_note" in summary:
        note = summary["detectable_difference_note"]
        text += f"\n{note[0].upper()}{note[1:]}.\n"
    if "matched_sigma" in summary:
        m = summary["matched_sigma"]
        text += (
            f"\nThe uniform-matched sigma these asrn runs give: {m['sigma']:.4f}, the {m['definition']} "
            f"({len(m['source_runs'])} runs, {m['noised_rewards']:,} noised rewards).\n"
        )
    return text


def print_summary(summary: dict[str, Any]) -> None:
    """One line per variant on the terminal."""
    for variant, entry in summary["variants"].items():
        parts = [f"{variant}: {entry['n_seeds']} finished seed(s)"]
        for key in ("eval_mean_seconds", "final_metric"):
            if key in entry:
                parts.append(f"{key} IQM {_ci(entry[key], 1)} s")
        for other, e in entry.get("probability_of_improvement", {}).items():
            parts.append(f"P(asrn > {other}) {_ci(e, 2)}")
        print("; ".join(parts))
    if "detectable_difference_note" in summary:
        print(summary["detectable_difference_note"])
    if "matched_sigma" in summary:
        m = summary["matched_sigma"]
        print(f"uniform-matched sigma from {len(m['source_runs'])} asrn run(s): {m['sigma']:.6g} (--matched-sigma)")


__all__ = ["markdown_table", "print_summary", "read_runs", "summarise", "write_report"]
