"""``asrn consultant --engine jax``: many seeds of every variant, resumably, written as the SB3
engine writes them.

The run is a :class:`~asrn.experiments.consultant_jax.chunks.PhasedStudy` in ``DIR/jax``: the
variants that need no measured sigma first (phase 0), ``uniform-matched`` after them (phase 1).
Before anything is created or compiled it checks the seeds, the number of runs, the memory of the
largest batch, the folder's manifest (another study, or chunks of other code, are refused unless
``force``), every chunk's path, and the files it will write: those of another run (an SB3 run's,
another JAX study's) are replaced only with ``force``, a file asrn did not write never. Then it
takes the folder's lock (:func:`asrn._io.locked_dir`), checks again, computes the missing chunks
and writes ``run.json`` (first: it names the study the other files belong to), ``seeds.csv``,
``curves.npz``, ``summary.json`` and the figures. A run killed and resumed writes the same
``seeds.csv``, byte for byte, as one that ran in one go.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, locked_dir, read_json
from asrn.experiments.consultant_jax.chunks import PhasedStudy, Study
from asrn.experiments.consultant_jax.config import (
    JAX_DIR,
    MATCHED,
    MATCHED_FILE,
    OUTPUTS,
    ROW_COLUMNS,
    Condition,
    JaxConsultantConfig,
    check_variants,
)
from asrn.experiments.consultant_jax.engine import Engine

COMMAND = "asrn consultant --engine jax"


def consultant_phases(variants: Sequence[str]) -> list[list[Condition]]:
    """Phase 0: every variant that needs no measured sigma; phase 1: uniform-matched, if asked."""
    first = [Condition(v) for v in variants if v != MATCHED]
    return [first] + ([[Condition(MATCHED)]] if MATCHED in variants else [])


def same_study(
    path: Path,
    experiment: str,
    engine: str | None = None,
    stores: dict[str, Any] | None = None,
    states: dict[str, str] | None = None,
) -> bool:
    """Whether the files in ``path`` are an earlier pass of this study: its ``run.json`` (asrn's)
    names this experiment (and ``engine``) and, for each store it lists, this study's store, resumed
    (``stores``, ``states``: folder -> :class:`~asrn.jax.runner.ChunkStore`, its state; ``None``:
    a report of the chunks there, whatever they are)."""
    rel = "run.json"
    if not (path / rel).is_file() or not OutputDir(path).owned(rel):
        return False
    try:
        run = read_json(path / rel, "run file")
    except ValueError:
        return False
    if not isinstance(run, dict) or run.get("experiment") != experiment:
        return False
    if engine is not None and run.get("engine", "sb3") != engine:
        return False
    if stores is None:
        return True
    listed = run.get("chunks")
    if not isinstance(listed, dict) or not listed:
        return False
    return all(f in stores and stores[f].digest == d and (states or {}).get(f) == "resume" for f, d in listed.items())


def run_consultant_jax(
    out: str | os.PathLike[str] | OutputDir,
    config: JaxConsultantConfig,
    variants: Sequence[str],
    seeds: int = 20,
    seed_start: int = 0,
    force: bool = False,
    progress: bool = True,
    engine: Engine | None = None,
    report_only: bool = False,
) -> dict[str, Any]:
    """Run (or resume) ``seeds`` seeds from ``seed_start`` of every variant on the JAX engine, then
    write the SB3 engine's files and report; returns the summary. ``report_only``: the chunks in
    ``out`` as they are, with the settings their manifest records (``config``, ``variants``,
    ``seeds`` are not used), computing nothing."""
    path = Path(out.path if isinstance(out, OutputDir) else out)
    if report_only:
        return _report_only(path, force)
    from asrn.experiments.consultant_jax.engine import JaxEngine

    variants = check_variants(variants)
    engine = JaxEngine() if engine is None else engine
    study = PhasedStudy(path, JAX_DIR, config, consultant_phases(variants), seeds, seed_start, engine, MATCHED_FILE)
    study.check_memory()
    matched = [MATCHED_FILE] if MATCHED in variants else []
    # Everything that can be checked is, before the folder is created: nothing is made when refused.
    # The report's files are replaced only when run.json names this study (or with force); the
    # matched sigma, derived from the study's own chunks, whenever the study resumes.
    from asrn.jax.runner import check_outputs

    state = study.check(force)
    replace = force or same_study(path, "consultant", "jax", {JAX_DIR: study.store}, {JAX_DIR: state})
    check_outputs(path, OUTPUTS, replace)
    check_outputs(path, matched, force or state == "resume")
    outdir = OutputDir(path, force=replace)
    with locked_dir(outdir.path, command=COMMAND):
        study.prepare(force)
        outdir.claim(*OUTPUTS)
        own = OutputDir(path, force=True)  # the study's own files, checked above
        own.claim(*matched)
        done = study.run(own, progress)
        if not matched and replace and outdir.owned(MATCHED_FILE):
            outdir.remove(MATCHED_FILE)  # a stale sigma of an earlier pass with other variants
        _save_runs(outdir, config, variants, done, study)
        return write_report(outdir)


def _report_only(path: Path, force: bool) -> dict[str, Any]:
    from asrn.jax.runner import check_outputs

    study, done = PhasedStudy.from_disk(path, JAX_DIR, MATCHED_FILE)
    variants = [c.variant for p in study.phases for c in p]
    replace = force or same_study(path, "consultant", "jax")
    check_outputs(path, OUTPUTS, replace)
    outdir = OutputDir(path, force=replace)
    with locked_dir(outdir.path, command=COMMAND + " --report-only"):
        outdir.claim(*OUTPUTS)
        _save_runs(outdir, study.config, variants, done, study)
        return write_report(outdir)


def _save_runs(
    outdir: OutputDir, config: JaxConsultantConfig, variants: list[str], study: Study, phased: PhasedStudy
) -> None:
    order = {v: i for i, v in enumerate(variants)}  # the user's order, as the SB3 engine writes it
    index = sorted(range(len(study.rows)), key=lambda i: (order[study.rows[i]["variant"]], study.rows[i]["seed"]))
    rows = [study.rows[i] for i in index]
    run = {
        "experiment": "consultant",
        "engine": "jax",
        "algo": config.algo,
        "variants": variants,
        "seeds": {"start": phased.seed_start, "count": phased.seeds},
        "config": asdict(config),
        "hyper": phased.describe.get("agent", {}),
        "learner": phased.describe.get("agent_class", "asrn.jax"),
        "env": "discrete",
        "asrn_calibration": phased.describe.get("scheme", {}).get("calibration"),
        "jax": phased.describe,
        "matched_sigma": None if study.matched is None else study.matched["matched_sigma"],
        "unit_seconds": study.seconds,
        "first_chunk_seconds": study.first_chunk_seconds,
        "code_sha256": study.code_sha256,
        "chunks": {JAX_DIR: phased.store.digest},
    }
    outdir.write_json("run.json", run)  # first: it names the study the files below belong to
    columns = [c for c in ROW_COLUMNS if c != "amount"]
    outdir.write_csv("seeds.csv", rows, columns)
    points = config.curve_points
    arrays: dict[str, np.ndarray] = {"steps": (np.arange(points) + 1) * config.steps / points}
    variant_of = np.array([r["variant"] for r in rows])
    for v in variants:
        mine = variant_of == v
        arrays[f"{v}/seeds"] = np.array([r["seed"] for r in rows if r["variant"] == v])
        arrays[f"{v}/boring"] = study.curves["boring"][index][mine]
        arrays[f"{v}/interesting"] = study.curves["interesting"][index][mine]
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    outdir.write_bytes("curves.npz", buf.getvalue())


def write_report(outdir: OutputDir) -> dict[str, Any]:
    """``summary.json`` and the SB3 engine's two figures, from the saved files alone."""
    from asrn.experiments.consultant.plot import plot_curves, plot_seeds
    from asrn.experiments.consultant.report import load_runs, summarise

    run, rows, curves = load_runs(outdir.path)
    summary = summarise(run, rows)
    summary["engine"] = "jax"
    summary["experiment"] += " (JAX engine)"
    summary["jax"] = run.get("jax", {})
    summary["matched_sigma"] = run.get("matched_sigma")
    outdir.write_json("summary.json", summary)
    outdir.save_figure(plot_curves(summary, curves), "consultant.png")
    outdir.save_figure(plot_seeds(summary), "consultant-seeds.png")
    return summary


__all__ = ["consultant_phases", "run_consultant_jax", "same_study", "write_report"]
