"""``asrn consultant --engine jax --dose-response``: the study's runs on the engine's runner, and its files.

Per algorithm the study is a :class:`~asrn.experiments.consultant_jax.chunks.PhasedStudy` in
``DIR/<algo>`` (phase 0: asrn at c = 1, whose noise gives sigma_matched; phase 1: every other
condition). Everything is checked before anything is created or compiled: the algorithms and
amounts, the seeds (``[0, 2**32)``) and the number of runs, the memory of the largest batch, every
``--compare`` folder (read whole), each algorithm's manifest (another study's, or chunks of other
code, refused unless ``force``), every chunk's path, and the files it writes (another run's
replaced only with ``force``, a file asrn did not write never). Then it takes the folder's lock,
checks again, computes what is missing and writes ``run.json`` (first), ``seeds.csv``,
``summary.json``, ``summary.md``, the figure and, with ``compare``, the cross-check; a cross-check
left from an earlier pass with ``compare`` is removed when this one has none.

``report_only``: the chunks in ``DIR`` as their manifests record them, computing nothing; the
committed results of the legacy chunk format (version 1) are read so.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from asrn._io import OutputDir, UsageError, locked_dir
from asrn.experiments.consultant_jax.chunks import PhasedStudy, Study
from asrn.experiments.consultant_jax.config import ALGOS, JaxConsultantConfig
from asrn.experiments.consultant_jax.engine import Engine
from asrn.experiments.consultant_jax.experiment import same_study
from asrn.experiments.dose_response.config import (
    AMOUNTS,
    COLUMNS,
    CROSS_OUTPUTS,
    DEFAULT_CONDITIONS,
    OUTPUTS,
    check_algos,
    check_amounts,
    check_conditions,
    dose_phases,
    dose_rows,
    matched_file,
    phase_amounts,
    phase_conditions,
)
from asrn.experiments.dose_response.crosscheck import cross_check, cross_markdown, read_sb3
from asrn.experiments.dose_response.plot import plot_dose
from asrn.experiments.dose_response.report import read_table, summarise, summary_markdown

COMMAND = "asrn consultant --engine jax --dose-response"


def run_dose_response(
    out: str | os.PathLike[str] | OutputDir,
    algos: Sequence[str] = ALGOS,
    seeds: int = 200,
    seed_start: int = 0,
    chunk: int = 50,
    smoke: bool = False,
    force: bool = False,
    progress: bool = True,
    engine: Engine | None = None,
    amounts: Sequence[float] = AMOUNTS,
    compare: Sequence[str | os.PathLike[str]] = (),
    steps: int = 0,
    report_only: bool = False,
    conditions: Sequence[str] = DEFAULT_CONDITIONS,
    sigma: float | None = None,
    loss: str = "huber",
    mu_boring: float | None = None,
) -> dict[str, Any]:
    """Run (or resume) the study into ``out`` and write its files; returns the summary.

    ``conditions``: the allocations compared at each amount (:data:`~.config.CONDITIONS`; asrn
    among them); ``sigma``: the interesting choice's reward std (``None``: the consultant's 10);
    ``mu_boring``: the boring choice's reward (``None``: the consultant's 0);
    ``loss``: DQN's TD loss (``"huber"`` or ``"mse"``; PPO takes only the default)."""
    path = Path(out.path if isinstance(out, OutputDir) else out)
    if not os.fspath(out.path if isinstance(out, OutputDir) else out).strip():
        raise UsageError("--out: empty path; name the folder to write into")
    algos = check_algos(algos)
    sb3 = [read_sb3(d) for d in compare]
    if report_only:
        return _report_only(path, algos, sb3, force, progress)
    amounts = check_amounts(amounts)
    conditions = check_conditions(conditions)
    if loss != "huber" and "ppo" in algos:
        raise UsageError(f"--loss {loss}: a setting of DQN; run PPO without it (--dose-response dqn)")
    env = {} if sigma is None else {"sigma_interesting": sigma}
    if mu_boring is not None:
        env["mu_boring"] = mu_boring
    try:
        configs = {
            algo: JaxConsultantConfig(algo=algo, smoke=smoke, chunk=chunk, steps=steps, loss=loss, **env)
            for algo in algos
        }
    except ValueError as err:
        raise UsageError(str(err)) from None
    from asrn.experiments.consultant_jax.engine import JaxEngine

    engine = JaxEngine() if engine is None else engine
    studies = {
        algo: PhasedStudy(
            path,
            algo,
            configs[algo],
            dose_phases(amounts, conditions),
            seeds,
            seed_start,
            engine,
            matched_file(algo),
            label=f"dose-response {algo}",
        )  # fmt: skip
        for algo in algos
    }
    for study in studies.values():
        study.check_memory()
    states = {algo: study.check(force) for algo, study in studies.items()}
    stores = {algo: study.store for algo, study in studies.items()}
    replace = force or same_study(path, "dose-response", None, stores, states)
    # each algorithm's matched sigma is its study's own file: replaced whenever the study resumes
    from asrn.jax.runner import check_outputs

    for algo in algos:
        check_outputs(path, [matched_file(algo)], force or states[algo] == "resume")
    outdir = _open(path, bool(sb3), replace)
    with locked_dir(outdir.path, command=COMMAND):
        for study in studies.values():
            study.prepare(force)
        outdir.claim(*_outputs(bool(sb3)))
        own = OutputDir(path, force=True)  # the studies' own files, checked above
        own.claim(*(matched_file(a) for a in algos))
        record = _record(amounts, seeds, seed_start, conditions)
        rows: list[dict[str, Any]] = []
        for algo, study in studies.items():
            done = study.run(own, progress)
            rows += dose_rows(done.rows, algo, amounts, conditions)
            record["algos"][algo] = _algo_record(study, done)
            record["chunks"][algo] = study.store.digest
        return _write(outdir, rows, record, sb3)


