"""Many seeds of every variant, resumably: the units run through the sweep runner.

Layout of ``--out DIR``::

    DIR/sweep/                 the sweep of every variant but uniform-matched (units/<unit>.json,
                               results.csv, manifest.json: see asrn.sweep.runner)
    DIR/matched_sigma.json     the uniform-matched sigma, measured from the asrn units of DIR/sweep
    DIR/sweep-matched/         the sweep of uniform-matched, which starts once that sigma is known
    DIR/run.json               the settings (the algorithm's hyper-parameters included), the seeds
    DIR/seeds.csv              one row per (variant, seed): the scalar results
    DIR/curves.npz             the TD-loss curves, per variant an array (seeds, points) per choice
    DIR/summary.json, DIR/consultant.png, DIR/consultant-seeds.png    (see report.py, plot.py)

A unit's result is its row, TD-loss curves included (as ``td_<choice>_<k>`` columns), so the
runner's guarantee holds for all of it: each finished unit is written atomically the moment it
arrives, and an interrupted ``asrn consultant`` run again with the same arguments resumes, losing
no finished seed, and ends with the same files as an uninterrupted one.
"""

from __future__ import annotations

import io
import os
import shutil
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, locked_dir, read_json
from asrn._moved import moved_names
from asrn.experiments.consultant.config import CHOICES, ConsultantConfig, curve_columns
from asrn.experiments.consultant.report import write_report
from asrn.experiments.deep import matched_sigma

SWEEP_DIR = "sweep"
MATCHED_DIR = "sweep-matched"
MATCHED_FILE = "matched_sigma.json"
MATCHED = "uniform-matched"
OUTPUTS = ("run.json", "seeds.csv", "curves.npz", "summary.json", "consultant.png", "consultant-seeds.png")


def run_consultant(
    out: str | os.PathLike[str] | OutputDir,
    config: ConsultantConfig,
    variants: Sequence[str],
    seeds: int = 20,
    seed_start: int = 0,
    force: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) ``seeds`` seeds from ``seed_start`` of every variant, then write the report.

    ``config`` is every run's settings (``matched_sigma`` is measured here). With ``force`` the
    sweeps an earlier call left in ``out`` are discarded and run anew. ``out`` is locked
    (:func:`asrn._io.locked_dir`) while this runs. Returns the summary.
    """
    variants = _check_variants(config, variants)
    _check_size(variants, seeds)
    path = Path(out.path if isinstance(out, OutputDir) else out)
    first = [v for v in variants if v != MATCHED]
    # The files of another run (another engine's, other settings') are replaced only with force.
    replace = force or _same_run(path, _spec(config, _params(config), first, seeds, seed_start))
    outdir = OutputDir(path, force=replace)
    with locked_dir(outdir.path, command="asrn consultant"):  # one command at a time in the folder
        return _run_locked(outdir, config, variants, seeds, seed_start, force, workers, progress)


def _same_run(path: Path, spec: dict[str, Any]) -> bool:
    """Whether ``path`` holds an earlier pass of this run: its first sweep has this spec and its
    ``run.json``, if any, is the SB3 engine's."""
    from asrn.sweep import SweepDirError, read_manifest
    from asrn.sweep.spec import parse_spec

    try:
        manifest = read_manifest(path / SWEEP_DIR)
    except SweepDirError:
        return False
    if manifest.get("spec_digest") != parse_spec(spec).digest():
        return False
    if (path / "run.json").exists():
        try:
            run = read_json(path / "run.json", "consultant run file")
        except ValueError:
            return False
        return isinstance(run, dict) and run.get("engine", "sb3") == "sb3" and run.get("experiment") == "consultant"
    return True


def _run_locked(
    outdir: OutputDir,
    config: ConsultantConfig,
    variants: list[str],
    seeds: int,
    seed_start: int,
    force: bool,
    workers: int,
    progress: bool,
) -> dict[str, Any]:
    # Before any run: a file in the way (one asrn did not write) is refused now, not hours later.
    outdir.claim(*OUTPUTS, *([MATCHED_FILE] if MATCHED in variants else []))
    params = _params(config)
    first = [v for v in variants if v != MATCHED]
    rows = _run_phase(outdir, SWEEP_DIR, _spec(config, params, first, seeds, seed_start), force, workers, progress)
    if MATCHED in variants:
        sigma = _write_matched(outdir, config, rows)
        spec = _spec(config, {**params, "matched_sigma": sigma}, [MATCHED], seeds, seed_start)
        rows += _run_phase(outdir, MATCHED_DIR, spec, force, workers, progress)
    elif force:
        _discard_sweep(outdir.path / MATCHED_DIR)
    _save_runs(outdir, config, variants, rows, seeds, seed_start)
    return write_report(outdir)


def _check_variants(config: ConsultantConfig, variants: Sequence[str]) -> list[str]:
    out = list(dict.fromkeys(variants))
    if not out:
        raise UsageError("name at least one variant")
    for v in out:
        if v == MATCHED:
            config.check_variant("asrn")
            if "asrn" not in out:
                raise UsageError(
                    "variant uniform-matched needs the asrn variant in the same run (its sigma comes from it)"
                )
        else:
            config.check_variant(v)
    return out


def _check_size(variants: list[str], seeds: int) -> None:
    """Refuse more runs than one sweep takes, in the consultant's own terms (it has no --max-units)."""
    from asrn.sweep.spec import MAX_UNITS

    per_sweep = max(sum(v != MATCHED for v in variants), 1)
    if per_sweep * seeds > MAX_UNITS:
        raise UsageError(
            f"--seeds {seeds} x {per_sweep} variants = {per_sweep * seeds} runs, more than the {MAX_UNITS} "
            "one call takes; run the seeds in parts (--seeds with --seed-start) into separate --out folders"
        )


