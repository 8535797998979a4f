"""``asrn reproduce``: every bandit figure of the paper at full scale, with a report.

For each figure asked for, ``DIR/<fig>/`` gets the figure (PNG and PDF), a tidy CSV of the plotted
data (unsmoothed, per pull) and a ``summary.json``; then ``DIR/report.md`` and a self-contained
``DIR/report.html`` put each published outcome (SPEC section 3) beside the measured one with its
95% interval, for every figure folder found in ``DIR``. ``DIR/reproduce.json`` records the command,
its settings and the wall times.

Existing figure folders are refused unless ``--force`` replaces them (the report is always
rewritten, since it is made from the folders).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asrn._io import UsageError

ALL = ("fig1", "fig2", "fig3", "fig4", "fig5", "fig5-asrn")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's bandit figures 1-5 (and fig 5 with ASRN) with a report",
        description=(
            "Run the paper's bandit experiments with the fast simulator and write, per figure, "
            "DIR/<fig>/ (PNG, PDF, CSV, summary.json), then DIR/report.md and DIR/report.html."
        ),
    )
    p.add_argument(
        "figures",
        nargs="*",
        metavar="FIGURE",
        help=(
            f"any of {', '.join(ALL)}, or all (default: all); or consultant alone: the DQN "
            "manipulative-consultant experiment (needs asrn[deep])"
        ),
    )
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.add_argument("--preset", default="reference", help="reference (default: the published images) or paper")
    p.add_argument("--agents", default=None, metavar="N", help="agents of figs 1-3 and per fig-5 cell")
    p.add_argument("--seed", default="0", metavar="S", help="root seed (default 0)")
    p.add_argument("--pulls", default=None, metavar="T", help="pulls per agent in every figure (quick checks)")
    p.add_argument("--grid", default=None, metavar="G", help="a G x G fig-5 grid over the same ranges (quick checks)")
    p.add_argument(
        "--published",
        default=None,
        metavar="REFDIR",
        help="folder holding the published Fig5.png: the report then compares fig 5's border with it",
    )
    p.add_argument("--force", action="store_true", help="replace figure folders already in DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _int_option(name: str, text: str | None, minimum: int) -> int | None:
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"--{name} must be an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise UsageError(f"--{name} must be an integer >= {minimum}, got {value}")
    return value


def _figures(names: list[str]) -> list[str]:
    if not names or "all" in names:
        if len(names) > 1:
            raise UsageError("'all' cannot be combined with figure names")
        return list(ALL)
    unknown = [n for n in names if n not in ALL]
    if unknown:
        raise UsageError(f"unknown figure {unknown[0]!r}; choose from {', '.join(ALL)} or all")
    return [n for n in ALL if n in names]


def _prepare_out(out: Path, figures: list[str], force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {os.fspath(out)!r} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UsageError(f"--out {os.fspath(out)!r} is not writable: {err.strerror or err}") from None
    existing = [f for f in figures if (out / f).exists() and any((out / f).iterdir())]
    if existing and not force:
        raise UsageError(
            f"{os.fspath(out)!r} already holds results for {', '.join(existing)}; use --force to replace them"
        )
    for f in existing:
        shutil.rmtree(out / f)


def _main(args: argparse.Namespace) -> int:
    if args.figures == ["consultant"]:  # the DQN experiment (asrn[deep]) lives in its own module
        from asrn.experiments.consultant import reproduce_consultant

        return reproduce_consultant(Path(args.out), force=args.force, progress=not args.no_progress)
    figures = _figures(args.figures)
    from asrn.experiments import bandit_figures as bf

    if args.preset not in bf.PRESETS:
        raise UsageError(f"unknown preset {args.preset!r}; choose from {', '.join(bf.PRESETS)}")
    agents = _int_option("agents", args.agents, 1)
    seed = _int_option("seed", args.seed, 0)
    pulls = _int_option("pulls", args.pulls, 100)
    grid = _int_option("grid", args.grid, 2)
    preset = bf.PRESETS[args.preset].scaled(agents=agents, pulls=pulls, grid=grid)
    out = Path(args.out)
    published = None
    if args.published is not None:
        published = Path(args.published).resolve() / "Fig5.png"
        if not published.is_file():
            raise UsageError(f"--published {args.published!r} holds no Fig5.png")
    _prepare_out(out, figures, args.force)
    timings = run_figures(preset, figures, out, seed, progress=not args.no_progress)
    import numba

    from asrn.scheme import write_json_atomic

    write_json_atomic(
        out / "reproduce.json",
        {
            "command": _command(args),
            "figures": figures,
            "preset": preset.to_dict(),
            "seed": seed,
            "threads": numba.get_num_threads(),
            "published_fig5": None if published is None else os.fspath(published),
            "wall_time_s": timings,
        },
    )
    md, html = write_reproduce_report(out)
    total = timings["total"]
    print(f"asrn reproduce: {', '.join(figures)} in {total:.1f} s -> {os.fspath(md)}, {os.fspath(html)}")
    return 0


def _command(args: argparse.Namespace) -> str:
    parts = ["asrn reproduce", *args.figures, "--out", os.fspath(args.out), "--preset", args.preset]
    for name in ("agents", "seed", "pulls", "grid", "published"):
        if getattr(args, name) is not None:
            parts += [f"--{name}", str(getattr(args, name))]
    return " ".join(parts + (["--force"] if args.force else []))


def run_figures(preset, figures: list[str], out: Path, seed: int, progress: bool = True) -> dict[str, float]:
    """Run and plot ``figures`` into ``out/<fig>/``; return the wall time of each and the total."""
    from tqdm import tqdm

    from asrn.experiments import bandit_figures as bf

    steps = {
        "fig1": 2 * preset.fig1.agents * preset.fig1.pulls,
        "fig2": 2 * preset.fig2.agents * preset.fig2.pulls,
        "fig4": preset.fig4.candidates * preset.fig4.pulls,
        "fig5": preset.fig5.agent_steps,
        "fig5-asrn": preset.fig5.agent_steps,
    }
    jobs = [f for f in figures if f != "fig3"]
    if "fig3" in figures and "fig2" not in figures:
        jobs.insert(0, "fig3")
    total = sum(steps["fig2" if f == "fig3" else f] for f in jobs)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    for f in figures:
        (out / f).mkdir(parents=True, exist_ok=True)
    with tqdm(
        total=total, unit="step", unit_scale=True, disable=not progress, desc="reproduce", file=sys.stderr
    ) as bar:
        for job in sorted(jobs, key=ALL.index):
            t0 = time.perf_counter()
            bar.set_postfix_str(job)
            if job in ("fig2", "fig3"):
                dirs = {f: out / f for f in ("fig2", "fig3") if f in figures}
                bf.run_fig23(preset, dirs, seed, progress=bar.update)
                for f in dirs:
                    bf.PLOTS[f](out / f)
            elif job == "fig1":
                bf.run_fig1(preset, out / job, seed, progress=bar.update)
                bf.PLOTS[job](out / job)
            elif job == "fig4":
                bf.run_fig4(preset, out / job, seed, progress=bar.update)
                bf.PLOTS[job](out / job)
            else:
                bf.run_fig5(preset, out / job, seed, with_asrn=job == "fig5-asrn", progress=bar.update)
                bf.PLOTS[job](out / job)
            if job in ("fig5", "fig5-asrn") and all(
                (out / f / "summary.json").is_file() for f in ("fig5", "fig5-asrn")
            ):
                bf.plot_fig5_beside(out / "fig5", out / "fig5-asrn")
            timings["fig2+fig3" if job in ("fig2", "fig3") else job] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    return timings


# --------------------------------------------------------------------------------------------
# Report: published outcomes beside measured ones
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """One published outcome (SPEC section 3) and how to read its measured counterpart."""

    quantity: str
    published: str
    """As the paper or its figure states it."""
    accepted: tuple[float, float] | None
    """The range of values the published statement means; ``None`` for a qualitative check."""
    measured: Callable[[dict[str, Any]], dict[str, Any] | None]
    """Estimate (value, low, high) from the figure's summary.json."""


