"""The suite's statistics, figures and report, from its runs alone (``runs.csv`` and the curves).

Per (task, algorithm): each condition's IQM of final returns with a bootstrap 95% interval over
seeds; the paired differences ``asrn - none`` and ``asrn - uniform-matched`` (mean over seeds of the
per-seed difference, percentile bootstrap over seeds), and a verdict: *no difference* where every
seed's pair scores the same (flagged ``no_noise`` where the conditions added no noise at all, e.g.
ASRN on constant rewards: the same runs), else *helps* / *hurts* where the interval excludes 0,
otherwise *unresolved*, with the smallest difference the seeds could have detected (two-sided 5%,
power 80%, from the spread of the paired differences). These per-task intervals are uncorrected for
the many comparisons a report makes, so each comparison also carries the two-sided p-value of the
paired sign-flip permutation test of its mean difference, Holm-adjusted over every comparison in the
report (its family), and a second verdict read off it: *helps* / *hurts* where the adjusted p-value
is below 0.05, in the direction of the mean difference, otherwise *unresolved* (*no difference*
stays as it is).

Across tasks (Agarwal et al. 2021), per algorithm, over the tasks with a reference return: the IQM
of normalised scores of every run, with a task-stratified bootstrap interval; the probability of
improvement ``P(asrn > none)`` and ``P(asrn > uniform-matched)``, the mean over tasks of each
task's paired ``P(X > Y)`` (ties half), with a task-stratified bootstrap interval; performance
profiles (the fraction of runs scoring above tau) with bands.
"""

from __future__ import annotations

import html
import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from asrn import stats
from asrn.experiments.suite import tasks as table

COMPARISONS = (("asrn", "none"), ("asrn", "uniform-matched"))
VERDICTS = ("helps", "hurts", "unresolved", "no difference")
"""A paired comparison's verdicts, in the order the summary counts them."""
TAUS = np.linspace(-0.25, 1.25, 61)
N_RESAMPLES = 2000
N_PERMUTATIONS = 20000
"""Random sign flips per permutation test: the smallest p-value is 1 / 20001, which Holm's
adjustment over a family of up to about 1000 comparisons still brings below ``ALPHA``."""
ALPHA = 0.05
"""The family-wise level of the Holm-adjusted verdicts."""
COLUMNS = (
    "task",
    "group",
    "algo",
    "variant",
    "seed",
    "final_return",
    "train_return",
    "normalized",
    "train_normalized",
    "r_random",
    "r_ref",
    "sigma",
    "asrn_calibrated",
    "asrn_noised",
    "asrn_noise_var_sum",
    "asrn_noise_rms",
)


