"""The drive's analysis, from the run folders' CSV and JSON files alone.

Per variant, over its finished runs (seeds): the interquartile mean of the greedy-evaluation score
``eval_mean_seconds`` (primary) and of the paper's ``final_metric`` with stratified-bootstrap
intervals, means of the tail statistics, and for ``asrn`` the probability of improvement over each
other variant on the primary score (rliable's definitions). The figures are
:mod:`~asrn.experiments.drive.plot`'s.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json
from asrn.experiments.drive.config import (
    BOX,
    DRIVE_VARIANTS,
    ENV_ID,
    EPISODE_FIELDS,
    EVAL_FIELDS,
    LAST_EPISODES,
    LAST_EVALUATIONS,
    TAIL,
)
from asrn.experiments.drive.measures import metric_curve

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


def read_runs(
    out_dir: str | os.PathLike[str], runs_from: Sequence[str | os.PathLike[str]] = ()
) -> dict[tuple[str, int], dict[str, Any]]:
    """Every run under ``out_dir/runs`` (and under ``DIR/runs`` for each ``DIR`` of ``runs_from``:
    other drive folders, a drive sweep's directory say): its episodes, evaluations, ``done.json``
    (or None) and ``folder`` (its path, relative to ``out_dir`` for its own runs). A run found
    twice is refused."""
    from asrn._io import UsageError

    runs: dict[tuple[str, int], dict[str, Any]] = {}
    for root in (out_dir, *runs_from):
        for run_dir in sorted((Path(root) / "runs").glob("*_s*")):
            episodes = _read_csv(run_dir / "episodes.csv")
            if not episodes:
                continue
            key = (episodes[0]["variant"], episodes[0]["seed"])
            folder = f"runs/{run_dir.name}" if root is out_dir else os.fspath(run_dir)
            if key in runs:
                raise UsageError(f"run {key[0]} seed {key[1]} is in {runs[key]['folder']!r} and in {folder!r}")
            done_file = run_dir / "done.json"
            runs[key] = {
                "episodes": episodes,
                "evaluations": _read_csv(run_dir / "evaluations.csv"),
                "done": read_json(done_file, what="run summary") if done_file.exists() else None,
                "folder": folder,
            }
    return runs


def check_one_setting(runs: dict[tuple[str, int], dict[str, Any]]) -> None:
    """Refuse (:class:`~asrn._io.UsageError`) to compare finished runs trained with different
    settings (those every variant shares: steps, duration, the DQN's; the variants' own noise
    settings may differ)."""
    from asrn._io import UsageError
    from asrn.experiments.drive.config import DriveConfig, run_settings, settings_changes

    first = None
    for (variant, seed), run in sorted(runs.items()):
        recorded = run["done"].get("config") if isinstance(run["done"], dict) else None
        if not isinstance(recorded, dict):
            continue
        shared = {k: recorded[k] for k in run_settings("none", DriveConfig()) if k in recorded}
        if first is None:
            first = (f"{variant}_s{seed}", DriveConfig(**shared))
            continue
        changes = settings_changes(shared, "none", first[1])
        if changes:
            change = changes[0].replace(", asked for ", f" where {first[0]} has ")
            raise UsageError(
                f"runs/{variant}_s{seed} was trained with other settings than runs/{first[0]} ({change}); "
                "a report compares runs of one setting: keep runs of other settings in another --out"
            )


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
    if sizes and min(sizes) >= 3:  # a between-seed spread from one or two seeds says nothing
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
    folders = {str(seed): run.get("folder", f"runs/{v}_s{seed}") for (v, seed), run in runs.items() if v == "asrn"}
    matched = _matched_source(by_variant.get("asrn", {}), folders)
    if matched is not None:
        summary["matched_sigma"] = matched
    return summary


def _matched_source(seeds: dict[str, dict[str, Any]], folders: dict[str, str]) -> dict[str, Any] | None:
    """The ``uniform-matched`` sigma these ASRN runs give, and where it came from: the RMS of the noise ASRN added
    to every reward it noised, pooled over the finished ``asrn`` runs."""
    from asrn.experiments.deep import matched_sigma

    records = {s: e for s, e in seeds.items() if e["finished"] and e["asrn_noised"]}
    if not records:
        return None
    return {
        "sigma": matched_sigma(records.values()),
        "definition": "RMS of N_b over every reward noised, pooled over the finished asrn runs",
        "source_runs": [folders[s] for s in sorted(records, key=int)],
        "noised_rewards": int(sum(e["asrn_noised"] for e in records.values())),
    }


def write_report(
    out: OutputDir | str | os.PathLike[str], runs_from: Sequence[str | os.PathLike[str]] = ()
) -> dict[str, Any]:
    """Gather the runs in ``out`` (and in the drive folders ``runs_from``, see :func:`read_runs`)
    into ``episodes.csv``, ``evaluations.csv``, ``summary.json``, ``summary.md`` and the figures
    ``drive.png`` and ``drive-seeds.png``. Only finished runs enter the estimates."""
    out = out if isinstance(out, OutputDir) else OutputDir(out, force=True)
    runs = read_runs(out.path, runs_from)
    if not runs:
        raise ValueError(f"no runs found under {os.fspath(out.path / 'runs')!r}")
    check_one_setting(runs)
    out.claim(*REPORT_FILES)
    keys = sorted(runs)
    out.write_csv("episodes.csv", [r for k in keys for r in runs[k]["episodes"]], EPISODE_FIELDS)
    out.write_csv("evaluations.csv", [r for k in keys for r in runs[k]["evaluations"]], EVAL_FIELDS)
    summary = summarise(runs)
    out.write_json("summary.json", summary)
    out.write_text("summary.md", markdown_table(summary))
    from asrn.experiments.drive.plot import plot_curves, plot_seeds

    out.save_figure(plot_curves(runs), "drive.png")
    out.save_figure(plot_seeds(summary), "drive-seeds.png")
    return summary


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


__all__ = [
    "REPORT_FILES",
    "check_one_setting",
    "markdown_table",
    "print_summary",
    "read_runs",
    "summarise",
    "write_report",
]