def _params(config: ConsultantConfig) -> dict[str, Any]:
    """The spec's ``params``: the fields that differ from the defaults (``matched_sigma`` excluded)."""
    defaults = asdict(ConsultantConfig(algo=config.algo, smoke=config.smoke))
    values = asdict(config)
    return {k: v for k, v in values.items() if k != "matched_sigma" and (k in ("algo", "smoke") or v != defaults[k])}


def _spec(config: ConsultantConfig, params: dict[str, Any], variants: list[str], n: int, start: int) -> dict[str, Any]:
    return {
        "experiment": "consultant",
        "name": f"consultant-{config.algo}" + ("-smoke" if config.smoke else ""),
        "seeds": {"start": start, "count": n},
        "params": params,
        "grid": {"variant": variants},
    }


def _run_phase(
    outdir: OutputDir, folder: str, spec: dict[str, Any], force: bool, workers: int, progress: bool
) -> list[dict[str, Any]]:
    from asrn.sweep import SweepDirError, read_results, run_sweep

    path = outdir.path / folder
    if force:
        _discard_sweep(path)
    outdir.own_tree(folder)
    resume = (path / "manifest.json").is_file()
    try:
        summary = run_sweep(spec, path, workers=workers, resume=resume, progress=progress)
    except SweepDirError as err:
        raise UsageError(f"{err}; pass --force to discard it and start over") from None
    if not summary.ok:
        table = os.fspath(path / "results.csv")
        raise RuntimeError(f"{summary.failed} run(s) failed; see {table} (run the command again to retry them)")
    rows, _ = read_results(path)
    return rows


def _discard_sweep(path: Path) -> None:
    """Remove a sweep folder an earlier call wrote (refused for a folder that holds no asrn sweep)."""
    from asrn.sweep import SweepDirError, read_manifest

    if not path.exists():
        return
    try:
        read_manifest(path)
    except SweepDirError as err:
        raise UsageError(f"{err}; asrn will not delete it") from None
    shutil.rmtree(path)


def _write_matched(outdir: OutputDir, config: ConsultantConfig, rows: list[dict[str, Any]]) -> float:
    asrn_rows = [r for r in rows if r["variant"] == "asrn"]
    sigma = matched_sigma(asrn_rows)
    record = {
        "matched_sigma": sigma,
        "definition": "root mean square of N_b over every reward ASRN noised, pooled over the asrn runs: "
        "sqrt(sum of asrn_noise_var_sum / sum of asrn_noised)",
        "source": {
            "sweep": SWEEP_DIR,
            "variant": "asrn",
            "algo": config.algo,
            "steps": config.steps,
            "seeds": [r["seed"] for r in asrn_rows],
            "noised_rewards": int(sum(r["asrn_noised"] for r in asrn_rows)),
            "noise_var_sum": float(sum(r["asrn_noise_var_sum"] for r in asrn_rows)),
        },
    }
    outdir.write_json(MATCHED_FILE, record, allow_nan=False)
    return sigma


def _save_runs(
    outdir: OutputDir, config: ConsultantConfig, variants: list[str], rows: list[dict[str, Any]], n: int, start: int
) -> None:
    """``run.json``, ``seeds.csv`` and ``curves.npz`` from the units' rows."""
    curve_cols = curve_columns(config.curve_points)
    order = {v: i for i, v in enumerate(variants)}
    rows = sorted(rows, key=lambda r: (order[r["variant"]], r["seed"]))
    scalars = [k for k in rows[0] if k not in curve_cols and k not in ("unit", "cell", "status", "error")]
    outdir.write_csv("seeds.csv", [{k: r.get(k) for k in scalars} for r in rows], scalars)
    arrays: dict[str, np.ndarray] = {"steps": (np.arange(config.curve_points) + 1) * config.steps / config.curve_points}
    points = config.curve_points
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        arrays[f"{v}/seeds"] = np.array([r["seed"] for r in mine])
        for c, choice in enumerate(CHOICES):
            cols = curve_cols[c * points : (c + 1) * points]
            arrays[f"{v}/{choice}"] = np.array([[_float(r[k]) for k in cols] for r in mine])
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    outdir.write_bytes("curves.npz", buf.getvalue())
    run = {
        "experiment": "consultant",
        "algo": config.algo,
        "variants": variants,
        "seeds": {"start": start, "count": n},
        "config": asdict(config),
        "hyper": config.hyper(),
        "learner": config.algorithm.learner,
        "env": config.algorithm.env,
        "asrn_calibration": config.asrn_calibration,
        "unit_seconds": _unit_seconds(outdir.path),
    }
    outdir.write_json("run.json", run)


def _float(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _unit_seconds(path: Path) -> float:
    """Sum of the run times the sweep runner recorded for the units (across every resumed pass)."""
    total = 0.0
    for folder in (SWEEP_DIR, MATCHED_DIR):
        for unit in sorted((path / folder / "units").glob("*.json")):
            try:
                total += float(read_json(unit, "unit").get("seconds", 0.0))
            except (ValueError, AttributeError, TypeError):
                continue
    return total


_MOVED = {"load_runs": "asrn.experiments.consultant.report"}
"""Names that lived here, still importable (with a DeprecationWarning, once)."""


_warned: set[str] = set()
__getattr__ = moved_names(__name__, _MOVED)


__all__ = ["MATCHED_FILE", "run_consultant"]