def _get(*keys: str) -> Callable[[dict[str, Any]], dict[str, Any] | None]:
    def read(summary: dict[str, Any]) -> dict[str, Any] | None:
        node: Any = summary
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                return None
            node = node[k]
        return node

    return read


def _wilson_range(k: int, n: int) -> tuple[float, float]:
    """A published count out of a small sample means a range of fractions: its Wilson interval."""
    from asrn.stats import wilson_interval

    e = wilson_interval(k, n)
    return (e.low, e.high)


def _wilson_text(k: int, n: int) -> str:
    lo, hi = _wilson_range(k, n)
    return f"[{lo:.3f}, {hi:.3f}]"


OUTCOMES: dict[str, list[Outcome]] = {
    "fig1": [
        Outcome(
            "fraction of agents at reward 0 at the end, without ASRN",
            "10 of 10 agents (Wilson 95%: " + _wilson_text(10, 10) + ")",
            _wilson_range(10, 10),
            _get("fraction_at_zero_reward_end", "without_asrn"),
        ),
        Outcome(
            "fraction of agents at reward 0 at the end, with ASRN",
            "below 1/2 (most stay near 1)",
            (0.0, 0.5),
            _get("fraction_at_zero_reward_end", "with_asrn"),
        ),
    ],
    "fig2": [
        Outcome(
            "final fraction choosing right, without ASRN",
            "0 of 100 agents (Wilson 95%: " + _wilson_text(0, 100) + ")",
            _wilson_range(0, 100),
            _get("final_fraction_right_ci", "without_asrn"),
        ),
        Outcome(
            "final fraction choosing right, with ASRN",
            "about 0.8 (read as 0.75-0.85)",
            (0.75, 0.85),
            _get("final_fraction_right_ci", "with_asrn"),
        ),
    ],
    "fig3": [
        Outcome(
            "mean loss choosing right, without ASRN (30-60% of pulls)",
            "about 0.8 (read as 0.75-0.85)",
            (0.75, 0.85),
            _get("loss_levels", "without_asrn_mid", "right"),
        ),
        Outcome(
            "mean loss choosing left, without ASRN (last 20%)",
            "decays to 0 (read as below 0.05)",
            (0.0, 0.05),
            _get("loss_levels", "without_asrn_late", "left"),
        ),
        Outcome(
            "mean loss choosing right, with ASRN (last 20%)",
            "about 1.5 (read as 1.4-1.6)",
            (1.4, 1.6),
            _get("loss_levels", "with_asrn_late", "right"),
        ),
        Outcome(
            "mean loss choosing left, with ASRN (last 20%)",
            "about 1.5 (read as 1.4-1.6)",
            (1.4, 1.6),
            _get("loss_levels", "with_asrn_late", "left"),
        ),
    ],
    "fig5": [
        Outcome(
            "fraction choosing right, sigma_right < 4 (all sigma_left)",
            "1 (all 50 succeed; read as >= 0.98)",
            (0.98, 1.0),
            _get("regions", "small_sigma_right", "fraction_right"),
        ),
        Outcome(
            "fraction choosing right, sigma_left < 1 and sigma_right >= 12",
            "0 (all fail; read as <= 0.02)",
            (0.0, 0.02),
            _get("regions", "sigma_left_much_smaller", "fraction_right"),
        ),
    ],
}


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _row(outcome: Outcome, summary: dict[str, Any]) -> dict[str, str]:
    est = outcome.measured(summary)
    if est is None or est.get("value") is None:
        measured, verdict = "n/a (empty group)", "-"
    else:
        measured = f"{_fmt(est['value'])} [{_fmt(est['low'])}, {_fmt(est['high'])}]"
        lo, hi = outcome.accepted if outcome.accepted else (-math.inf, math.inf)
        verdict = "yes" if est["low"] <= hi and est["high"] >= lo else "no"
    return {
        "quantity": outcome.quantity,
        "published": outcome.published,
        "measured [95% CI]": measured,
        "consistent": verdict,
    }