def _by(rows: Sequence[dict[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _est(e: stats.Estimate) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in e.to_dict().items()}


def _paired(rows_x: list[dict[str, Any]], rows_y: list[dict[str, Any]], key: str) -> tuple[np.ndarray, np.ndarray]:
    y = {r["seed"]: float(r[key]) for r in rows_y}
    seeds = sorted(s for s in (r["seed"] for r in rows_x) if s in y)
    x = {r["seed"]: float(r[key]) for r in rows_x}
    return np.array([x[s] for s in seeds]), np.array([y[s] for s in seeds])


def _no_noise(rows: Sequence[dict[str, Any]]) -> bool:
    """Whether a condition's runs added no reward noise at all (ASRN's measured RMS, or the
    uniform condition's sigma, 0 on every seed): its runs are the plain learner's."""
    for r in rows:
        rms = float(r.get("asrn_noise_rms", math.nan))
        if r["variant"] == "none":
            continue
        if r["variant"] == "asrn" and not (math.isfinite(rms) and rms == 0.0):
            return False
        if r["variant"] != "asrn" and float(r.get("sigma", math.nan)) != 0.0:
            return False
    return True


def task_summary(rows: Sequence[dict[str, Any]], seed: int = 0) -> list[dict[str, Any]]:
    """Per (task, algo): the conditions' IQMs and the paired comparisons with their verdicts."""
    out = []
    for (task, algo), cell in _by(rows, "task", "algo").items():
        by_variant = _by(cell, "variant")
        entry: dict[str, Any] = {
            "task": task,
            "algo": algo,
            "group": cell[0]["group"],
            "conditions": {},
            "comparisons": {},
        }
        for (variant,), vrows in by_variant.items():
            x = np.array([float(r["final_return"]) for r in vrows])
            noise = [float(r["asrn_noise_rms"]) for r in vrows if math.isfinite(float(r["asrn_noise_rms"]))]
            entry["conditions"][variant] = {
                "seeds": len(vrows),
                "iqm": _est(stats.iqm_ci(x, n_resamples=N_RESAMPLES, seed=seed)),
                "mean": float(x.mean()),
                "normalized_iqm": _finite(stats.iqm([float(r["normalized"]) for r in vrows])),
                "sigma": float(vrows[0]["sigma"]),
                "noise_rms_mean": float(np.mean(noise)) if noise else None,
            }
        for a, b in COMPARISONS:
            if (a,) not in by_variant or (b,) not in by_variant:
                continue
            x, y = _paired(by_variant[(a,)], by_variant[(b,)], "final_return")
            if x.size < 2:
                continue
            d = x - y
            diff = stats.bootstrap_ci(d, np.mean, n_resamples=N_RESAMPLES, seed=seed)
            sd = float(d.std(ddof=1))
            detect = stats.detectable_difference(sd, x.size) / math.sqrt(2) if sd > 0 else 0.0
            if not np.any(d):
                verdict = "no difference"
            else:
                verdict = "helps" if diff.low > 0 else "hurts" if diff.high < 0 else "unresolved"
            entry["comparisons"][f"{a} - {b}"] = {
                "pairs": int(x.size),
                "difference": _est(diff),
                "p_improvement": _est(
                    stats.paired_probability_of_improvement(x, y, n_resamples=N_RESAMPLES, seed=seed)
                ),
                "verdict": verdict,
                "p": stats.paired_permutation_test(x, y, n_resamples=N_PERMUTATIONS, seed=seed) if np.any(d) else 1.0,
                "detectable": detect,
                "no_noise": _no_noise(by_variant[(a,)]) and (b == "none" or _no_noise(by_variant[(b,)])),
            }
        out.append(entry)
    _holm(out)
    return out


def _holm(per_task: list[dict[str, Any]]) -> None:
    """Holm-adjust the p-values of every comparison in ``per_task`` as one family, in place, and add
    the verdict the adjusted p-value gives."""
    family = [e for t in per_task for e in t["comparisons"].values()]
    if not family:
        return
    adjusted = stats.holm_adjust(np.array([e["p"] for e in family]))
    for e, p in zip(family, adjusted, strict=True):
        e["p_holm"] = float(p)
        if e["verdict"] == "no difference":
            e["verdict_holm"] = "no difference"
        elif p < ALPHA:
            e["verdict_holm"] = "helps" if e["difference"]["value"] > 0 else "hurts"
        else:
            e["verdict_holm"] = "unresolved"


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _matrix(rows: Sequence[dict[str, Any]], algo: str, variant: str, tasks: list[str], key: str) -> np.ndarray | None:
    """(seeds, tasks) of ``key`` for the seeds every task has, or None."""
    cols = []
    common: set[int] | None = None
    per = {}
    for t in tasks:
        vals = {
            r["seed"]: float(r[key]) for r in rows if r["task"] == t and r["algo"] == algo and r["variant"] == variant
        }
        per[t] = vals
        common = set(vals) if common is None else common & set(vals)
    if not common:
        return None
    seeds = sorted(common)
    for t in tasks:
        cols.append([per[t][s] for s in seeds])
    m = np.array(cols).T
    return m if np.isfinite(m).all() else None


def aggregate(
    rows: Sequence[dict[str, Any]], seed: int = 0, per_task: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """Per algorithm: IQM of normalised scores per condition, probabilities of improvement,
    profiles, and the counts of tasks ASRN helps, hurts, or leaves unresolved (from ``per_task``,
    ``task_summary(rows, seed)``'s, computed here when not given)."""
    out: dict[str, Any] = {}
    per_task = task_summary(rows, seed) if per_task is None else per_task
    for algo in sorted({r["algo"] for r in rows}):
        tasks = sorted(
            {r["task"] for r in rows if r["algo"] == algo and math.isfinite(float(r["r_ref"]))},
            key=list(table.TASKS).index,
        )
        entry: dict[str, Any] = {"tasks": tasks, "iqm": {}, "p_improvement": {}, "profiles": {}, "verdicts": {}}
        for variant in ("none", "asrn", "uniform-matched"):
            m = _matrix(rows, algo, variant, tasks, "normalized")
            if m is None:
                continue
            entry["iqm"][variant] = _est(stats.aggregate_iqm(m, n_resamples=N_RESAMPLES, seed=seed))
            entry["profiles"][variant] = stats.performance_profile(
                m, TAUS, n_resamples=N_RESAMPLES, seed=seed
            ).to_dict()
        for a, b in COMPARISONS:
            x, y = _matrix(rows, algo, a, tasks, "final_return"), _matrix(rows, algo, b, tasks, "final_return")
            if x is None or y is None or x.shape != y.shape:
                continue
            entry["p_improvement"][f"{a} > {b}"] = _est(
                stats.aggregate_probability_of_improvement(x, y, n_resamples=N_RESAMPLES, seed=seed)
            )
        entry["verdicts_holm"] = {}
        for comp in (f"{a} - {b}" for a, b in COMPARISONS):
            for key, field in (("verdicts", "verdict"), ("verdicts_holm", "verdict_holm")):
                counts = dict.fromkeys(VERDICTS, 0)
                for t in per_task:
                    if t["algo"] == algo and comp in t["comparisons"]:
                        counts[t["comparisons"][comp][field]] += 1
                entry[key][comp] = counts
        out[algo] = entry
    return out


def validation(rows: Sequence[dict[str, Any]], seed: int = 0) -> list[dict[str, Any]]:
    """The engine against the published returns of its settings' sources (condition none)."""
    out = []
    for task in table.TASKS.values():
        for pub in task.published:
            x = np.array(
                [
                    float(r["final_return"])
                    for r in rows
                    if r["task"] == task.id and r["algo"] == pub.algo and r["variant"] == "none"
                ]
            )
            if x.size == 0:
                continue
            mean = stats.bootstrap_ci(x, np.mean, n_resamples=N_RESAMPLES, seed=seed)
            lo, hi = float(np.min(x)), float(np.max(x))
            # Reached: the published return (one run in its source) is inside or below the 95%
            # interval of our mean over seeds (higher returns are better on every task).
            reached = mean.high >= pub.value
            out.append(
                {
                    "task": task.id,
                    "algo": pub.algo,
                    "published": pub.value,
                    "source": table.SOURCES[pub.source],
                    "seeds": int(x.size),
                    "mean": _est(mean),
                    "iqm": float(stats.iqm(x)),
                    "range": [lo, hi],
                    "verdict": "reached" if reached else "short",
                }
            )
    return out


def summarise(
    rows: Sequence[dict[str, Any]], r_random: dict[str, float], sigmas: dict, meta: dict[str, Any]
) -> dict[str, Any]:
    per_task = task_summary(rows)
    return {
        "meta": meta,
        "r_random": r_random,
        "sigma_matched": {f"{t}/{a}": s for (t, a), s in sigmas.items()},
        "tasks": per_task,
        "aggregate": aggregate(rows, per_task=per_task),
        "validation": validation(rows),
        "definitions": {
            "final_return": f"mean return of {meta.get('eval_episodes')} greedy episodes of the final policy "
            "on the task without its reward wrapper",
            "train_return": "mean return of the training episodes, averaged over the run's stretches "
            "(the learning-curve area)",
            "normalized": "(R - R_random) / (R_ref - R_random)",
            "verdict": "no difference: every seed's pair scores the same (no_noise: the conditions added no "
            "noise, the same runs); helps / hurts: the 95% bootstrap interval of the mean paired difference "
            "excludes 0; otherwise unresolved",
            "p": "two-sided p-value of the paired sign-flip permutation test of the mean difference "
            f"({N_PERMUTATIONS} random flips)",
            "p_holm": "p Holm-adjusted over every comparison in the report; verdict_holm: helps / hurts where "
            f"p_holm < {ALPHA}, otherwise unresolved (no difference as it is)",
            "detectable": "the smallest mean paired difference the seeds detect with 80% power at 5% "
            "(normal approximation)",
        },
    }


def _fmt(e: dict[str, Any] | None, digits: int = 2) -> str:
    if not e or e.get("value") is None:
        return "n/a"
    return f"{e['value']:.{digits}f} [{e['low']:.{digits}f}, {e['high']:.{digits}f}]"


def _verdict_text(e: dict[str, Any]) -> str:
    if e["verdict"] == "no difference":
        return "no difference: " + (
            "no noise added, the same runs" if e.get("no_noise") else "every seed scores the same"
        )
    holm = f"; Holm: {e['verdict_holm']}, adjusted p {e['p_holm']:.2g}" if "p_holm" in e else ""
    return f"{e['verdict']} (detectable {e['detectable']:.2g}{holm})"


def summary_markdown(summary: dict[str, Any]) -> str:
    meta = summary["meta"]
    lines = [f"# The standard suite{' (smoke: its numbers mean nothing)' if meta.get('smoke') else ''}", ""]
    lines.append(
        f"{meta['runs']} runs: {len({t['task'] for t in summary['tasks']})} tasks x "
        f"{', '.join(sorted({t['algo'] for t in summary['tasks']}))} x "
        f"{', '.join(meta['variants'])}, "
        f"seeds {meta['seed_start']}..{meta['seed_start'] + meta['seeds'] - 1}; "
        f"{meta['train_seconds'] / 3600:.2f} hours of training in the chunks (the sum of their wall times)."
    )
    if meta.get("left_out"):
        lines += ["", f"Left out, some of their chunks not done yet: {', '.join(meta['left_out'])}."]
    lines += ["", "## Across tasks (normalised scores; tasks with a reference return)", ""]
    lines.append(
        "| algo | IQM none | IQM asrn | IQM uniform-matched | P(asrn > none) | P(asrn > uniform-matched) "
        "| tasks: asrn vs none helps / hurts / unresolved / no difference | asrn vs uniform-matched "
        "| Holm: asrn vs none | Holm: asrn vs uniform-matched |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for algo, a in summary["aggregate"].items():
        counts = [
            a[key].get(comp, {})
            for key in ("verdicts", "verdicts_holm")
            for comp in ("asrn - none", "asrn - uniform-matched")
        ]
        lines.append(
            f"| {algo} | {_fmt(a['iqm'].get('none'))} | {_fmt(a['iqm'].get('asrn'))} | "
            f"{_fmt(a['iqm'].get('uniform-matched'))} | {_fmt(a['p_improvement'].get('asrn > none'))} | "
            f"{_fmt(a['p_improvement'].get('asrn > uniform-matched'))} | "
            + " | ".join(" / ".join(str(v.get(k, 0)) for k in VERDICTS) for v in counts)
            + " |"
        )
    lines += ["", "## Per task (final return IQM; paired mean differences)", ""]
    lines.append(
        "| task | algo | none | asrn | uniform-matched | asrn - none | verdict | asrn - uniform-matched | verdict |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for t in summary["tasks"]:
        c, d = t["conditions"], t["comparisons"]
        row = [t["task"], t["algo"]]
        row += [_fmt(c.get(v, {}).get("iqm")) for v in ("none", "asrn", "uniform-matched")]
        for comp in ("asrn - none", "asrn - uniform-matched"):
            e = d.get(comp)
            row += [
                _fmt(e["difference"]) if e else "n/a",
                _verdict_text(e) if e else "",
            ]
        lines.append("| " + " | ".join(row) + " |")
    if summary["validation"]:
        lines += ["", "## Engine validation (condition none against the published return)", ""]
        lines.append("| task | algo | published | ours: mean [95%] | seed range | verdict |")
        lines.append("|---|---|---|---|---|---|")
        for v in summary["validation"]:
            lines.append(
                f"| {v['task']} | {v['algo']} | {v['published']:g} | {_fmt(v['mean'])} | "
                f"{v['range'][0]:.1f} .. {v['range'][1]:.1f} | {v['verdict']} |"
            )
    return "\n".join(lines) + "\n"


def report_html(summary: dict[str, Any], figures: Sequence[str]) -> str:
    body = html.escape(summary_markdown(summary))
    imgs = "\n".join(f'<p><img src="{html.escape(f)}" style="max-width:100%"></p>' for f in figures)
    head = "<!doctype html><html><head><meta charset='utf-8'><title>asrn suite</title></head>"
    return f"{head}<body><pre>{body}</pre>{imgs}</body></html>\n"


__all__ = ["COLUMNS", "aggregate", "report_html", "summarise", "summary_markdown", "task_summary", "validation"]
