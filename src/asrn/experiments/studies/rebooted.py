"""The ``rebooted`` study: the follow-up's remedies for the boring-areas trap in long games (SPEC section 9).

Noulawe Tchamanbe and Melatagia Yonta (2021) report that ASRN with a frozen fit fails in long games
and propose to *reboot* it. Their setting, as SPEC section 9 reads their program: two arms, left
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
follow-up's sample size), ``rebooted.png`` and ``.pdf``.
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
from asrn.stats import bootstrap_ci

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
CONDITIONS = ("pure", "exploration", "exploration-floor", "asrn", "rasrn", "rasrn-eps", "rasrn-eps-alpha")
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


def condition(
    name: str,
    pulls: int,
    period: int | None = None,
    calibration: int | None = None,
    n_bins: int = N_BINS,
    learner: TabularConfig = LEARNER,
) -> Condition:
    """The condition ``name`` for a game of ``pulls`` pulls (SPEC section 9).

    ``period`` (default ``pulls // 5``) and ``calibration`` (default ``period // 10`` for the
    rebooted conditions, ``pulls // 10`` for ``asrn``) and ``n_bins`` may be set for tiny games.
    """
    if name not in CONDITIONS:
        raise ValueError(f"unknown condition {name!r} (known: {', '.join(CONDITIONS)})")
    period = pulls // 5 if period is None else period
    if name == "pure":
        return Condition(name, replace(learner, epsilon=0.0), None)
    if name == "exploration":
        return Condition(name, learner, None)
    if name == "exploration-floor":
        return Condition(name, replace(learner, epsilon_min=FLOOR), None)
    if name == "asrn":
        k = pulls // 10 if calibration is None else calibration
        return Condition(name, learner, ASRNConfig(calibration=k, n_bins=n_bins))
    k = period // 10 if calibration is None else calibration
    scheme = ASRNConfig(calibration=k, n_bins=n_bins, refit="periodic", period=period)
    if name == "rasrn":
        return Condition(name, replace(learner, epsilon_min=FLOOR), scheme)
    if name == "rasrn-eps":
        return Condition(name, replace(learner, reboot_epsilon=True), scheme)
    return Condition(name, replace(learner, reboot_epsilon=True, reboot_alpha=0.5), scheme)


def conditions(pulls: int) -> list[Condition]:
    return [condition(name, pulls) for name in CONDITIONS]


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
) -> dict[str, Any]:
    """Run every condition; write ``rebooted/agents.csv``, ``curves.csv`` and ``summary.json``."""
    names = [f"{STUDY}/{f}" for f in ("agents.csv", "curves.csv", "summary.json")]
    owner.claim(*names)
    rows, curves, agent_rows = [], [], []
    for cond in conditions(pulls):
        start = time.perf_counter()
        run = simulate_condition(cond, agents, pulls, seed)
        good, gain = run.good_share, run.agent_gain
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
        "arms": {"mu": list(ARMS.mu), "sigma": list(ARMS.sigma)},
        "learner": asdict(LEARNER),
        "intervals": "95% percentile bootstrap over agents (10000 resamples); groups_of_10: 5%-95% range of "
        "the means of consecutive groups of 10 agents",
        "rows": rows,
    }
    owner.write_json(f"{STUDY}/summary.json", summary)
    return summary


# -- the figure -----------------------------------------------------------------------------------

COLOURS = {
    "pure": "tab:grey",
    "exploration": "tab:red",
    "exploration-floor": "tab:orange",
    "asrn": "tab:green",
    "rasrn": "tab:blue",
    "rasrn-eps": "tab:purple",
    "rasrn-eps-alpha": "tab:brown",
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


def plot_rebooted(owner: OutputDir) -> list[Path]:
    """Good share over pulls per condition (the reboots marked) and the final means with their
    intervals and 10-agent ranges; from the files only."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = owner.path / STUDY
    summary = read_json(folder / "summary.json", what=f"{STUDY} summary")
    curves = read_curves(folder)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [1.6, 1]})
    ax = axes[0]
    reboots: set[int] = set()
    for row in summary["rows"]:
        c = curves.get(row["condition"])
        if c is not None:
            ax.plot(c["pull"], c["good_share"], color=COLOURS.get(row["condition"]), lw=1.1, label=row["condition"])
        reboots.update(row["reboots"])
    for i, p in enumerate(sorted(reboots)):
        ax.axvline(p, color="black", ls=":", lw=0.8, label="reboot (rasrn*)" if i == 0 else None)
    ax.set_xlabel("pull")
    ax.set_ylabel("fraction of agents with Q_right > Q_left")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
    ax.set_title(f"good share over pulls, T = {summary['pulls']:.0e}", fontsize=10)
    ax = axes[1]
    for i, row in enumerate(summary["rows"]):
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
    ax.set_yticks(range(len(summary["rows"])), [r["condition"] for r in summary["rows"]], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("mean good share, 95% CI (band: 10-agent means, 5%-95%)", fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle(
        f"Rebooted ASRN (SPEC 9): arms N(0, 0.5^2) / N(1, 7^2), {summary['agents']} agents", fontsize=10
    )
    fig.tight_layout()
    png = owner.save_figure(fig, f"{STUDY}/{STUDY}.png", close=False)
    pdf = owner.save_figure(fig, f"{STUDY}/{STUDY}.pdf")
    return [png, pdf]


# -- the report -----------------------------------------------------------------------------------

QUESTION = (
    "In long games, does frozen ASRN fail, and do the follow-up's rebooted variants (periodic refit "
    "plus an epsilon floor, an epsilon reset, an alpha decay) get the learner out of the boring-areas trap?"
)
BASELINES = {"rasrn": "exploration-floor", "rasrn-eps": "exploration", "rasrn-eps-alpha": "exploration"}


def _fmt(e: dict[str, Any], digits: int) -> str:
    return f"{e['value']:.{digits}f} [{e['low']:.{digits}f}, {e['high']:.{digits}f}]"


def table(summary: dict[str, Any]) -> list[dict[str, str]]:
    out = []
    for r in summary["rows"]:
        g, w = r["good_share"], r["gain"]
        out.append(
            {
                "condition": r["condition"],
                "good share [95% CI]": _fmt(g, 3),
                "10-agent means 5%-95%": f"{g['groups_of_10']['low']:.3f} - {g['groups_of_10']['high']:.3f}",
                "gain [95% CI]": _fmt(w, 0),
                "gain, 10-agent 5%-95%": f"{w['groups_of_10']['low']:.0f} - {w['groups_of_10']['high']:.0f}",
            }
        )
    return out


def _compare(a: dict[str, Any], b: dict[str, Any]) -> str:
    return "higher" if a["low"] > b["high"] else "lower" if a["high"] < b["low"] else "not distinguishable"


def verdicts(summary: dict[str, Any]) -> list[str]:
    """Each rebooted variant against frozen ASRN and against its own no-ASRN baseline (good share)."""
    rows = {r["condition"]: r for r in summary["rows"]}
    lines = []
    if "asrn" in rows and "exploration" in rows:
        a, e = rows["asrn"]["good_share"], rows["exploration"]["good_share"]
        lines.append(f"asrn (frozen) {a['value']:.3f} vs exploration {e['value']:.3f}: {_compare(a, e)}.")
    for name, base in BASELINES.items():
        if name in rows and base in rows and "asrn" in rows:
            g = rows[name]["good_share"]
            lines.append(
                f"{name} {g['value']:.3f}: vs asrn (frozen) {_compare(g, rows['asrn']['good_share'])}, "
                f"vs its baseline {base} {_compare(g, rows[base]['good_share'])}."
            )
    return lines


def report_section(owner: OutputDir, figures: list[Path]):
    from asrn.reporting import Section

    summary = read_json(owner.path / STUDY / "summary.json", what=f"{STUDY} summary")
    text = QUESTION + f"\n\nT = {summary['pulls']}, {summary['agents']} agents.\n\n" + "\n\n".join(verdicts(summary))
    pngs = [p for p in figures if p.suffix == ".png"]
    return Section(title=STUDY, text=text, figures=pngs, table=table(summary))