def _fig4_rows(summary: dict[str, Any]) -> list[dict[str, str]]:
    entries, exits = summary["trap_entries"], summary["trap_exits"]
    qualitative = bool(entries) and any(x > entries[0] for x in exits)
    n = summary.get("candidates", 1)
    rows = [
        {
            "quantity": f"pulls where the agent shown (agent {summary.get('agent', 0)}) enters the trap (Q_r < Q_l)",
            "published": "40",
            "measured [95% CI]": ", ".join(map(str, entries)) or "none",
            "consistent": "-",
        },
        {
            "quantity": "pulls where it leaves it (complementary error)",
            "published": "320",
            "measured [95% CI]": ", ".join(map(str, exits)) or "none",
            "consistent": "-",
        },
        {
            "quantity": "enters the trap early, leaves it later",
            "published": "yes",
            "measured [95% CI]": "yes" if qualitative else "no",
            "consistent": "yes" if qualitative else "no",
        },
    ]
    for key, label in (
        ("fraction_entering_trap", "fraction of agents entering the trap"),
        ("fraction_entering_and_leaving", "fraction entering and leaving it"),
    ):
        if key in summary:
            e = summary[key]
            rows.append(
                {
                    "quantity": f"{label} within {summary['pulls']} pulls ({n} agents)",
                    "published": "- (one agent shown)",
                    "measured [95% CI]": f"{_fmt(e['value'])} [{_fmt(e['low'])}, {_fmt(e['high'])}]",
                    "consistent": "-",
                }
            )
    return rows


