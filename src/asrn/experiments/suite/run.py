"""``asrn suite``: every (task, algorithm, condition, seed) of the suite, resumable by chunk.

Layout of ``--out DIR``::

    DIR/random/<task>.json                      R_random of a task (the uniformly random policy), with its key
    DIR/runs/<task>/<algo>/manifest.json        the settings and code digests of that task's runs
    DIR/runs/<task>/<algo>/chunks/<variant>-<k>.json, .npz   one finished chunk: rows, curves
    DIR/runs.csv, summary.json, summary.md, report.html, figures/

Each (task, algorithm) folder is a study of :class:`asrn.jax.runner.ChunkStore`, with its rules:
a folder of other settings or other training code is refused, naming what changed, before
anything is computed or created (``--force`` starts it over); a file asrn did not write at a
chunk's path is refused even then.

A chunk is ``chunk`` consecutive seeds of one condition; it is computed by one call of the
compiled program (:class:`asrn.experiments.suite.engine.Program`) and written atomically the
moment it finishes, so an interrupted suite loses at most the chunks under way, and the same
command run again computes only the missing ones. A seed's run depends on its key alone, so
the resumed suite writes the same ``runs.csv`` as one run in one go (on the same machine and
build; across machines float32 kernels differ and only the distributions compare).

Order: for each (task, algorithm), ``none`` and ``asrn`` first; ``uniform-matched`` after them,
with one sigma for every reward, the RMS of the noise ASRN added over every asrn run of that task
and algorithm (recorded in the manifest of its chunks). Chunks run in process (``--workers 1``),
or through the sweep's backends (a process pool, Ray): the workers compute, the driver writes.
"""

from __future__ import annotations

import importlib.metadata as metadata
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, read_json
from asrn._validate import check_int
from asrn.experiments.suite import tasks as table

VARIANTS = ("none", "asrn", "uniform-matched")
PHASES = (("none", "asrn"), ("uniform-matched",))
SEED_LIMIT = 2**32
MAX_RUNS = 200_000
"""Runs a suite may name (tasks x algorithms x variants x seeds) before it is refused."""
FORMAT = "asrn-suite-chunks"
FORMAT_VERSION = 1
CODE_MODULES = (
    "asrn.jax._nets",
    "asrn.jax.dqn",
    "asrn.jax.ppo",
    "asrn.jax.scheme",
    "asrn.jax.seeding",
    "asrn.jax.envs",
    "asrn.jax.wrappers",
    "asrn.experiments.suite.engine",
)
"""The sources that decide a run's numbers: their digest is checked when a suite resumes."""
FIXED_BYTES = 256 * 2**20
"""Memory of a process running a compiled program before its runs allocate (jax, XLA's runtime and
the compiled code): added to the agent's own estimate (:func:`batch_bytes`)."""


