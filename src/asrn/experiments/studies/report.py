"""``report.md`` and ``report.html`` over the studies run: each study's figure, its table, and
for each setting which strategies differ from ASRN off beyond their 95% Wilson intervals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from asrn._io import OutputDir, read_json
from asrn.reporting import Section, write_report
from asrn.stats import Estimate

QUESTIONS = {
    "many-boring": "With several boring arms, does ASRN still keep agents on the interesting arm? "
    "(reported to fall short with several boring areas)",
    "long-games": "In long games, does ASRN with a frozen fit fail, as reported, and does a periodic refit help?",
    "changing": "When the game changes after calibration (a limit the paper names), which refit strategy "
    "keeps agents on the currently best arm?",
}
SETTING = {"many-boring": "boring_arms", "long-games": "pulls", "changing": "scenario"}


def _estimate(row: dict[str, Any]) -> Estimate:
    f = row["fraction_best"]
    return Estimate(f["value"], f["low"], f["high"], "wilson")


def _cell(row: dict[str, Any]) -> str:
    f = row["fraction_best"]
    return f"{f['value']:.3f} [{f['low']:.3f}, {f['high']:.3f}]"


def table(summary: dict[str, Any]) -> list[dict[str, str]]:
    rows = []
    for r in summary["rows"]:
        settings = {k: str(r[k]) for k in ("boring_arms", "pulls", "calibration", "scenario") if k in r}
        rows.append({**settings, "strategy": r["strategy"], "fraction on best arm [95% CI]": _cell(r)})
        rows[-1]["mean regret per pull"] = f"{r['regret']:.4f}"
    return rows


def verdicts(summary: dict[str, Any], study: str) -> list[str]:
    """One line per setting: each strategy against ASRN off, higher/lower/overlapping intervals."""
    key = SETTING[study]
    lines = []
    for value in dict.fromkeys(r[key] for r in summary["rows"]):
        rows = [r for r in summary["rows"] if r[key] == value]
        base = next((r for r in rows if not r["asrn"]), None)
        if base is None:
            continue
        b = _estimate(base)
        parts = []
        for r in rows:
            if r is base:
                continue
            e = _estimate(r)
            word = "higher" if e.low > b.high else "lower" if e.high < b.low else "not distinguishable"
            parts.append(f"{r['strategy']} {e.value:.3f} ({word})")
        lines.append(f"{key} = {value}: no ASRN {b.value:.3f}; " + "; ".join(parts) + ".")
    return lines


SMOKE_NOTE = (
    "**This is a smoke run** (`--smoke`: 50 agents, a tenth of the pulls). It checks that every study's code "
    "runs; its fractions, from a few agents and short games, say nothing about the questions below. Run "
    "`asrn study all` for that."
)
"""The first section of a report of ``asrn study --smoke``."""


def write_studies_report(owner: OutputDir, studies: list[str], figures: dict[str, list[Path]]) -> tuple[Path, Path]:
    sections = []
    smoke = False
    for study in studies:
        if study == "rebooted":
            from asrn.experiments.studies.rebooted import report_sections

            sections.extend(report_sections(owner, figures.get(study, [])))
            rebooted = read_json(owner.path / study / "summary.json", what=f"{study} summary")
            smoke = smoke or bool(rebooted.get("smoke"))
            continue
        summary = read_json(owner.path / study / "summary.json", what=f"{study} summary")
        text = QUESTIONS[study] + "\n\n" + "\n\n".join(verdicts(summary, study))
        pngs = [p for p in figures.get(study, []) if p.suffix == ".png"]
        sections.append(Section(title=study, text=text, figures=pngs, table=table(summary)))
        smoke = smoke or bool(summary.get("smoke"))
    if smoke:
        sections.insert(0, Section(title="Smoke run", text=SMOKE_NOTE))
    owner.claim("report.md", "report.html")
    try:
        return write_report(owner.path, "Beyond the paper's limits: studies", sections)
    finally:
        owner.record(*(name for name in ("report.md", "report.html") if (owner.path / name).is_file()))