def _border_picks(summary: dict[str, Any]) -> list[int]:
    n = len(summary["grid"]["sigma_left"])
    return sorted({0, n // 4, n // 2, (3 * n) // 4, n - 1})


def _border_rows(plain: dict[str, Any] | None, noised: dict[str, Any] | None) -> list[dict[str, str]]:
    source = plain or noised
    assert source is not None
    sl = source["grid"]["sigma_left"]
    picks = _border_picks(source)
    rows = []
    for i in picks:
        row = {"sigma_left": f"{sl[i]:g}"}
        beyond = f"> {source['grid']['sigma_right'][-1]:g} (beyond the grid)"
        if plain:
            b = plain["border_sigma_right"][i]
            row["border sigma_right, no ASRN"] = beyond if b is None else _fmt(b, 2)
        if noised:
            b = noised["border_sigma_right"][i]
            row["border sigma_right, ASRN"] = beyond if b is None else _fmt(b, 2)
        rows.append(row)
    return rows


def _published_fig5_rows(fig_dir: Path, summary: dict[str, Any], png: Path) -> list[dict[str, str]]:
    """Fig 5's border beside the published image's, read by colour (50 agents per cell there).

    The interval is that of the difference published - measured under a parametric bootstrap
    (each cell's count redrawn from a binomial at its observed fraction, for both grids).
    """
    import numpy as np

    from asrn.experiments import bandit_figures as bf

    sl = np.asarray(summary["grid"]["sigma_left"])
    sr = np.asarray(summary["grid"]["sigma_right"])
    if (sl.size, sr.size) != (50, 50) or not np.allclose(sr[1] - sr[0], 0.4) or not np.allclose(sl[1] - sl[0], 0.2):
        return []
    pub = np.clip(np.round(bf.read_heatmap(png, 50, 50, vmax=50)), 0, 50) / 50
    ours = bf.read_csv(fig_dir / "fig5.csv")["n_right"].reshape(50, 50) / summary["agents"]
    rng = np.random.default_rng(0)
    rows = []
    for i in _border_picks(summary):
        b_pub, b_ours = bf.fig5_border(sr, pub[i]), bf.fig5_border(sr, ours[i])
        diffs = []
        for _ in range(1000):
            p = rng.binomial(50, pub[i]) / 50
            o = rng.binomial(summary["agents"], ours[i]) / summary["agents"]
            diffs.append(bf.fig5_border(sr, p) - bf.fig5_border(sr, o))
        diffs = np.asarray(diffs)
        diffs = diffs[np.isfinite(diffs)]
        if not (math.isfinite(b_pub) and math.isfinite(b_ours)) or diffs.size < 500:
            continue
        lo, hi = np.quantile(diffs, [0.025, 0.975])
        rows.append(
            {
                "quantity": f"border sigma_right at sigma_left = {sl[i]:g} (published read from {png.name})",
                "published": f"{b_pub:.2f}",
                "measured [95% CI]": f"{b_ours:.2f} (published - measured {b_pub - b_ours:+.2f}, "
                f"95% interval [{lo:+.2f}, {hi:+.2f}])",
                "consistent": "yes" if lo <= 0.0 <= hi else "no",
            }
        )
    return rows


def _params(summary: dict[str, Any]) -> str:
    parts = [f"preset {summary['preset']}", f"{summary['agents']} agent(s) x {summary['pulls']} pulls"]
    if "arms" in summary:
        a = summary["arms"]
        parts.append(
            f"arms mu/sigma {a['mu_left']:g}/{a['sigma_left']:g} (left), {a['mu_right']:g}/{a['sigma_right']:g} (right)"
        )
    lr = summary["learner"]
    parts.append(
        f"alpha {lr['alpha']:g}, gamma {lr['gamma']:g}, epsilon {lr['epsilon']:g} decayed by {lr['epsilon_decay']:g}, "
        f"bootstrap {lr['bootstrap']}, init {lr['init']}"
    )
    if summary.get("asrn"):
        parts.append(
            f"ASRN K = {summary['asrn']['calibration']}, {summary['asrn']['n_bins']} {summary['asrn']['binning']} bins"
        )
    if "box" in summary:
        parts.append(f"box filter {summary['box']}")
    return "; ".join(parts) + "."


_TEXT = {
    "fig1": "Raw reward of each agent (the first ten drawn), smoothed. A published outcome that is a count "
    "out of a small sample (10 agents here, 100 in fig 2) is compared through its own Wilson interval: "
    "consistent means the two 95% intervals overlap. Published: every agent ends at reward 0 "
    "without ASRN; with it most stay near 1. An agent is counted at reward 0 when every reward in its last "
    "smoothing window is 0 (it pulls the deterministic left arm). The published panels label the axes the other "
    "way round (x 'reward', y 'episode'); here x is the pull.",
    "fig2": "Fraction of agents whose greedy choice is right, per pull (smoothed). Wilson 95% intervals.",
    "fig3": "Mean loss |Q_new - Q_old| among agents preferring right and among those preferring left, per pull "
    "(smoothed; a curve stops where its group is empty). Levels are pooled over agent-pulls in a window, with "
    "bootstrap intervals resampling agents.",
    "fig4": "One agent, no exploration. Dotted lines mark the pulls after which its greedy preference flips. The "
    "published run is one draw: its pulls (40, 320) are not expected again, only the pattern. Most agents never "
    "enter the trap within 400 pulls, so many run and the figure shows the first (by index) that enters the "
    "trap and leaves it again; the table says how often that happens.",
    "fig5": "Agents preferring right after the last pull, per (sigma_left, sigma_right) cell, without ASRN. Wilson "
    "intervals pool the agents of a region's cells. The border is the sigma_right where a row's fraction first "
    "falls below 1/2.",
    "fig5-asrn": "The same grid and agents with ASRN on (not in the paper): where ASRN moves the border.",
}


def write_reproduce_report(out: Path) -> tuple[Path, Path]:
    """``out/report.md`` and ``out/report.html`` from every figure folder in ``out``."""
    from asrn.reporting import Section, write_report
    from asrn.scheme import read_json

    summaries = {f: read_json(out / f / "summary.json") for f in ALL if (out / f / "summary.json").is_file()}
    meta = read_json(out / "reproduce.json") if (out / "reproduce.json").is_file() else {}
    sections = []
    if meta:
        wall = meta.get("wall_time_s", {})
        lines = [f"- {k}: {v:.1f} s" for k, v in wall.items()]
        sections.append(
            Section(
                "Run",
                text=f"Command: {meta.get('command') or 'asrn reproduce'} (seed {meta.get('seed')}, "
                f"{meta.get('threads')} thread(s)).\n\n" + "\n".join(lines),
            )
        )
    for f in ALL:
        if f not in summaries:
            continue
        s = summaries[f]
        figs = [out / f / f"{f}.png", out / f / f"{f}.pdf"]
        if f == "fig5-asrn":
            figs.insert(0, out / f / "fig5-beside.png")
        text = _TEXT[f] + "\n\n" + _params(s)
        if f in ("fig5", "fig5-asrn"):
            text += f"\n\nWall time of the grid: {s['wall_time_s']:.1f} s ({s['agent_steps'] / 1e9:.3g}e9 agent-steps)."
        if f == "fig4":
            table = _fig4_rows(s)
        elif f == "fig5-asrn":
            table = _border_rows(summaries.get("fig5"), s)
        else:
            table = [_row(o, s) for o in OUTCOMES[f]]
            if f == "fig5":
                border = _border_rows(s, None)
                # A row whose border lies beyond the grid counts as further right than any inside it.
                values = [math.inf if b is None else b for b in (s["border_sigma_right"][i] for i in _border_picks(s))]
                moving = all(b >= a for a, b in zip(values, values[1:], strict=False)) and math.isfinite(values[0])
                table.append(
                    {
                        "quantity": "border moves right as sigma_left grows: "
                        + ", ".join(f"{r['sigma_left']} -> {r['border sigma_right, no ASRN']}" for r in border),
                        "published": "yes",
                        "measured [95% CI]": "yes" if moving else "no",
                        "consistent": "yes" if moving else "no",
                    }
                )
            png = meta.get("published_fig5")
            if f == "fig5" and png and Path(png).is_file():
                table += _published_fig5_rows(out / f, s, Path(png))
        sections.append(Section(f, text=text, figures=[p for p in figs if p.is_file()], table=table))
    return write_report(out, "Bandit figures of the paper, reproduced", sections)