@dataclass(frozen=True)
class SuiteConfig:
    """What ``asrn suite`` runs."""

    tasks: tuple[str, ...]
    algos: tuple[str, ...] = table.ALGOS
    variants: tuple[str, ...] = VARIANTS
    seeds: int = 30
    seed_start: int = 0
    chunk: int = 10
    smoke: bool = False
    eval_episodes: int = table.EVAL_EPISODES
    random_episodes: int = table.RANDOM_EPISODES
    curve_points: int = 20
    task_rows: tuple[table.Task, ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        if not self.task_rows:
            object.__setattr__(self, "task_rows", tuple(table.select(self.tasks)))
        object.__setattr__(self, "tasks", tuple(t.id for t in self.task_rows))
        algos = tuple(dict.fromkeys(self.algos))
        for a in algos:
            if a not in table.ALGOS:
                raise UsageError(f"--algo {a!r}: the suite runs {', '.join(table.ALGOS)}")
        object.__setattr__(self, "algos", algos)
        variants = tuple(v for v in VARIANTS if v in self.variants)
        unknown = sorted(set(self.variants) - set(VARIANTS))
        if unknown:
            raise UsageError(f"--variant {unknown[0]!r}: the suite's conditions are {', '.join(VARIANTS)}")
        if "uniform-matched" in variants and "asrn" not in variants:
            raise UsageError("--variant uniform-matched needs asrn in the same suite (its sigma comes from it)")
        if not variants:
            raise UsageError("--variant: name at least one condition")
        object.__setattr__(self, "variants", variants)
        seeds = check_int("--seeds", self.seeds, minimum=1)
        start = check_int("--seed-start", self.seed_start, minimum=0)
        if start + seeds > SEED_LIMIT:
            raise UsageError(
                f"--seed-start + --seeds: the JAX engine takes seeds in [0, 2**32), got up to {start + seeds - 1}"
            )
        runs = len(self.task_rows) * len(algos) * len(variants) * seeds
        if runs > MAX_RUNS:
            raise UsageError(f"the suite names {runs} runs; at most {MAX_RUNS} (fewer --seeds or --tasks)")
        chunk = check_int("--chunk", self.chunk, minimum=1)
        object.__setattr__(self, "chunk", min(chunk, seeds))
        check_int("eval_episodes", self.eval_episodes, minimum=1)
        check_int("random_episodes", self.random_episodes, minimum=1)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("task_rows")
        return out


# --------------------------------------------------------------------------------------------
# Digests and manifests
# --------------------------------------------------------------------------------------------


def code_files() -> dict[str, str]:
    """Each training module's SHA-256 (:func:`asrn.jax.runner.code_files` of :data:`CODE_MODULES`)."""
    from asrn.jax import runner

    return runner.code_files(CODE_MODULES)


def _versions() -> dict[str, str | None]:
    out = {}
    for dist in ("jax", "jaxlib", "flax", "optax", "gymnax"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    arr = np.asarray(value)
    return arr.item() if arr.ndim == 0 else arr.tolist()


def job_spec(config: SuiteConfig, task: table.Task, algo: str) -> dict[str, Any]:
    """Every setting of one task's runs under one algorithm (what a resumed suite must match)."""
    from asrn.experiments.suite import engine

    agent = engine.agent_config(task, algo, config.smoke, config.curve_points)
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "task": _plain(task.to_dict()),
        "algo": algo,
        "agent_class": type(agent).__name__,
        "agent": _plain(asdict(agent)),
        "scheme": {"n_bins": engine.N_BINS, "calibration": engine.calibration(agent)},
        "smoke": config.smoke,
        "eval_episodes": config.eval_episodes,
        "chunk": config.chunk,
        "versions": _versions(),
    }


# --------------------------------------------------------------------------------------------
# Chunks
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Chunk:
    """One unit of work: ``seeds`` of one (task, algo, variant)."""

    task: str
    algo: str
    variant: str
    index: int
    seeds: tuple[int, ...]

    @property
    def name(self) -> str:
        """The chunk's name in its task's store."""
        return f"{self.variant}-{self.index:04d}"

    @property
    def folder(self) -> str:
        return folder(self.task, self.algo)

    def expect(self) -> dict[str, Any]:
        return {"variant": self.variant, "seeds": list(self.seeds)}


def folder(task: str, algo: str) -> str:
    """The folder of one task's runs under one algorithm."""
    return f"runs/{task}/{algo}"


def plan(config: SuiteConfig) -> list[tuple[table.Task, str, list[list[Chunk]]]]:
    """Per (task, algo), the chunks of each phase, in the order they run (cheapest tasks first)."""
    out = []
    starts = range(config.seed_start, config.seed_start + config.seeds, config.chunk)
    blocks = [tuple(range(s, min(s + config.chunk, config.seed_start + config.seeds))) for s in starts]
    for task in sorted(config.task_rows, key=lambda t: sum(t.budget[a] for a in config.algos)):
        for algo in config.algos:
            phases = []
            for phase in PHASES:
                chunks = [
                    Chunk(task.id, algo, v, k, seeds)
                    for v in phase
                    if v in config.variants
                    for k, seeds in enumerate(blocks)
                ]
                if chunks:
                    phases.append(chunks)
            out.append((task, algo, phases))
    return out


def matched_sigma(rows: Sequence[dict[str, Any]]) -> float:
    """uniform-matched's sigma: the RMS of ASRN's noise pooled over the asrn runs (float64 sums).

    0 where ASRN added none (a task whose rewards never vary within a bin, such as CartPole's
    constant 1): uniform-matched is then the plain learner, as ASRN is."""
    if not rows:  # pragma: no cover - the plan runs asrn first
        raise ValueError("uniform-matched needs the asrn runs of the same task and algorithm")
    var = math.fsum(float(r["asrn_noise_var_sum"]) for r in rows)  # exact: the chunking cannot change it
    n = sum(int(r["asrn_noised"]) for r in rows)
    return math.sqrt(var / n) if n > 0 and var > 0 else 0.0


def chunk_noise(variant: str, sigma: float | None) -> tuple[float, float, float]:
    if variant == "none":
        return (0.0, 0.0, 0.0)
    if variant == "asrn":
        return (1.0, 0.0, 0.0)
    if sigma is None:  # pragma: no cover - the plan runs asrn first
        raise ValueError("uniform-matched before its sigma")
    return (0.0, float(sigma), 0.0)


# --------------------------------------------------------------------------------------------
# Computing a chunk (in process, or in a sweep worker)
# --------------------------------------------------------------------------------------------

_PROGRAMS: dict[tuple[Any, ...], Any] = {}


def compute_chunk(config: SuiteConfig, chunk: Chunk, sigma: float | None, r_random: float) -> dict[str, Any]:
    """Train and score one chunk; the record its file holds (without digests)."""
    from asrn.experiments.suite import engine

    task = table.TASKS[chunk.task]
    key = (chunk.task, chunk.algo, config.chunk, config.smoke, config.eval_episodes, config.curve_points)
    if key not in _PROGRAMS:
        if len(_PROGRAMS) >= 4:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        _PROGRAMS[key] = engine.Program(
            task, chunk.algo, config.chunk, config.smoke, config.eval_episodes, config.curve_points
        )
    program = _PROGRAMS[key]
    noise = chunk_noise(chunk.variant, sigma)
    t0 = time.perf_counter()
    out = program.run(np.asarray(chunk.seeds), noise)
    seconds = time.perf_counter() - t0
    ref = task.r_ref
    rows = []
    for i, seed in enumerate(chunk.seeds):
        final, train = float(out["final_return"][i]), float(out["train_return"][i])
        rows.append(
            {
                "task": task.id,
                "group": task.group,
                "algo": chunk.algo,
                "variant": chunk.variant,
                "seed": int(seed),
                "final_return": final,
                "train_return": train,
                "normalized": normalise(final, r_random, ref),
                "train_normalized": normalise(train, r_random, ref),
                "r_random": r_random,
                "r_ref": math.nan if ref is None else float(ref),
                "sigma": float(noise[1]),
                "asrn_calibrated": bool(out["asrn_calibrated"][i]),
                "asrn_noised": int(out["asrn_noised"][i]),
                "asrn_noise_var_sum": float(out["asrn_noise_var_sum"][i]),
                "asrn_noise_rms": float(out["asrn_noise_rms"][i]),
            }
        )
    return {
        "seeds": list(chunk.seeds),
        "rows": rows,
        "curves": np.asarray(out["curve"], dtype=np.float64).tolist(),
        "seconds": seconds,
    }


def normalise(value: float, r_random: float, r_ref: float | None) -> float:
    if r_ref is None or not math.isfinite(value) or r_ref == r_random:
        return math.nan
    return (value - r_random) / (r_ref - r_random)


# --------------------------------------------------------------------------------------------
# The driver
# --------------------------------------------------------------------------------------------


@dataclass
class SuiteResult:
    rows: list[dict[str, Any]]
    curves: dict[tuple[str, str, str], np.ndarray]
    r_random: dict[str, float]
    sigmas: dict[tuple[str, str], float]
    seconds: float
    computed: int
    left_out: list[str] = field(default_factory=list)
    """``report_only``: the ``task/algo`` pairs left out of the report, some chunk of theirs not done."""


def _notice(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _random_value(outdir: OutputDir, config: SuiteConfig, task: table.Task, code: str) -> float:
    from asrn.experiments.suite import engine

    name = f"random/{task.base}.json"
    spec = {"task": task.base, "episodes": config.random_episodes, "stream": engine.RANDOM_STREAM, "code": code}
    path = outdir.path / name
    if path.is_file() and outdir.owned(name):
        old = read_json(path, "R_random record")
        if isinstance(old, dict) and old.get("spec") == spec:
            return float(old["r_random"])
    value = engine.random_return(task, config.random_episodes)
    outdir.write_json(name, {"spec": spec, "r_random": value, "definition": "mean return of a uniformly random policy"})
    return value


def stores(out: str | os.PathLike[str], config: SuiteConfig) -> dict[tuple[str, str], Any]:
    """The chunk store of every (task, algo) of the suite (constructing them reads nothing)."""
    from asrn.jax.runner import ChunkStore

    code = code_files()
    return {
        (task.id, algo): ChunkStore(out, folder(task.id, algo), job_spec(config, task, algo), code)
        for task, algo, _ in plan(config)
    }


def batch_bytes(config: SuiteConfig, task: table.Task, algo: str, workers: int = 1) -> Callable[[int], float]:
    """The memory (bytes) ``workers`` programs of ``n`` runs of ``task`` under ``algo`` need at once,
    as a function of ``n``: per program :data:`FIXED_BYTES` and the agent's own estimate
    (``estimate_bytes``, the scheme's calibration buffer of ``K`` per run counted)."""
    import jax

    from asrn.experiments.suite import engine

    agent = engine.agent_config(task, algo, config.smoke, config.curve_points)
    env, params = engine.build_env(task, wrapped=True)
    obs_shape = tuple(int(d) for d in env.observation_space(params).shape)
    n_actions = int(env.action_space(params).n)
    module = engine.agent_module(algo)
    # The agents' estimate is linear in the runs: one run's, computed once, its network initialised
    # abstractly (jax.eval_shape traces it and compiles nothing: the sizes are all it reads).
    got: list[int] = []
    calibration = engine.calibration(agent)
    jax.eval_shape(lambda: got.append(module.estimate_bytes(agent, obs_shape, n_actions, 1, calibration=calibration)))
    per_run = float(got[0])
    return lambda n: workers * (FIXED_BYTES + n * per_run)


def check_memory(config: SuiteConfig, workers: int = 1) -> None:
    """Refuse, before any program is compiled, a ``--chunk`` whose programs (one per worker on this
    machine) need more memory than is available, with the estimate and the largest ``--chunk`` that fits."""
    from asrn.jax.runner import check_batch

    for task, algo, _ in plan(config):
        what = f"--chunk {config.chunk} of {task.id} under {algo.upper()}"
        if workers > 1:
            what += f" on {workers} workers"
        check_batch(batch_bytes(config, task, algo, workers), config.chunk, what)


def check(
    out: str | os.PathLike[str], config: SuiteConfig, force: bool, workers: int = 1, report_only: bool = False
) -> None:
    """Every refusal a suite into ``out`` can meet, made reading only (before ``out`` is created):
    a batch larger than memory holds (``workers`` programs at once on this machine; not checked
    with ``report_only``, which trains nothing), a study of other settings or code, a file asrn did
    not write at a chunk's path."""
    from asrn.experiments.suite.write import OUTPUTS
    from asrn.jax.runner import check_outputs

    check_outputs(out, OUTPUTS, replace=True)
    if report_only and force:
        raise UsageError("--report writes the report from the chunks in --out: it cannot --force them away")
    if report_only and not (Path(out) / "runs").is_dir():
        raise UsageError(f"--report: {os.fspath(out)} holds no suite's runs to report")
    if not report_only:
        check_memory(config, workers)
    for (task, algo), store in stores(out, config).items():
        store.check(force)
        names = [c.name for _, a, phases in plan(config) if a == algo for p in phases for c in p if c.task == task]
        if (Path(out) / store.folder).is_dir():
            store.check_free(names)


def run_suite(
    outdir: OutputDir,
    config: SuiteConfig,
    force: bool = False,
    progress: bool = True,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    report_only: bool = False,
) -> SuiteResult:
    """Run (or resume) the suite into ``outdir``; returns every row in the plan's order. The caller
    holds ``outdir``'s lock (:func:`asrn._io.locked_dir`). ``report_only``: train nothing; the
    (task, algo) pairs whose every chunk is done are returned, the others named in ``left_out``."""
    from asrn.jax import runner

    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    jobs = plan(config)
    local_workers = workers if backend == "local" else 1  # Ray's workers may run on other machines
    # every refusal before anything is prepared or computed
    check(outdir.path, config, force, local_workers, report_only)
    by_job = stores(outdir, config)
    left_out: list[str] = []
    if report_only:
        done = {(t.id, a) for t, a, phases in jobs if _all_done(outdir, by_job[(t.id, a)], phases)}
        left_out = [f"{t.id}/{a}" for t, a, _ in jobs if (t.id, a) not in done]
        jobs = [job for job in jobs if (job[0].id, job[1]) in done]
        if not jobs:
            raise UsageError(
                f"--report: no task and algorithm of these has every chunk done in {os.fspath(outdir.path)} "
                f"(left out: {', '.join(left_out)})"
            )
    for task, algo, phases in jobs:
        store = by_job[(task.id, algo)]
        if not report_only:
            store.prepare(force)
        store.check_free([c.name for p in phases for c in p])
    code = runner.files_digest(code_files())
    total = sum(len(p) for _, _, phases in jobs for p in phases)
    bar = runner.progress_bar(total, progress, "asrn suite")
    rows: list[dict[str, Any]] = []
    curves: dict[tuple[str, str, str], list[np.ndarray]] = {}
    r_random: dict[str, float] = {}
    sigmas: dict[tuple[str, str], float] = {}
    seconds, computed, compiled = 0.0, 0, False

    def keep(chunk: Chunk, got: dict[str, Any], into: list[dict[str, Any]]) -> None:
        into.extend(got["rows"])
        curves.setdefault((chunk.task, chunk.algo, chunk.variant), []).append(np.asarray(got["arrays"]["curves"]))

    try:
        for task, algo, phases in jobs:
            store = by_job[(task.id, algo)]
            if task.base not in r_random:
                r_random[task.base] = _random_value(outdir, config, table.TASKS[task.base], code)
            done_rows: list[dict[str, Any]] = []
            for phase in phases:
                sigma = None
                if phase[0].variant == "uniform-matched":
                    sigma = matched_sigma([r for r in done_rows if r["variant"] == "asrn"])
                    sigmas[(task.id, algo)] = sigma
                todo = []
                for chunk in phase:
                    got = store.read(chunk.name, chunk.expect())
                    if got is None:
                        todo.append(chunk)
                        continue
                    keep(chunk, got, done_rows)
                    seconds += float(got["meta"].get("seconds", 0.0))
                    bar.update(1)
                if todo and not compiled:
                    runner.notice(
                        "compiling a JAX program per task and algorithm (about 20-90 s each; reused for every chunk)"
                    )
                    compiled = True
                for chunk, record in _compute(config, todo, sigma, r_random[task.base], workers, backend, address):
                    arrays = {"curves": np.asarray(record["curves"], dtype=np.float64)}
                    meta = {**chunk.expect(), "seconds": float(record["seconds"]), "sigma": sigma}
                    store.write(chunk.name, record["rows"], arrays, meta)
                    keep(chunk, {"rows": record["rows"], "arrays": arrays}, done_rows)
                    seconds += float(record["seconds"])
                    computed += 1
                    bar.update(1)
            order = {v: i for i, v in enumerate(VARIANTS)}
            rows.extend(sorted(done_rows, key=lambda r: (order[r["variant"]], r["seed"])))
    finally:
        bar.close()
    stacked = {k: np.concatenate(v, axis=0) for k, v in curves.items()}
    return SuiteResult(rows, stacked, r_random, sigmas, seconds, computed, left_out)


def _all_done(outdir: OutputDir, store: Any, phases: list[list[Chunk]]) -> bool:
    """Whether every chunk of one (task, algo) is done in ``outdir`` (reading only)."""
    if not (outdir.path / store.folder).is_dir():
        return False
    return all(store.read(c.name, c.expect()) is not None for phase in phases for c in phase)


def _compute(
    config: SuiteConfig, chunks: list[Chunk], sigma: float | None, r_random: float, workers: int, backend: str, address
) -> Iterator[tuple[Chunk, dict[str, Any]]]:
    """``(chunk, record)`` for every chunk: in this process, or on the sweep's backends (a pool,
    Ray), whose workers run the ``suite-chunk`` entry (:mod:`asrn.experiments.suite.sweep`) and
    return each chunk's record; only this process writes."""
    if not chunks:
        return
    if workers == 1 and backend == "local":
        for chunk in chunks:
            yield chunk, compute_chunk(config, chunk, sigma, r_random)
        return
    from asrn.sweep import backends
    from asrn.sweep.spec import Unit

    units, by_uid = [], {}
    for i, c in enumerate(chunks):
        params = {
            "task": c.task,
            "algo": c.algo,
            "variant": c.variant,
            "index": c.index,
            "seeds": ",".join(str(s) for s in c.seeds),
            "sigma": float(sigma or 0.0),
            "r_random": float(r_random),
            "chunk": config.chunk,
            "smoke": config.smoke,
            "eval_episodes": config.eval_episodes,
            "curve_points": config.curve_points,
        }
        uid = f"{c.task}-{c.algo}-{c.name}"
        units.append(Unit(i, 0, c.seeds[0], uid, params, ()))
        by_uid[uid] = c
    if backend == "ray":
        stream = backends.ray("suite-chunk", units, workers, address)
    else:
        stream = backends.local("suite-chunk", units, workers)
    for unit, record in stream:
        if record.get("status") != "ok":
            raise RuntimeError(f"suite chunk {unit.uid} failed: {record.get('error')}")
        yield by_uid[unit.uid], json.loads(record["result"]["record"])


__all__ = [
    "PHASES",
    "VARIANTS",
    "Chunk",
    "SuiteConfig",
    "SuiteResult",
    "batch_bytes",
    "chunk_noise",
    "check",
    "check_memory",
    "code_files",
    "folder",
    "stores",
    "compute_chunk",
    "job_spec",
    "matched_sigma",
    "normalise",
    "plan",
    "run_suite",
]