def _outputs(compare: bool) -> list[str]:
    return [*OUTPUTS, *(CROSS_OUTPUTS if compare else ())]


def _open(path: Path, compare: bool, replace: bool) -> OutputDir:
    """The output folder, once its files are checked (reading only: nothing is made when refused);
    a cross-check of an earlier pass counts among them, since this pass removes or rewrites it."""
    from asrn.jax.runner import check_outputs

    stale = [] if compare else [n for n in CROSS_OUTPUTS if (path / n).exists() and OutputDir(path).owned(n)]
    check_outputs(path, _outputs(compare) + stale, replace)
    return OutputDir(path, force=replace)


def _record(amounts: list[float], seeds: int, start: int, conditions: Sequence[str]) -> dict[str, Any]:
    return {
        "experiment": "dose-response",
        "engine": "jax",
        "amounts": amounts,
        "conditions": list(conditions),
        "algos": {},
        "seeds": {"start": start, "count": seeds},
        "chunks": {},
    }


def _algo_record(study: PhasedStudy, done: Study) -> dict[str, Any]:
    return {
        "config": asdict(study.config),
        "engine": study.describe,
        "matched_sigma": done.matched,
        "seconds": done.seconds,
        "first_chunk_seconds": done.first_chunk_seconds,
        "code_sha256": done.code_sha256,
    }


def _write(outdir: OutputDir, rows: list[dict[str, Any]], record: dict[str, Any], sb3: list[Any]) -> dict[str, Any]:
    outdir.write_json("run.json", record)  # first: it names the study the files below belong to
    outdir.write_csv("seeds.csv", rows, COLUMNS)
    table = read_table(outdir.path / "seeds.csv")
    summary = summarise(table, record)
    outdir.write_json("summary.json", summary)
    outdir.write_text("summary.md", summary_markdown(summary))
    outdir.save_figure(plot_dose(summary), "dose-response.png")
    if sb3:
        cross = cross_check(table, sb3)
        outdir.write_json("cross-check.json", cross)
        outdir.write_text("cross-check.md", cross_markdown(cross))
        summary["cross_check"] = cross
    else:
        for name in CROSS_OUTPUTS:  # an earlier pass's cross-check does not describe this summary
            if outdir.owned(name):
                outdir.remove(name)
    return summary


def _report_only(path: Path, algos: list[str], sb3: list[Any], force: bool, progress: bool) -> dict[str, Any]:
    found = [(algo, *PhasedStudy.from_disk(path, algo, matched_file(algo))) for algo in algos]
    amounts = [phase_amounts(study.phases) for _, study, _ in found]
    if any(a != amounts[0] for a in amounts):
        raise UsageError("the algorithms' studies in --out have different amounts; report them apart")
    conditions = [phase_conditions(study.phases) for _, study, _ in found]
    if any(c != conditions[0] for c in conditions):
        raise UsageError("the algorithms' studies in --out have different conditions; report them apart")
    seeds = {(study.seeds, study.seed_start) for _, study, _ in found}
    if len(seeds) != 1:
        raise UsageError("the algorithms' studies in --out have different seeds; report them apart")
    ((count, start),) = seeds
    replace = force or same_study(path, "dose-response")
    outdir = _open(path, bool(sb3), replace)
    with locked_dir(outdir.path, command=COMMAND + " --report-only"):
        outdir.claim(*_outputs(bool(sb3)))
        record = _record(amounts[0], count, start, conditions[0])
        rows: list[dict[str, Any]] = []
        for algo, study, done in found:
            rows += dose_rows(done.rows, algo, amounts[0], conditions[0])
            record["algos"][algo] = _algo_record(study, done)
            record["chunks"][algo] = study.store.digest if study.store.version == 2 else None
        return _write(outdir, rows, record, sb3)


__all__ = ["run_dose_response"]
