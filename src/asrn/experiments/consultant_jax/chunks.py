"""A study of consultant runs in phases, on the JAX engine's resumable runner (:mod:`asrn.jax.runner`).

A study is every condition of every phase on every seed; phase 1's ``uniform-matched`` conditions
take their sigma from phase 0's runs of ``matched_from`` (ASRN at amount 1): the RMS of the noise
ASRN added, pooled over those runs, summed exactly (:func:`math.fsum`) in seed order, so
that it does not depend on how the seeds were chunked. Each phase's seeds are laid out in chunks
of ``config.chunk`` consecutive seeds (the last one short, never padded), a chunk being every
condition of its phase on its seeds, trained by one compiled program call.

:class:`PhasedStudy` checks everything it can before anything is created or compiled (the seeds,
the number of runs, the memory of its largest batch, the folder's manifest, every chunk's path),
then prepares its store, runs the chunks that are missing and returns the rows (:class:`Study`).
:meth:`PhasedStudy.from_disk` reports the chunks already in a folder, computing nothing.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, read_json
from asrn.experiments.consultant_jax.config import (
    ALLOCATIONS,
    MATCHED,
    PROBES,
    SEED_LIMIT,
    Condition,
    JaxConsultantConfig,
    asrn_fields,
    check_seeds,
)
from asrn.experiments.consultant_jax.engine import Engine, run_chunk


@dataclass
class Study:
    """What a study produced: the rows (condition order, then seed), their TD curves, the matched
    sigma's record (or None), the seconds the chunks took (every pass), the seconds of the chunks
    that were the first of their shape in their pass (jax compiles there; None when not recorded)."""

    rows: list[dict[str, Any]]
    curves: dict[str, np.ndarray]
    matched: dict[str, Any] | None
    seconds: float
    first_chunk_seconds: float | None
    code_sha256: list[str] = field(default_factory=list)
    """The digests of the code of the chunks: one (the study's), or a legacy study's several."""


FLOAT32_FIELDS = ("mu_boring", "mu_interesting", "sigma_interesting", "uniform_sigma")
"""The settings that become float32 numbers of the runs (the bandit's rewards, the uniform noise)."""
_F32 = np.finfo(np.float32)


def float32_problem(name: str, value: float) -> str | None:
    """Why float32 cannot hold ``value`` (a finite magnitude above its largest or, 0 aside, below its
    smallest normal number: infinite, or a subnormal that loses its digits), or None if it can."""
    x = abs(float(value))
    if x == 0.0 or float(_F32.tiny) <= x <= float(_F32.max):
        return None
    return (
        f"{name} = {float(value):.6g} does not fit float32 (magnitudes {float(_F32.tiny):.3g} to "
        f"{float(_F32.max):.3g}, or 0): the JAX engine computes its runs in float32"
    )


def check_float32(config: JaxConsultantConfig) -> None:
    """Refuse (:class:`UsageError`, by name) a setting of :data:`FLOAT32_FIELDS` float32 cannot hold:
    a run would draw infinite rewards (or none at the value asked for) and report what they gave."""
    for name in FLOAT32_FIELDS:
        problem = float32_problem(name, getattr(config, name))
        if problem:
            raise UsageError(problem)


NOISE_NUMBERS = ("asrn_scale", "uniform_sigma", "always_sigma")
"""A condition's noise numbers that scale with its amount (:meth:`~.config.Condition.noise`)."""


def check_noise(config: JaxConsultantConfig, condition: Condition, matched: Any = None) -> None:
    """Refuse (:class:`UsageError`, by name) a condition whose noise numbers float32 cannot hold (an
    amount of 1e39 ran with infinite noise). ``matched``: uniform-matched's sigma or record, once
    measured; before it, a condition that needs it has its amount checked alone."""
    try:
        numbers: tuple[float, ...] = condition.noise(config, matched)[: len(NOISE_NUMBERS)]
        names: tuple[str, ...] = NOISE_NUMBERS
    except ValueError:  # its sigma (or scale) is measured from the runs of an earlier phase
        numbers, names = (condition.amount,), ("amount",)
    for name, value in zip(names, numbers, strict=True):
        problem = float32_problem(name, value)
        if problem:
            raise UsageError(f"{condition.label}: {problem}")


def parse_label(label: str) -> Condition:
    """The :class:`Condition` of a label (``asrn``, ``uniform-matched@0.25``)."""
    variant, _, amount = str(label).partition("@")
    return Condition(variant, float(amount) if amount else 1.0)


LEGACY_FIELDS = {
    "noise_inverted": 0.0,
    "noise_marked_only": 0.0,
    "learned_boring": math.nan,
    "learned_interesting": math.nan,
    "noise_rms_boring": math.nan,
    "noise_rms_interesting": math.nan,
}
"""Fields that chunks made before the allocation controls lack: no control, no per-choice log."""


def normalise_row(row: dict[str, Any]) -> dict[str, Any]:
    """A row with its ASRN fields as the SB3 engine writes them (:func:`~.config.asrn_fields`):
    rows of the legacy chunk format wrote a ``none`` run's scheme counters; fields of the controls
    that older chunks lack take :data:`LEGACY_FIELDS`."""
    row = {**LEGACY_FIELDS, **row}
    numbers = (float(row["noise_asrn_scale"]), float(row["noise_uniform_sigma"]), float(row["noise_always_sigma"]))
    fixed = asrn_fields(numbers, row["asrn_calibrated"], int(row["asrn_noised"]), float(row["asrn_noise_var_sum"]))
    if numbers[0] or numbers[1]:
        fixed["asrn_noise_rms"] = float(row["asrn_noise_rms"])  # as computed when the chunk was made
    return {**row, **fixed}


def _pooled(rows: list[dict[str, Any]], source: Condition) -> tuple[list[dict[str, Any]], int, float]:
    mine = sorted(
        (r for r in rows if r["variant"] == source.variant and float(r["amount"]) == source.amount),
        key=lambda r: int(r["seed"]),
    )
    return mine, sum(int(r["asrn_noised"]) for r in mine), math.fsum(float(r["asrn_noise_var_sum"]) for r in mine)


def matched_record(
    rows: list[dict[str, Any]], source: Condition, folder: str, config: JaxConsultantConfig
) -> dict[str, Any]:
    """uniform-matched's sigma from the ``source`` runs among ``rows``, with its source."""
    mine, noised, var_sum = _pooled(rows, source)
    if noised == 0:
        raise ValueError("no noised rewards in the asrn runs: cannot match their noise")
    return {
        "matched_sigma": math.sqrt(var_sum / noised),
        "definition": "root mean square of N_b over every reward ASRN noised, pooled over the asrn runs: "
        "sqrt(sum of asrn_noise_var_sum / sum of asrn_noised), summed exactly in seed order",
        "source": {
            "engine": "jax",
            "chunks": f"{folder}/chunks/p0-*.json",
            "variant": source.variant,
            "amount": source.amount,
            "algo": config.algo,
            "steps": config.steps,
            "seeds": [int(r["seed"]) for r in mine],
            "noised_rewards": noised,
            "noise_var_sum": var_sum,
        },
    }


def _learned(rows: list[dict[str, Any]]) -> int:
    """The learned transitions of ``rows`` (both choices; 0 where an engine does not log them)."""
    total = 0
    for r in rows:
        for choice in ("boring", "interesting"):
            k = r.get(f"learned_{choice}")
            if k in (None, "", "nan") or (isinstance(k, float) and math.isnan(k)):
                return 0
            total += int(float(k))
    return total


def with_factors(record: dict[str, Any], rows: list[dict[str, Any]], controls: Sequence[str]) -> dict[str, Any]:
    """The matched-sigma record with each allocation control's scale factor: the one that gives the
    control, at amount 1, the noise variance asrn added per learned transition, pooled over the same
    seeds (``sqrt((asrn var sum / asrn learned) / (probe var sum / probe learned))``). For ``inverted``
    this is asrn's RMS per noised reward; ``oracle-boring`` noises only the boring choice's rewards,
    so it gets more noise on each of them, as much in all as asrn spreads over both."""
    asrn_rows = [r for r in rows if r["variant"] == record["source"]["variant"]]
    asrn_rows = [r for r in asrn_rows if float(r["amount"]) == float(record["source"]["amount"])]
    asrn_var = math.fsum(float(r["asrn_noise_var_sum"]) for r in asrn_rows)
    asrn_learned = _learned(asrn_rows)
    factors, probes = {}, {}
    for control in controls:
        probe = Condition(PROBES[control])
        mine, noised, var_sum = _pooled(rows, probe)
        if noised == 0 or var_sum <= 0:
            raise ValueError(f"no noise in the {probe.variant} runs: cannot scale {control} to asrn's noise")
        learned = _learned(mine)
        if learned and asrn_learned:
            factor = math.sqrt((asrn_var / asrn_learned) / (var_sum / learned))
        else:  # an engine that does not log its learned transitions: per noised reward
            factor = record["matched_sigma"] / math.sqrt(var_sum / noised)
        factors[control] = factor
        probes[control] = {
            "variant": probe.variant,
            "seeds": len(mine),
            "noised_rewards": noised,
            "noise_var_sum": var_sum,
            "learned_transitions": learned,
            "noise_rms": math.sqrt(var_sum / noised),
        }
    return {
        **record,
        "factors": factors,
        "factors_definition": "per control: the scale that gives it, at amount 1, asrn's noise variance per "
        "learned transition, pooled over the same seeds: sqrt((asrn's var sum / its learned transitions) / "
        "(the probe's var sum / its learned transitions)) (inverted-probe: ASRN's N_b in reverse bin order; "
        "oracle-boring-probe: matched_sigma on the boring choice's rewards only)",
        "asrn_learned_transitions": asrn_learned,
        "probes": probes,
    }


def config_from_spec(data: Any) -> JaxConsultantConfig:
    """The config a manifest recorded (fields this version lacks are refused, by name)."""
    if not isinstance(data, dict):
        raise UsageError("the manifest records no config")
    known = {f.name for f in fields(JaxConsultantConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise UsageError(f"the manifest's config has fields this asrn does not know: {', '.join(unknown)}")
    try:
        return JaxConsultantConfig(**data)
    except (TypeError, ValueError) as err:
        raise UsageError(f"the manifest's config is refused: {err}") from None


class PhasedStudy:
    """Every condition of ``phases`` on ``seeds`` seeds from ``seed_start``, stored in ``out/folder``;
    ``matched_file`` (relative to ``out``) records uniform-matched's sigma."""

    def __init__(
        self,
        out: str | os.PathLike[str],
        folder: str,
        config: JaxConsultantConfig,
        phases: Sequence[Sequence[Condition]],
        seeds: int,
        seed_start: int,
        engine: Engine,
        matched_file: str,
        matched_from: Condition | None = None,
        label: str = "",
        describe: dict[str, Any] | None = None,
        code: Any = None,
    ):
        from asrn.jax.runner import ChunkStore, check_runs, layout

        self.out, self.folder, self.config, self.engine = Path(out), folder, config, engine
        check_float32(config)
        self.matched_from = matched_from = Condition("asrn", 1.0) if matched_from is None else matched_from
        self.seeds, self.seed_start = check_seeds(seeds, seed_start)
        self.phases = [list(p) for p in phases if p]
        for i, phase in enumerate(self.phases):
            sigma_users = [c for c in phase if c.variant in (MATCHED, *ALLOCATIONS, PROBES["oracle-boring"])]
            if sigma_users and (i == 0 or matched_from not in self.phases[0]):
                raise UsageError(
                    f"{sigma_users[0].variant} needs the {matched_from.label} runs in the first phase (its sigma)"
                )
            earlier = {c.variant for p in self.phases[:i] for c in p}
            for c in phase:
                if c.variant in ALLOCATIONS and PROBES[c.variant] not in earlier:
                    raise UsageError(f"{c.variant} needs its {PROBES[c.variant]} runs in an earlier phase (its scale)")
        for c in (c for p in self.phases for c in p):
            check_noise(config, c)
        check_runs(self.seeds, sum(len(p) for p in self.phases))  # before any seed is laid out
        self.matched_file = matched_file
        self.label = label or f"jax {config.algo}"
        self.describe = engine.describe(config) if describe is None else describe
        self.spec = {
            "config": asdict(config),
            "engine": self.describe,
            "phases": [[c.label for c in p] for p in self.phases],
            "seeds": {"start": self.seed_start, "count": self.seeds},
        }
        code = engine_code(engine, config) if code is None else code
        self.store = ChunkStore(self.out, folder, self.spec, code)
        width = min(config.chunk, self.seeds)
        self.chunks = [
            layout(self.seeds, self.seed_start, width, [c.label for c in p], prefix=f"p{i}-", limit=SEED_LIMIT)
            for i, p in enumerate(self.phases)
        ]

    @property
    def names(self) -> list[str]:
        return [c.name for chunks in self.chunks for c in chunks]

    @property
    def total(self) -> int:
        return len(self.names)

    def check_memory(self) -> None:
        """Refuse a batch larger than memory holds, naming the largest ``--chunk`` that fits."""
        from asrn.jax.runner import check_batch

        estimate = batch_bytes(self.engine, self.config)
        if estimate is None:
            return
        for phase, chunks in zip(self.phases, self.chunks, strict=True):
            batch = len(phase) * len(chunks[0].seeds)
            what = f"--chunk {len(chunks[0].seeds)} x {len(phase)} condition(s) of the JAX {self.config.algo.upper()}"
            check_batch(estimate, batch, what, per=len(phase))

    def check(self, force: bool) -> str:
        """What preparing will do (``new``, ``resume``, ``restart``), refusing what it must; reads only."""
        state = self.store.check(force)
        if state != "restart":
            self.store.check_free(self.names)
        return state

    def prepare(self, force: bool) -> str:
        """Create, resume or restart the store; every chunk path checked again (under the lock)."""
        state = self.store.prepare(force)
        self.store.check_free(self.names)
        return state

    def run(self, outdir: OutputDir, progress: bool = True) -> Study:
        """Compute the chunks that are missing (the store prepared) and return the study."""
        from asrn.jax.runner import notice, progress_bar
        from asrn.jax.runner import run as run_chunks

        programs: dict[int, Any] = {}
        sigma: dict[str, Any] | None = None
        matched: dict[str, Any] | None = None
        rows: list[dict[str, Any]] = []
        done_all = []
        bar = progress_bar(self.total, progress, self.label)
        try:
            for p, (phase, chunks) in enumerate(zip(self.phases, self.chunks, strict=True)):
                controls = sorted({c.variant for c in phase if c.variant in ALLOCATIONS})
                if p > 0 and (controls or any(c.variant in (MATCHED, PROBES["oracle-boring"]) for c in phase)):
                    matched = matched_record(rows, self.matched_from, self.folder, self.config)
                    if controls:
                        matched = with_factors(matched, rows, controls)
                    outdir.write_json(self.matched_file, matched, allow_nan=False)
                    sigma = matched
                for c in phase:  # the measured sigma times an amount: before any run of the phase
                    check_noise(self.config, c, sigma)

                def compute(chunk: Any, phase: list[Condition] = phase, sigma: dict[str, Any] | None = sigma):
                    batch = len(phase) * len(chunk.seeds)
                    first = batch not in programs
                    if first:
                        notice(
                            f"compiling the JAX {self.config.algo.upper()} for {batch} runs at once ({len(phase)} "
                            f"condition(s) x {len(chunk.seeds)} seeds): once per shape, then it is reused"
                        )
                        programs[batch] = self.engine.program(self.config, batch)
                    out_rows, curves = run_chunk(programs[batch], self.config, phase, chunk.seed_array(), sigma)
                    return out_rows, {"curves": curves}, {"compiled": first}

                done = run_chunks(self.store, chunks, compute, bar=bar)
                for d in done:
                    rows.extend(normalise_row(r) for r in d.rows)
                done_all += done
        finally:
            bar.close()
        return self._study(rows, done_all, matched)

    def _study(self, rows: list[dict[str, Any]], done: list[Any], matched: dict[str, Any] | None) -> Study:
        order = {c: i for i, c in enumerate(c.label for p in self.phases for c in p)}
        curves = [np.asarray(d.arrays["curves"], dtype=np.float64) for d in done]
        stack = np.concatenate(curves, axis=0) if curves else np.zeros((0, 2, self.config.curve_points))
        if len(stack) != len(rows):
            raise ValueError(f"{self.store.path}: the chunks hold {len(rows)} rows and {len(stack)} curves")
        index = sorted(
            range(len(rows)),
            key=lambda i: (order[Condition(rows[i]["variant"], rows[i]["amount"]).label], rows[i]["seed"]),
        )
        stack = stack[index]
        seconds = math.fsum(float(d.meta.get("seconds") or 0.0) for d in done)
        flags = [d.meta.get("compiled") for d in done]
        first = (
            None
            if any(f is None for f in flags)
            else math.fsum(float(d.meta["seconds"]) for d in done if d.meta.get("compiled"))
        )
        codes = sorted({c for c in (d.meta.get("code_sha256") or self.store.code_sha256 for d in done) if c})
        return Study([rows[i] for i in index], {"boring": stack[:, 0], "interesting": stack[:, 1]}, matched, seconds,
                     first, codes)  # fmt: skip

    # -- a report of the chunks on disk ----------------------------------------------------

    @classmethod
    def from_disk(
        cls, out: str | os.PathLike[str], folder: str, matched_file: str, label: str = ""
    ) -> tuple[PhasedStudy, Study]:
        """The study in ``out/folder`` as its manifest records it, and its rows from its chunks,
        computing nothing; refused when a chunk is missing or damaged. The matched sigma is the one
        recorded in ``matched_file`` (the one its uniform-matched runs used)."""
        from asrn.jax.runner import ChunkStore, Done

        store = ChunkStore.open(out, folder)
        spec = store.spec
        config = config_from_spec(spec.get("config"))
        try:
            phases = [[parse_label(c) for c in p] for p in spec["phases"]]
            seeds, start = int(spec["seeds"]["count"]), int(spec["seeds"]["start"])
        except (KeyError, TypeError, ValueError) as err:
            raise UsageError(f"{os.fspath(store.path)!r}: its manifest is not a consultant study's ({err})") from None
        study = cls(out, folder, config, phases, seeds, start, _RecordedEngine(spec.get("engine", {})), matched_file,
                    label=label, describe=spec.get("engine", {}), code="0" * 64)  # fmt: skip
        study.store = store
        done, rows = [], []
        for chunks in study.chunks:
            for chunk in chunks:
                got = store.read(chunk.name, chunk.expect())
                if got is None:
                    raise UsageError(
                        f"{os.fspath(store.path / 'chunks' / chunk.name)}.json is missing or damaged; run the "
                        "command without --report-only to compute it"
                    )
                rows.extend(normalise_row(r) for r in got["rows"])
                done.append(Done(chunk, got["rows"], got["arrays"], got["meta"], False))
        matched = None
        if any(c.variant == MATCHED for p in phases for c in p):
            path = Path(out) / matched_file
            if not OutputDir(out).owned(matched_file):
                raise UsageError(f"{os.fspath(path)!r} is missing, or was not written by asrn: the sigma is unknown")
            matched = read_json(path, "matched sigma")
        return study, study._study(rows, done, matched)


def batch_bytes(engine: Any, config: JaxConsultantConfig) -> Callable[[int], float] | None:
    """The memory (bytes) a program of ``n`` runs of ``engine`` needs, as a function of ``n``: the
    engine's ``estimate_bytes`` (:meth:`~.engine.JaxEngine.estimate_bytes` counts the scheme's
    calibration buffer, ``K`` updates and rewards per run and their sort, ``K`` being a tenth of a
    run's learned transitions: at a long ``--steps`` the largest array of all). ``None`` for an
    engine that gives no estimate."""
    estimate = getattr(engine, "estimate_bytes", None)
    if estimate is None:
        return None
    return lambda n: float(estimate(config, n))


def engine_code(engine: Any, config: JaxConsultantConfig) -> dict[str, str]:
    """The code digests of an engine's chunks: its ``code_files(config)``, or for an engine that has
    none, the source of the module that defines it."""
    import hashlib

    from asrn.jax.runner import code_files

    if hasattr(engine, "code_files"):
        return engine.code_files(config)
    module = type(engine).__module__
    try:
        return code_files([module])
    except ValueError:
        return {module: hashlib.sha256(type(engine).__qualname__.encode()).hexdigest()}


def run_chunks(
    outdir: OutputDir,
    folder: str,
    config: JaxConsultantConfig,
    phases: Sequence[Sequence[Condition]],
    seeds: int,
    seed_start: int,
    force: bool,
    progress: bool,
    engine: Engine,
    matched_file: str,
    matched_from: Condition | None = None,
    describe: dict[str, Any] | None = None,
    label: str = "",
) -> Study:
    """Run (or resume) every condition of every phase for seeds ``seed_start ..`` into
    ``outdir/folder`` (a :class:`PhasedStudy` checked, prepared and run; the caller holds the
    folder's lock). Phase 1's ``uniform-matched`` conditions use the RMS noise of phase 0's
    ``matched_from`` runs (recorded in ``matched_file``)."""
    study = PhasedStudy(outdir.path, folder, config, phases, seeds, seed_start, engine, matched_file, matched_from,
                        label, describe)  # fmt: skip
    study.check_memory()
    study.check(force)
    study.prepare(force)
    return study.run(outdir, progress)


class _RecordedEngine:
    """An engine that only describes what a manifest recorded (a report computes nothing)."""

    def __init__(self, describe: dict[str, Any]):
        self._describe = describe

    def describe(self, config: JaxConsultantConfig) -> dict[str, Any]:
        return self._describe

    def program(self, config: JaxConsultantConfig, batch: int) -> Any:
        raise RuntimeError("a report of the chunks on disk computes nothing")


__all__ = [
    "LEGACY_FIELDS",
    "PhasedStudy",
    "Study",
    "FLOAT32_FIELDS",
    "NOISE_NUMBERS",
    "batch_bytes",
    "check_float32",
    "check_noise",
    "engine_code",
    "float32_problem",
    "matched_record",
    "normalise_row",
    "parse_label",
    "run_chunks",
    "with_factors",
]
