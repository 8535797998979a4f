"""The ``rebooted`` study: the follow-up's remedies for the boring-areas trap in long games, and their controls.

Noulawe Tchamanbe and Melatagia Yonta (2021) report that ASRN with a frozen fit fails in long games
and propose to *reboot* it. Their setting, as read from their program: two arms, left
``Normal(0, 0.5^2)`` (boring) and right ``Normal(1, 7^2)`` (interesting); the tabular learner with
alpha 0.1, gamma 0.9, Q initialised to the true values ``mu / (1 - gamma)`` = (0, 10), self
bootstrap; epsilon decayed by 0.999 before each choice while above its floor; the scheme with 5
bins, ``K = T / 10``, frozen. Conditions (:data:`CONDITIONS`):

- ``pure``: epsilon 0 throughout, no ASRN;
- ``exploration``: epsilon from 1, no ASRN;
- ``exploration-floor``: epsilon from 1 with the floor 0.01, no ASRN (``rasrn``'s baseline);
- ``asrn``: epsilon from 1, the frozen scheme;
- ``rasrn``: the periodic scheme (``P = T / 5``, ``K = P / 10``) with the floor 0.01 ("continuous
  epsilon decay");
- ``rasrn-eps``: periodic, epsilon back to 1 at each reboot, no floor ("full");
- ``rasrn-eps-alpha``: periodic, epsilon back to 1 and alpha halved at each reboot, no floor
  ("stepwise alpha decay").

The controls a reviewer asks of the remedies, each one change away from a condition above:

- ``asrn-early``: frozen ASRN calibrated early, ``K = 1000`` (at most ``T / 10``);
- ``asrn-floor``: frozen ASRN at ``K = T / 10`` with ``rasrn``'s floor 0.01;
- ``reboot-eps-nonoise``: ``rasrn-eps``'s reboots without noise (a periodic scheme whose every
  bin's sigma is 0, so that the reboots keep their pulls);
- ``reboot-eps-alpha-nonoise``: ``rasrn-eps-alpha``'s reboots without noise;
- the calibration scan ``asrn-k<K>``: frozen ASRN for ``K`` on the grid 100, 300, 1000, 3000, ...
  up to ``T / 10`` (:func:`scan_calibrations`; its points at 1000 and ``T / 10`` are ``asrn-early``
  and ``asrn``).

Every comparison of :data:`COMPARISONS` is paired (agent ``i`` of two conditions is one seed): the
mean difference of good shares with a bootstrap interval over agents and the paired permutation
test of it, Holm-adjusted across the family, beside the paired probability that an agent does
better under the first condition.

A reboot happens at pull ``i != 0`` with ``i % P == 0``, before that pull's choice, when the scheme's
own procedure starts over (:mod:`asrn.learners.reboot`). Every condition is one
:class:`~asrn.learners.tabular.TabularConfig` and one :class:`~asrn.scheme.ASRNConfig`: options of
the learner and of the scheme, no separate code. Metrics per agent: ``good_share``, the share of
pulls at which ``Q_right > Q_left`` before the pull's choice, and ``gain``, the game's total raw
reward. The conditions share their seed: they are the same agents on the same draws until their
settings first make them differ.

Files (in ``DIR/rebooted/``): ``agents.csv`` (``condition,pulls,agent,good_share,gain``),
``curves.csv`` (per condition and bin of ``T / 1000`` pulls, the fraction of agents whose greedy
arm is the right one), ``summary.json`` (per condition the mean good share and mean gain with 95%
bootstrap intervals, and the 5%-95% range of the means of consecutive groups of 10 agents, the
follow-up's sample size; ``comparisons``, the paired family with its Holm-adjusted p-values;
``calibration_scan``, frozen ASRN's good share per ``K``), ``rebooted.png`` and ``.pdf``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json
from asrn.envs.karmed import KArms
from asrn.learners.reboot import reboot_pulls
from asrn.learners.tabular import TabularConfig
from asrn.scheme import ASRNConfig
from asrn.stats import bootstrap_ci, holm_adjust, paired_permutation_test, paired_probability_of_improvement

STUDY = "rebooted"
PULLS = 10**6
"""T of the study (the follow-up's long game); ``--pulls`` changes it."""
AGENTS = 1000
SMOKE_PULLS = 10**4
"""``--smoke``: this T (and 50 agents)."""
ARMS = KArms(mu=(0.0, 1.0), sigma=(0.5, 7.0))
"""Left ``Normal(0, 0.5^2)`` (boring), right ``Normal(1, 7^2)`` (interesting)."""
LEARNER = TabularConfig(alpha=0.1, gamma=0.9, epsilon=1.0, epsilon_decay=0.999, bootstrap="self", init="optimal")
"""The follow-up's learner: Q starts at ``mu / (1 - gamma)`` = (0, 10)."""
N_BINS = 5
FLOOR = 0.01
GROUP = 10
"""Agents per group for the spread of the follow-up's 10-agent means."""
CURVE_POINTS = 1000
EARLY = 1000
"""``asrn-early``'s K (at most ``T / 10``)."""
FOLLOW_UP = ("pure", "exploration", "exploration-floor", "asrn", "rasrn", "rasrn-eps", "rasrn-eps-alpha")
"""The follow-up's conditions."""
CONTROLS = ("asrn-early", "asrn-floor", "reboot-eps-nonoise", "reboot-eps-alpha-nonoise")
"""The controls of the remedies: frozen ASRN calibrated early, frozen ASRN with the floor, the reboots
without noise."""
CONDITIONS = FOLLOW_UP + CONTROLS
"""The named conditions, in the order of the files; the calibration scan's follow them."""
SCAN_PREFIX = "asrn-k"
COMPARISONS = (
    ("asrn", "exploration", "frozen ASRN (K = T/10) against no ASRN"),
    ("rasrn", "asrn", "the follow-up's claim: a reboot against frozen ASRN"),
    ("rasrn-eps", "asrn", "the follow-up's claim: a reboot against frozen ASRN"),
    ("rasrn-eps-alpha", "asrn", "the follow-up's claim: a reboot against frozen ASRN"),
    ("rasrn", "exploration-floor", "rasrn against its baseline, the floor without ASRN"),
    ("asrn-floor", "asrn", "the floor added to frozen ASRN"),
    ("rasrn", "asrn-floor", "the reboots against frozen ASRN with the same floor"),
    ("reboot-eps-nonoise", "exploration", "the epsilon reset alone, no noise"),
    ("reboot-eps-alpha-nonoise", "exploration", "the epsilon reset and alpha halving alone, no noise"),
    ("rasrn-eps", "reboot-eps-nonoise", "what the noise adds to the epsilon reset"),
    ("rasrn-eps-alpha", "reboot-eps-alpha-nonoise", "what the noise adds to the reset and alpha halving"),
    ("asrn-early", "asrn", "calibrating early (K = 1000) against K = T/10"),
    ("rasrn", "asrn-early", "a reboot against frozen ASRN calibrated early"),
    ("rasrn-eps", "asrn-early", "a reboot against frozen ASRN calibrated early"),
    ("rasrn-eps-alpha", "asrn-early", "a reboot against frozen ASRN calibrated early"),
)
"""The study's family of paired comparisons ``(x, y, what it asks)``; Holm's adjustment runs over
all of them."""
ALPHA = 0.05
"""Family-wise level of the comparisons' verdicts."""
PERMUTATIONS = 10000
"""Random sign flips of each comparison's permutation test."""
AGENT_FIELDS = ["condition", "pulls", "agent", "good_share", "gain"]
CURVE_FIELDS = ["condition", "asrn", "refit", "pull", "pulls_in_bin", "good_share"]


@dataclass(frozen=True)
class Condition:
    """One condition of the study: the learner and the scheme (``None``: ASRN off)."""

    name: str
    learner: TabularConfig
    asrn: ASRNConfig | None

    @property
    def refit(self) -> str:
        return "none" if self.asrn is None else self.asrn.refit


def early_calibration(pulls: int) -> int:
    """``asrn-early``'s K: 1000, or ``T / 10`` in games shorter than 10^4 pulls."""
    return min(EARLY, pulls // 10)


def scan_calibrations(pulls: int) -> list[int]:
    """The calibration scan's K: 100, 300, 1000, 3000, ... up to ``T / 10``, and ``T / 10`` itself."""
    top = pulls // 10
    grid = [m * 10**j for j in range(2, 19) for m in (1, 3) if m * 10**j <= top]
    return sorted(set(grid) | {top})


def scan_name(k: int, pulls: int) -> str:
    """The condition of the scan's point ``K``: ``asrn`` at ``T / 10``, ``asrn-early`` at its K, else
    ``asrn-k<K>``."""
    if k == pulls // 10:
        return "asrn"
    if k == early_calibration(pulls):
        return "asrn-early"
    return f"{SCAN_PREFIX}{k}"


def condition_names(pulls: int) -> list[str]:
    """Every condition of a game of ``pulls`` pulls: :data:`CONDITIONS`, then the scan's own points."""
    scan = [scan_name(k, pulls) for k in scan_calibrations(pulls)]
    return list(CONDITIONS) + [n for n in scan if n not in CONDITIONS]


def condition(
    name: str,
    pulls: int,
    period: int | None = None,
    calibration: int | None = None,
    n_bins: int = N_BINS,
    learner: TabularConfig = LEARNER,
) -> Condition:
    """The condition ``name`` for a game of ``pulls`` pulls.

    ``period`` (default ``pulls // 5``) and ``calibration`` (default ``period // 10`` for the
    rebooted conditions, ``pulls // 10`` for ``asrn`` and ``asrn-floor``, :func:`early_calibration`
    for ``asrn-early``, ``K`` for ``asrn-k<K>``) and ``n_bins`` may be set for tiny games.
    """
    scan_k = None
    if name.startswith(SCAN_PREFIX) and name[len(SCAN_PREFIX) :].isdigit():
        scan_k = int(name[len(SCAN_PREFIX) :])
    elif name not in CONDITIONS:
        raise ValueError(f"unknown condition {name!r} (known: {', '.join(CONDITIONS)}, {SCAN_PREFIX}<K>)")
    period = pulls // 5 if period is None else period
    if name == "pure":
        return Condition(name, replace(learner, epsilon=0.0), None)
    if name == "exploration":
        return Condition(name, learner, None)
    if name == "exploration-floor":
        return Condition(name, replace(learner, epsilon_min=FLOOR), None)
    if name in ("asrn", "asrn-floor", "asrn-early") or scan_k is not None:
        default = {"asrn-early": early_calibration(pulls)}.get(name, pulls // 10 if scan_k is None else scan_k)
        k = default if calibration is None else calibration
        floored = replace(learner, epsilon_min=FLOOR) if name == "asrn-floor" else learner
        return Condition(name, floored, ASRNConfig(calibration=k, n_bins=n_bins))
    k = period // 10 if calibration is None else calibration
    # Without noise: every bin's sigma 0 (the uniform control at 0), so the scheme reboots on time
    # and changes no reward.
    sigma = 0.0 if name.endswith("-nonoise") else None
    scheme = ASRNConfig(calibration=k, n_bins=n_bins, refit="periodic", period=period, uniform_sigma=sigma)
    if name == "rasrn":
        return Condition(name, replace(learner, epsilon_min=FLOOR), scheme)
    if name in ("rasrn-eps", "reboot-eps-nonoise"):
        return Condition(name, replace(learner, reboot_epsilon=True), scheme)
    return Condition(name, replace(learner, reboot_epsilon=True, reboot_alpha=0.5), scheme)


def conditions(pulls: int) -> list[Condition]:
    return [condition(name, pulls) for name in condition_names(pulls)]


def _seed(seed: int) -> np.random.SeedSequence:
    # One seed for every condition (the same agents); spawn key 3: the fourth study.
    return np.random.SeedSequence(entropy=seed, spawn_key=(3,))


def simulate_condition(cond: Condition, agents: int, pulls: int, seed: int):
    from asrn.learners.fast import simulate

    stride = max(1, pulls // CURVE_POINTS)
    return simulate(cond.learner, ARMS, agents, pulls, seed=_seed(seed), asrn=cond.asrn, stride=stride)


def group_means(x: np.ndarray, group: int = GROUP) -> np.ndarray:
    """Means of consecutive groups of ``group`` agents (a last, incomplete group is left out)."""
    n = (x.size // group) * group
    return x[:n].reshape(-1, group).mean(axis=1)


def _estimate(x: np.ndarray, seed: int) -> dict[str, Any]:
    est = bootstrap_ci(x, np.mean, seed=seed).to_dict()
    est["value"] = float(np.mean(x))
    groups = group_means(x)
    if groups.size:
        lo, hi = np.percentile(groups, [5, 95])
        est["groups_of_10"] = {"low": float(lo), "high": float(hi), "groups": int(groups.size)}
    else:
        est["groups_of_10"] = {"low": float("nan"), "high": float("nan"), "groups": 0}
    return est


def summary_row(cond: Condition, good: np.ndarray, gain: np.ndarray, pulls: int, seed: int) -> dict[str, Any]:
    asrn = cond.asrn
    return {
        "condition": cond.name,
        "asrn": asrn is not None,
        "refit": cond.refit,
        "agents": int(good.size),
        "pulls": pulls,
        "calibration": None if asrn is None else asrn.calibration,
        "period": None if asrn is None or asrn.period is None else asrn.period,
        "n_bins": None if asrn is None else asrn.n_bins,
        "epsilon": cond.learner.epsilon,
        "epsilon_min": cond.learner.epsilon_min,
        "reboot_epsilon": bool(cond.learner.reboot_epsilon),
        "reboot_alpha": cond.learner.reboot_alpha,
        "noise": "none" if asrn is None or asrn.uniform_sigma == 0.0 else "asrn",
        "reboots": [int(p) for p in reboot_pulls(asrn, pulls)],
        "good_share": _estimate(good, seed),
        "gain": _estimate(gain, seed),
    }


def run_rebooted(
    owner: OutputDir,
    agents: int = AGENTS,
    pulls: int = PULLS,
    seed: int = 0,
    progress: Callable[[str], None] = print,
    smoke: bool = False,
) -> dict[str, Any]:
    """Run every condition; write ``rebooted/agents.csv``, ``curves.csv`` and ``summary.json`` (marked
    ``"smoke"`` for a ``--smoke`` run, as the other studies' summaries are)."""
    names = [f"{STUDY}/{f}" for f in ("agents.csv", "curves.csv", "summary.json")]
    owner.claim(*names)
    rows, curves, agent_rows, goods = [], [], [], {}
    for cond in conditions(pulls):
        start = time.perf_counter()
        run = simulate_condition(cond, agents, pulls, seed)
        good, gain = run.good_share, run.agent_gain
        goods[cond.name] = good
        row = summary_row(cond, good, gain, pulls, seed)
        rows.append(row)
        for a in range(agents):
            agent_rows.append([cond.name, pulls, a, float(good[a]), float(gain[a])])
        for b, (n, frac) in enumerate(zip(run.bin_pulls, run.fraction_right, strict=True)):
            curves.append([cond.name, cond.asrn is not None, cond.refit, b * run.stride, int(n), float(frac)])
        g, w = row["good_share"], row["gain"]
        progress(
            f"  {STUDY}: {cond.name}: good share {g['value']:.3f} [{g['low']:.3f}, {g['high']:.3f}], "
            f"gain {w['value']:.0f} [{w['low']:.0f}, {w['high']:.0f}] ({time.perf_counter() - start:.1f} s)"
        )
    owner.write_csv(f"{STUDY}/agents.csv", agent_rows, AGENT_FIELDS)
    owner.write_csv(f"{STUDY}/curves.csv", curves, CURVE_FIELDS)
    summary = {
        "study": STUDY,
        "seed": seed,
        "agents": agents,
        "pulls": pulls,
        "smoke": smoke,
        "arms": {"mu": list(ARMS.mu), "sigma": list(ARMS.sigma)},
        "learner": asdict(LEARNER),
        "intervals": "95% percentile bootstrap over agents (10000 resamples); groups_of_10: 5%-95% range of "
        "the means of consecutive groups of 10 agents",
        "rows": rows,
        "comparisons_method": f"paired over agents (agent i of two conditions is one seed): the mean difference "
        f"of good shares x - y with a 95% percentile bootstrap over agents; its two-sided paired permutation test "
        f"({PERMUTATIONS} random sign flips, so no p-value is below 1/{PERMUTATIONS + 1}); Holm's adjustment of "
        f"those p-values across the {len(COMPARISONS)} comparisons, a verdict where the adjusted p-value is below "
        f"{ALPHA}; beside it P(x > y), the share of agents doing better under x (ties half), with a 95% bootstrap "
        f"over agents",
        "comparisons": compare(goods, seed),
        "calibration_scan": [{"calibration": k, "condition": scan_name(k, pulls)} for k in scan_calibrations(pulls)],
    }
    owner.write_json(f"{STUDY}/summary.json", summary)
    return summary


def compare(goods: dict[str, np.ndarray], seed: int) -> list[dict[str, Any]]:
    """The paired family :data:`COMPARISONS` on the agents' good shares, Holm-adjusted."""
    out = []
    for x, y, question in COMPARISONS:
        if x not in goods or y not in goods:
            continue
        a, b = goods[x], goods[y]
        diff = bootstrap_ci(a - b, np.mean, seed=seed).to_dict()
        diff["value"] = float(np.mean(a) - np.mean(b))
        out.append(
            {
                "x": x,
                "y": y,
                "question": question,
                "mean_difference": diff,
                "p_x_beats_y": paired_probability_of_improvement(a, b, seed=seed).to_dict(),
                "better": int(np.sum(a > b)),
                "worse": int(np.sum(a < b)),
                "ties": int(np.sum(a == b)),
                "p_value": paired_permutation_test(a, b, n_resamples=PERMUTATIONS, seed=seed),
            }
        )
    adjusted = holm_adjust(np.array([c["p_value"] for c in out]))
    for c, p in zip(out, adjusted, strict=True):
        c["p_holm"] = float(p)
        c["verdict"] = verdict(c)
    return out


def verdict(c: dict[str, Any]) -> str:
    """``higher`` / ``lower`` (the sign of the mean difference) where the Holm-adjusted permutation
    test rejects at :data:`ALPHA`, else ``no difference resolved``."""
    if c["p_holm"] >= ALPHA:
        return "no difference resolved"
    return "higher" if c["mean_difference"]["value"] > 0 else "lower"


# -- the figure -----------------------------------------------------------------------------------

COLOURS = {
    "pure": "tab:grey",
    "exploration": "tab:red",
    "exploration-floor": "tab:orange",
    "asrn": "tab:green",
    "rasrn": "tab:blue",
    "rasrn-eps": "tab:purple",
    "rasrn-eps-alpha": "tab:brown",
    "asrn-early": "tab:olive",
    "asrn-floor": "tab:cyan",
    "reboot-eps-nonoise": "tab:pink",
    "reboot-eps-alpha-nonoise": "black",
}


def read_curves(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    import csv

    out: dict[str, dict[str, list[float]]] = {}
    with open(folder / "curves.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            c = out.setdefault(row["condition"], {"pull": [], "good_share": []})
            c["pull"].append(float(row["pull"]))
            c["good_share"].append(float(row["good_share"]))
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in out.items()}


def _named_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for r in summary["rows"] if r["condition"] in CONDITIONS]


def plot_rebooted(owner: OutputDir) -> list[Path]:
    """Good share over pulls per named condition (the reboots marked, the controls dashed), the final
    means with their intervals and 10-agent ranges, and frozen ASRN's good share against its K; from
    the files only."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = owner.path / STUDY
    summary = read_json(folder / "summary.json", what=f"{STUDY} summary")
    curves = read_curves(folder)
    named = _named_rows(summary)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), gridspec_kw={"width_ratios": [1.6, 1, 0.9]})
    ax = axes[0]
    reboots: set[int] = set()
    for row in named:
        c = curves.get(row["condition"])
        ls = "--" if row["condition"] in CONTROLS else "-"
        if c is not None:
            ax.plot(
                c["pull"], c["good_share"], color=COLOURS.get(row["condition"]), lw=1.1, ls=ls, label=row["condition"]
            )
        reboots.update(row["reboots"])
    for i, p in enumerate(sorted(reboots)):
        ax.axvline(p, color="black", ls=":", lw=0.8, label="reboot" if i == 0 else None)
    ax.set_xlabel("pull")
    ax.set_ylabel("fraction of agents with Q_right > Q_left")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="center right")
    ax.set_title(f"good share over pulls, T = {summary['pulls']:.0e} (controls dashed)", fontsize=10)
    ax = axes[1]
    for i, row in enumerate(named):
        g = row["good_share"]
        colour = COLOURS.get(row["condition"])
        grp = g["groups_of_10"]
        ax.plot([grp["low"], grp["high"]], [i, i], color=colour, lw=6, alpha=0.25, solid_capstyle="butt")
        ax.errorbar(
            g["value"],
            i,
            xerr=[[max(0.0, g["value"] - g["low"])], [max(0.0, g["high"] - g["value"])]],
            color=colour,
            marker="o",
            capsize=3,
        )
    ax.set_yticks(range(len(named)), [r["condition"] for r in named], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("mean good share, 95% CI (band: 10-agent means, 5%-95%)", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[2]
    rows = {r["condition"]: r for r in summary["rows"]}
    scan = [(p["calibration"], rows[p["condition"]]["good_share"]) for p in summary.get("calibration_scan", [])]
    if scan:
        ks = np.array([k for k, _ in scan], dtype=float)
        v = np.array([g["value"] for _, g in scan])
        err = np.array(
            [[max(0.0, g["value"] - g["low"]) for _, g in scan], [max(0.0, g["high"] - g["value"]) for _, g in scan]]
        )
        ax.errorbar(ks, v, yerr=err, color=COLOURS["asrn"], marker="o", capsize=3)
        ax.set_xscale("log")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("frozen ASRN's calibration K (rewards)")
    ax.set_ylabel("mean good share, 95% CI")
    ax.set_title("calibration scan", fontsize=10)
    ax.grid(alpha=0.3)
    fig.suptitle(
        f"Rebooted ASRN and its controls: arms N(0, 0.5^2) / N(1, 7^2), {summary['agents']} agents", fontsize=10
    )
    fig.tight_layout()
    png = owner.save_figure(fig, f"{STUDY}/{STUDY}.png", close=False)
    pdf = owner.save_figure(fig, f"{STUDY}/{STUDY}.pdf")
    return [png, pdf]


# -- the report -----------------------------------------------------------------------------------

QUESTION = (
    "In long games, does frozen ASRN fail, and do the follow-up's rebooted variants (periodic refit "
    "plus an epsilon floor, an epsilon reset, an alpha decay) get the learner out of the boring-areas trap? "
    "And what do the reboots add over their controls: frozen ASRN calibrated early, frozen ASRN with the "
    "same floor, the same reboots without noise?"
)


def _fmt(e: dict[str, Any], digits: int) -> str:
    return f"{e['value']:.{digits}f} [{e['low']:.{digits}f}, {e['high']:.{digits}f}]"


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.01 else f"{p:.3f}"


def table(summary: dict[str, Any]) -> list[dict[str, str]]:
    out = []
    for r in summary["rows"]:
        g, w = r["good_share"], r["gain"]
        out.append(
            {
                "condition": r["condition"],
                "K": "" if r["calibration"] is None else str(r["calibration"]),
                "good share [95% CI]": _fmt(g, 3),
                "10-agent means 5%-95%": f"{g['groups_of_10']['low']:.3f} - {g['groups_of_10']['high']:.3f}",
                "gain [95% CI]": _fmt(w, 0),
                "gain, 10-agent 5%-95%": f"{w['groups_of_10']['low']:.0f} - {w['groups_of_10']['high']:.0f}",
            }
        )
    return out


def comparison_table(summary: dict[str, Any]) -> list[dict[str, str]]:
    out = []
    for c in summary.get("comparisons", []):
        out.append(
            {
                "x vs y": f"{c['x']} vs {c['y']}",
                "asks": c["question"],
                "mean x - y [95% CI]": _fmt(c["mean_difference"], 3),
                "P(x > y) [95% CI]": _fmt(c["p_x_beats_y"], 3),
                "agents better / worse / tied": f"{c['better']} / {c['worse']} / {c['ties']}",
                "permutation p": _p(c["p_value"]),
                "Holm p": _p(c["p_holm"]),
                "verdict": c["verdict"],
            }
        )
    return out


def scan_table(summary: dict[str, Any]) -> list[dict[str, str]]:
    rows = {r["condition"]: r for r in summary["rows"]}
    out = []
    for p in summary.get("calibration_scan", []):
        r = rows[p["condition"]]
        out.append(
            {
                "K": str(p["calibration"]),
                "condition": p["condition"],
                "good share [95% CI]": _fmt(r["good_share"], 3),
                "gain [95% CI]": _fmt(r["gain"], 0),
            }
        )
    return out


def report_sections(owner: OutputDir, figures: list[Path]) -> list:
    """The study's sections: the conditions, the paired comparisons with Holm's adjustment, the
    calibration scan."""
    from asrn.reporting import Section

    summary = read_json(owner.path / STUDY / "summary.json", what=f"{STUDY} summary")
    text = QUESTION + f"\n\nT = {summary['pulls']}, {summary['agents']} agents per condition, the same agents in each."
    pngs = [p for p in figures if p.suffix == ".png"]
    sections = [Section(title=STUDY, text=text, figures=pngs, table=table(summary))]
    if summary.get("comparisons"):
        n = len(summary["comparisons"])
        family = (
            f"The family of {n} paired comparisons, each on the agents' good shares: {summary['comparisons_method']}. "
            f"The Holm column is the permutation p-value adjusted by Holm's step-down method across these {n} "
            f"comparisons."
        )
        sections.append(Section(title=f"{STUDY}: paired comparisons", text=family, table=comparison_table(summary)))
    if summary.get("calibration_scan"):
        scan = "Frozen ASRN's good share against its calibration K, from 100 rewards to a tenth of the game."
        sections.append(Section(title=f"{STUDY}: calibration scan", text=scan, table=scan_table(summary)))
    return sections
