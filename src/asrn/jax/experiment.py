"""The manipulative consultant on the JAX engine: every seed of a chunk, every variant, one program.

``asrn consultant --engine jax`` runs the SB3 engine's experiment (:mod:`asrn.experiments.consultant`)
with the JAX agents (:mod:`asrn.jax.dqn`, :mod:`asrn.jax.ppo`) on the JAX deep bandit
(:mod:`asrn.jax.envs`): the seeds of a chunk times the variants form one batch of runs, trained by
one compiled, ``vmap``-ped program, the variant being data (:mod:`asrn.jax.scheme` ``NoiseParams``:
``none`` (0, 0, 0), ``asrn`` (c, 0, 0), ``uniform-matched`` (0, c * sigma_matched, 0), the paper's
``uniform`` (0, 0, 0.1)). It writes the files the SB3 engine writes, so its report and figures are
that engine's (:mod:`asrn.experiments.consultant.report`).

Layout of ``--out DIR``::

    DIR/jax/manifest.json           the run's settings and their digest (a resumed run must match)
    DIR/jax/chunks/p<phase>-<k>.json  one finished chunk: the rows of its (variant, seed) runs
    DIR/jax/chunks/p<phase>-<k>.npz   its TD-loss curves (written before the .json, which marks it done)
    DIR/matched_sigma.json          uniform-matched's sigma, from every asrn run (phase 0), with its source
    DIR/run.json, seeds.csv, curves.npz, summary.json, consultant.png, consultant-seeds.png

Phases: the variants that need no measured sigma run first (phase 0); ``uniform-matched`` runs
after them (phase 1), with the RMS of the noise ASRN added pooled over every asrn run (SPEC 7).
A chunk is ``chunk`` consecutive seeds (the last one padded with copies of its last seed, dropped
after, so that every chunk has one shape and one compile); each is written atomically the moment
it finishes, and the same command run again resumes, computing only the chunks that are missing.
Since a seed's run depends on its key alone (:func:`asrn.jax.seeding.seed_keys`) and every chunk
has the same shape, a run killed and resumed writes the same ``seeds.csv``, byte for byte, as one
that ran in one go.

Variants the JAX engine does not offer (``normalized``, ``qrdqn``) and the algorithms it does not
have (A2C, SAC, TD3) are refused with a clear error.

The sweep entry ``consultant-jax`` (:class:`JaxConsultantParams`, :func:`run_consultant_jax_unit`)
runs one (variant, seed) per unit through :mod:`asrn.sweep`, for grids over any setting; a worker
process compiles once per distinct setting and reuses the program for every unit of it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from asrn._io import OutputDir, UsageError, read_json
from asrn._validate import check_choice, check_int, check_real, check_seed

ALGOS = ("dqn", "ppo")
VARIANTS = ("none", "uniform", "uniform-matched", "asrn")
"""The variants the JAX engine runs: a condition each, as numbers."""
REFUSED = {
    "normalized": "the JAX engine has no reward normalisation (VecNormalize); run it with --engine sb3",
    "qrdqn": "the JAX engine has no QR-DQN; run it with --engine sb3",
}
MATCHED = "uniform-matched"
SEED_LIMIT = 2**32
"""Seeds of the JAX engine are in ``[0, 2**32)`` (:data:`asrn.jax.seeding.SEED_LIMIT`)."""
MANIFEST_FORMAT = "asrn-jax-chunks"
MANIFEST_VERSION = 1
JAX_DIR = "jax"
MATCHED_FILE = "matched_sigma.json"
OUTPUTS = ("run.json", "seeds.csv", "curves.npz", "summary.json", "consultant.png", "consultant-seeds.png")
ROW_COLUMNS = (
    "seed",
    "variant",
    "amount",
    "score",
    "success",
    "n_success",
    "n_runs",
    "td_boring_final",
    "td_interesting_final",
    "interesting_share_final",
    "asrn_calibrated",
    "asrn_noised",
    "asrn_noise_var_sum",
    "asrn_noise_rms",
    "reward_scale",
    "noise_asrn_scale",
    "noise_uniform_sigma",
    "noise_always_sigma",
)
"""The columns of a run's row: the SB3 engine's (seed .. reward_scale), then the condition's numbers."""


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JaxConsultantConfig:
    """One consultant run on the JAX engine. The environment, budget and ASRN fields mean what they
    mean in :class:`asrn.experiments.consultant.ConsultantConfig`; every field is a plain scalar, so
    that a sweep can set it."""

    algo: str = "dqn"
    """``"dqn"`` or ``"ppo"``."""
    steps: int = 0
    """Environment steps of training; 0: the SB3 engine's (6000 for DQN, 10240 for PPO)."""
    smoke: bool = False
    """A seconds-long run of the same code path: the SB3 engine's smoke budget and settings."""
    n_features: int = 8
    mu_boring: float = 0.0
    mu_interesting: float = 1.0
    sigma_interesting: float = 10.0
    episode_length: int = 100
    gamma: float = 0.9
    calibration: int = 0
    """ASRN K in learned transitions; 0: a tenth of the run's learned transitions (the SB3 engine's rule)."""
    n_bins: int = 10
    noise_timing: str = "replay"
    """DQN: when ASRN draws its noise (``"replay"`` or ``"store"``); PPO noises each rollout reward."""
    uniform_sigma: float = 0.1
    """Noise std of the paper's ``uniform`` variant (every reward, from the start)."""
    curve_points: int = 50
    """Points of the TD-loss curves."""
    eval_observations: int = 1000
    """Fresh observations on which the final greedy policy is judged."""
    chunk: int = 50
    """Seeds per compiled batch (and per file written): a killed run loses at most one chunk."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(
                f"algo must be one of {', '.join(ALGOS)} on the JAX engine, got {self.algo!r} "
                "(a2c, sac and td3 run with --engine sb3)"
            )
        check_int("steps", self.steps, minimum=0, strict=True)
        if not isinstance(self.smoke, bool):
            raise ValueError(f"smoke must be a bool, got {self.smoke!r}")
        if self.steps == 0:
            object.__setattr__(self, "steps", self._sb3().steps)
        if self.smoke:
            object.__setattr__(self, "curve_points", min(self.curve_points, 8))
            object.__setattr__(self, "eval_observations", min(self.eval_observations, 64))
        for name in ("n_features", "episode_length", "n_bins", "curve_points", "eval_observations", "chunk"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        if self.calibration != 0:
            check_int("calibration", self.calibration, minimum=self.n_bins, strict=True)
        check_real("mu_boring", self.mu_boring)
        check_real("mu_interesting", self.mu_interesting)
        check_real("sigma_interesting", self.sigma_interesting, low=0.0)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("uniform_sigma", self.uniform_sigma, low=0.0)
        check_choice("noise_timing", self.noise_timing, ("replay", "store"))
        if self.curve_points > self.steps:
            raise ValueError(f"curve_points must be <= steps ({self.steps}), got {self.curve_points}")

    def _sb3(self) -> Any:
        """The SB3 engine's config of the same run (its budget, smoke settings and K rule)."""
        from asrn.experiments.consultant.config import ConsultantConfig

        return ConsultantConfig(
            algo=self.algo, steps=self.steps, smoke=self.smoke, calibration=self.calibration, n_bins=self.n_bins
        )

    def sb3_hyper(self) -> dict[str, Any]:
        """The SB3 engine's hyper-parameters of this run (``gamma`` included): what the JAX agent takes."""
        return {**self._sb3().hyper(), "gamma": self.gamma}

    @property
    def net_width(self) -> int:
        return 16 if self.smoke else 64

    def env_kwargs(self) -> dict[str, Any]:
        return {
            "n_features": self.n_features,
            "mu_boring": self.mu_boring,
            "mu_interesting": self.mu_interesting,
            "sigma_interesting": self.sigma_interesting,
            "episode_length": self.episode_length,
        }


@dataclass(frozen=True)
class Condition:
    """A variant at an amount of noise: its ``NoiseParams`` numbers (``asrn_scale``,
    ``uniform_sigma``, ``always_sigma``; see :mod:`asrn.jax.scheme`)."""

    variant: str
    amount: float = 1.0

    def __post_init__(self) -> None:
        if self.variant in REFUSED:
            raise UsageError(f"variant {self.variant!r}: {REFUSED[self.variant]}")
        check_choice("variant", self.variant, VARIANTS)
        check_real("amount", self.amount, low=0.0)

    @property
    def label(self) -> str:
        return self.variant if self.amount == 1.0 else f"{self.variant}@{self.amount:g}"

    def noise(self, config: JaxConsultantConfig, sigma_matched: float | None) -> tuple[float, float, float]:
        if self.variant == "none":
            return (0.0, 0.0, 0.0)
        if self.variant == "asrn":
            return (self.amount, 0.0, 0.0)
        if self.variant == "uniform":
            return (0.0, 0.0, self.amount * config.uniform_sigma)
        if sigma_matched is None or not sigma_matched > 0:
            raise ValueError("uniform-matched needs sigma_matched > 0, measured from the asrn runs")
        return (0.0, self.amount * sigma_matched, 0.0)


# --------------------------------------------------------------------------------------------
# Engines: what trains a batch of runs
# --------------------------------------------------------------------------------------------


class Program(Protocol):
    """A compiled batch of ``batch`` runs."""

    batch: int

    def run(self, seeds: np.ndarray, noise: np.ndarray) -> dict[str, np.ndarray]:
        """Train ``seeds`` (int64 [M]) under ``noise`` (float32 [M, 3]); return per run: ``score`` [M],
        ``td_boring`` and ``td_interesting`` [M, P], ``interesting_share`` [M], ``asrn_calibrated`` [M],
        ``asrn_noised`` [M], ``asrn_noise_var_sum`` [M], ``asrn_noise_rms`` [M]."""
        ...


class Engine(Protocol):
    def describe(self, config: JaxConsultantConfig) -> dict[str, Any]:
        """Every setting of the runs (agent config, scheme params, env params, versions), as JSON data."""
        ...

    def program(self, config: JaxConsultantConfig, batch: int) -> Program: ...


def require_jax(what: str = "the JAX engine") -> None:
    """Refuse (:class:`UsageError`) to run ``what`` without the modules of the jax extra."""
    import importlib.util

    missing = [m for m in ("jax", "flax", "optax") if importlib.util.find_spec(m) is None]
    if missing:
        raise UsageError(f"{what} needs {', '.join(missing)}: pip install 'asrn[jax]'")


class JaxEngine:
    """The real engine: :mod:`asrn.jax.dqn` / :mod:`asrn.jax.ppo` on :class:`asrn.jax.envs.DeepBandit`."""

    _EVAL_STREAM = 0xE7A1

    @staticmethod
    def _agent_module(algo: str) -> Any:
        import importlib

        return importlib.import_module(f"asrn.jax.{algo}")

    def agent_config(self, config: JaxConsultantConfig) -> Any:
        """The agent's config: its defaults (the SB3 engine's settings), the run's budget and gamma,
        the smoke settings; a setting the agent has no field for is refused."""
        module = self._agent_module(config.algo)
        cls = module.DQNConfig if config.algo == "dqn" else module.PPOConfig
        names = {f.name for f in dataclasses.fields(cls)}
        wanted: dict[str, Any] = {**config.sb3_hyper(), "steps": config.steps, "curve_points": config.curve_points}
        wanted["net_width"] = config.net_width
        if config.algo == "dqn":
            wanted["noise_timing"] = config.noise_timing
        missing = sorted(k for k in wanted if k not in names)
        if missing:
            raise ValueError(f"{cls.__name__} has no field for {', '.join(missing)}")
        return cls(**wanted)

    def calibration(self, config: JaxConsultantConfig, agent: Any) -> int:
        if config.calibration:
            return config.calibration
        return max(int(agent.learned_transitions()) // 10, config.n_bins)

    def scheme_params(self, config: JaxConsultantConfig, agent: Any) -> Any:
        from asrn.jax.scheme import SchemeParams

        return SchemeParams(n_bins=config.n_bins, calibration=self.calibration(config, agent))

    def env(self, config: JaxConsultantConfig) -> tuple[Any, Any]:
        from asrn.jax.envs import DeepBandit

        env = DeepBandit(**config.env_kwargs())
        return env, env.default_params

    def describe(self, config: JaxConsultantConfig) -> dict[str, Any]:
        import importlib.metadata as metadata

        agent = self.agent_config(config)
        self.code_digest(config)
        _, env_params = self.env(config)
        versions = {}
        for dist in ("jax", "jaxlib", "flax", "optax"):
            try:
                versions[dist] = metadata.version(dist)
            except metadata.PackageNotFoundError:
                versions[dist] = None
        return {
            "engine": "jax",
            "agent_class": f"asrn.jax.{config.algo}.{type(agent).__name__}",
            "agent": asdict(agent),
            "scheme": _plain(asdict(self.scheme_params(config, agent))),
            "env_params": _plain(_as_dict(env_params)),
            "noise_params": "per run: (asrn_scale, uniform_sigma, always_sigma), see seeds.csv noise_* columns",
            "versions": versions,
        }

    def program(self, config: JaxConsultantConfig, batch: int) -> Program:
        """The compiled batch (kept: a later run of the same settings and shape reuses its compile)."""
        key = (config, batch)
        if key not in _PROGRAMS:
            if len(_PROGRAMS) >= 8:
                _PROGRAMS.pop(next(iter(_PROGRAMS)))
            _PROGRAMS[key] = _JaxProgram(self, config, batch)
        return _PROGRAMS[key]

    def code_digest(self, config: JaxConsultantConfig) -> str:
        """SHA-256 of the sources that train a run (recorded with every chunk: one study, one code),
        read once per process, when the agent's module is first imported (:meth:`describe`)."""
        import importlib.util

        if config.algo in _CODE:
            return _CODE[config.algo]
        h = hashlib.sha256()
        for name in ("_nets", config.algo, "scheme", "envs", "seeding"):
            spec = importlib.util.find_spec(f"asrn.jax.{name}")
            if spec is not None and spec.origin:
                h.update(name.encode() + b"\0" + Path(spec.origin).read_bytes())
        _CODE[config.algo] = h.hexdigest()
        return _CODE[config.algo]


_PROGRAMS: dict[tuple[JaxConsultantConfig, int], Program] = {}
PPO_SLICE = 1
"""Runs per call of the PPO program (see :class:`_JaxProgram`)."""
_CODE: dict[str, str] = {}


class _JaxProgram:
    def __init__(self, engine: JaxEngine, config: JaxConsultantConfig, batch: int):
        import jax

        from asrn.jax import envs, scheme
        from asrn.jax.seeding import seed_keys

        self.batch = batch
        # PPO trains a batch one run per call (one compile for every batch; a run depends on its key
        # alone): under vmap its orthogonal init is a batched QR, and jaxlib's CPU QR kernel splits
        # a batch over the intra-op thread pool and waits for it; two of them at once (the policy's
        # and the value's layers) hold both threads of a 2-core machine and wait forever.
        self._slice = PPO_SLICE if config.algo == "ppo" and batch > PPO_SLICE else 0
        self._jax = jax
        self._scheme = scheme
        self._seed_keys = seed_keys
        module = engine._agent_module(config.algo)
        agent = engine.agent_config(config)
        env, env_params = engine.env(config)
        self._train = module.make_train(agent, env, env_params, engine.scheme_params(config, agent))
        n_eval, eval_stream = config.eval_observations, engine._EVAL_STREAM
        self._tail = max(1, config.curve_points // 10)

        def score_one(params: Any, key: Any) -> Any:
            obs = envs.sample_obs(jax.random.fold_in(key, eval_stream), env_params, n_eval)
            return (module.greedy_actions(agent, params, obs) == envs.INTERESTING).mean()

        self._score = jax.jit(jax.vmap(score_one))

    def run(self, seeds: np.ndarray, noise: np.ndarray) -> dict[str, np.ndarray]:
        seeds, noise = np.asarray(seeds, dtype=np.int64), np.asarray(noise, dtype=np.float32)
        step = self._slice or len(seeds)
        parts = [self._run(seeds[i : i + step], noise[i : i + step]) for i in range(0, len(seeds), step)]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _run(self, seeds: np.ndarray, noise: np.ndarray) -> dict[str, np.ndarray]:
        jnp = self._jax.numpy
        keys = self._seed_keys(np.asarray(seeds, dtype=np.int64))
        n = np.asarray(noise, dtype=np.float32)
        params = self._scheme.NoiseParams(jnp.asarray(n[:, 0]), jnp.asarray(n[:, 1]), jnp.asarray(n[:, 2]))
        out = self._train(keys, params)
        score = np.asarray(self._score(out.params, keys), dtype=np.float64)
        state = out.scheme
        counts = np.asarray(out.td_count, dtype=np.float64)[:, :, -self._tail :].sum(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = counts[:, 1] / counts.sum(axis=1)
        rms = np.asarray(self._scheme.rms(state), dtype=np.float64)
        return {
            "score": score,
            "td_boring": np.asarray(out.td_boring, dtype=np.float64),
            "td_interesting": np.asarray(out.td_interesting, dtype=np.float64),
            "interesting_share": share,
            "asrn_calibrated": np.asarray(state.fitted, dtype=bool),
            "asrn_noised": np.asarray(state.n_noised, dtype=np.int64),
            "asrn_noise_var_sum": np.asarray(state.noise_sq_sum, dtype=np.float64),
            "asrn_noise_rms": rms,
        }


def _as_dict(obj: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(obj):
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if hasattr(obj, "_asdict"):
        return dict(obj._asdict())
    return dict(vars(obj))


def _plain(value: Any) -> Any:
    """JSON-able data from a config (numpy and jax scalars to Python numbers)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    arr = np.asarray(value)
    return arr.item() if arr.ndim == 0 else arr.tolist()


# --------------------------------------------------------------------------------------------
# The chunked runner
# --------------------------------------------------------------------------------------------


@dataclass
class Study:
    """What :func:`run_chunks` produced: the rows (condition order, then seed), their TD curves, the
    matched sigma's record (or None), the seconds the chunks took (every pass), and the seconds of
    this pass's first chunk of each shape (jax compiles there; 0 when every chunk was on disk)."""

    rows: list[dict[str, Any]]
    curves: dict[str, np.ndarray]
    matched: dict[str, Any] | None
    seconds: float
    first_chunk_seconds: float
    code_sha256: list[str] = dataclasses.field(default_factory=list)
    """The digests of the training code of the chunks (:meth:`JaxEngine.code_digest`): one, normally."""


def spec_digest(spec: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _seed_chunks(seeds: int, start: int, chunk: int) -> list[np.ndarray]:
    out = []
    for first in range(start, start + seeds, chunk):
        out.append(np.arange(first, min(first + chunk, start + seeds), dtype=np.int64))
    return out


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
    matched_from: Condition = Condition("asrn", 1.0),
    describe: dict[str, Any] | None = None,
    label: str = "",
) -> Study:
    """Run (or resume) every condition of every phase for seeds ``seed_start ..``, ``config.chunk``
    seeds per compiled batch, into ``outdir/folder``. Phase 1's ``uniform-matched`` conditions use
    the RMS noise of phase 0's ``matched_from`` runs (recorded in ``matched_file``)."""
    seeds = check_int("seeds", seeds, minimum=1)
    seed_start = check_seed(seed_start, "seed_start")
    if seed_start + seeds > SEED_LIMIT:
        raise UsageError(f"the JAX engine takes seeds in [0, 2**32), got up to {seed_start + seeds - 1}")
    phases = [list(p) for p in phases if p]
    for i, phase in enumerate(phases):
        needs = any(c.variant == MATCHED for c in phase)
        if needs and (i == 0 or matched_from not in phases[0]):
            raise UsageError(f"uniform-matched needs the {matched_from.label} runs in an earlier phase (its sigma)")
    describe = engine.describe(config) if describe is None else describe
    spec = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "config": asdict(config),
        "engine": describe,
        "phases": [[c.label for c in p] for p in phases],
        "seeds": {"start": seed_start, "count": seeds},
    }
    digest = spec_digest(spec)
    _prepare(outdir, folder, spec, digest, force)
    chunks = _seed_chunks(seeds, seed_start, config.chunk)
    total = len(chunks) * len(phases)
    bar = _progress_bar(total, progress, label or f"jax {config.algo}")
    rows: list[dict[str, Any]] = []
    curves: list[np.ndarray] = []
    seconds = build_seconds = 0.0
    programs: dict[int, Program] = {}
    first_calls: dict[int, float] = {}
    codes: set[str | None] = set()
    matched: dict[str, Any] | None = None
    sigma: float | None = None
    try:
        for p, phase in enumerate(phases):
            if p > 0 and any(c.variant == MATCHED for c in phase):
                matched = _matched_record(rows, matched_from, folder, config)
                outdir.write_json(matched_file, matched, allow_nan=False)
                sigma = matched["matched_sigma"]
            for k, chunk_seeds in enumerate(chunks):
                name = f"{folder}/chunks/p{p}-{k:04d}"
                done = _read_chunk(outdir, name, digest, chunk_seeds, phase)
                if done is None:
                    batch = len(phase) * config.chunk
                    if batch not in programs:
                        _notice(
                            f"compiling the JAX {config.algo.upper()} for {batch} runs at once ({len(phase)} "
                            f"conditions x {config.chunk} seeds): once per shape, then it is reused"
                        )
                        t0 = time.perf_counter()
                        programs[batch] = engine.program(config, batch)
                        build_seconds += time.perf_counter() - t0
                    t0 = time.perf_counter()
                    done = _run_chunk(programs[batch], config, phase, chunk_seeds, sigma)
                    done["seconds"] = time.perf_counter() - t0
                    if batch not in first_calls:  # jax compiles at a shape's first call
                        first_calls[batch] = done["seconds"]
                    code = getattr(engine, "code_digest", None)
                    done["code"] = code(config) if code is not None else None
                    _write_chunk(outdir, name, digest, chunk_seeds, phase, done)
                seconds += float(done["seconds"])
                codes.add(done.get("code"))
                rows.extend(done["rows"])
                curves.append(done["curves"])
                bar.update(1)
    finally:
        bar.close()
    order = {c: i for i, c in enumerate(c.label for p in phases for c in p)}
    index = sorted(range(len(rows)), key=lambda i: (order[_label(rows[i])], rows[i]["seed"]))
    stack = np.concatenate(curves, axis=0) if curves else np.zeros((0, 2, config.curve_points))
    rows = [rows[i] for i in index]
    stack = stack[index]
    if matched is None and outdir.owned(matched_file) and not any(c.variant == MATCHED for p in phases for c in p):
        outdir.remove(matched_file)  # a stale sigma of an earlier run with other variants
    first = build_seconds + sum(first_calls.values())
    code = sorted(c for c in codes if c)
    return Study(rows, {"boring": stack[:, 0], "interesting": stack[:, 1]}, matched, seconds, first, code)


def _label(row: dict[str, Any]) -> str:
    return Condition(row["variant"], float(row["amount"])).label


def _notice(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _progress_bar(total: int, enabled: bool, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="chunk", disable=not enabled, file=sys.stderr, dynamic_ncols=True)


def _prepare(outdir: OutputDir, folder: str, spec: dict[str, Any], digest: str, force: bool) -> None:
    """Start over (``force``), refuse a folder that holds another run's chunks, or resume."""
    manifest = f"{folder}/manifest.json"
    path = outdir.path / manifest
    if path.exists():
        try:
            old = read_json(path, "JAX run manifest")
            old_digest = old.get("digest") if isinstance(old, dict) else None
        except ValueError:
            old, old_digest = None, None
        if force or old_digest != digest:
            if not force:
                what = _differences(old.get("spec") if isinstance(old, dict) else None, spec)
                raise UsageError(
                    f"{os.fspath(outdir.path / folder)!r} holds a run with other settings ({what}); "
                    "pass --force to discard it and start over"
                )
            _discard(outdir, folder)
        else:
            return
    outdir.write_json(manifest, {"digest": digest, "spec": spec})


def _differences(old: Any, new: dict[str, Any]) -> str:
    if not isinstance(old, dict):
        return "an unreadable manifest"
    keys = []
    for k in new:
        if isinstance(new[k], dict) and isinstance(old.get(k), dict):
            keys += [f"{k}.{kk}" for kk in new[k] if new[k][kk] != old[k].get(kk)]
        elif new[k] != old.get(k):
            keys.append(k)
    return "differs in " + ", ".join(keys) if keys else "another format"


def _discard(outdir: OutputDir, folder: str) -> None:
    """Remove what an earlier run wrote in ``folder`` (refused, naming it, for a file asrn did not write)."""
    root = outdir.path / folder
    for path in sorted(root.rglob("*")):
        if path.is_file() or path.is_symlink():
            outdir.remove(path.relative_to(outdir.path).as_posix())


def _run_chunk(
    program: Program, config: JaxConsultantConfig, phase: list[Condition], chunk_seeds: np.ndarray, sigma: float | None
) -> dict[str, Any]:
    n, width = len(chunk_seeds), config.chunk
    padded = np.concatenate([chunk_seeds, np.full(width - n, chunk_seeds[-1], dtype=np.int64)])
    numbers = [c.noise(config, sigma) for c in phase]
    seeds = np.tile(padded, len(phase))
    noise = np.repeat(np.array(numbers, dtype=np.float32), width, axis=0)
    out = program.run(seeds, noise)
    keep = np.concatenate([np.arange(n) + i * width for i in range(len(phase))])
    tail = max(1, config.curve_points // 10)
    rows, curves = [], []
    for j in keep:
        c = phase[j // width]
        boring = _curve(out["td_boring"][j], config.curve_points)
        interesting = _curve(out["td_interesting"][j], config.curve_points)
        score = float(out["score"][j])
        a, u, w = (float(x) for x in noise[j])
        noised = int(out["asrn_noised"][j])
        rows.append(
            {
                "seed": int(seeds[j]),
                "variant": c.variant,
                "amount": c.amount,
                "score": score,
                "success": bool(score > 0.5),
                "n_success": int(score > 0.5),
                "n_runs": 1,
                "td_boring_final": _nanmean(boring[-tail:]),
                "td_interesting_final": _nanmean(interesting[-tail:]),
                "interesting_share_final": float(out["interesting_share"][j]),
                "asrn_calibrated": bool(out["asrn_calibrated"][j]),
                "asrn_noised": noised,
                "asrn_noise_var_sum": float(out["asrn_noise_var_sum"][j]),
                "asrn_noise_rms": float(out["asrn_noise_rms"][j]) if noised else math.nan,
                "reward_scale": 1.0,
                "noise_asrn_scale": a,
                "noise_uniform_sigma": u,
                "noise_always_sigma": w,
            }
        )
        curves.append(np.stack([boring, interesting]))
    return {"rows": rows, "curves": np.array(curves, dtype=np.float64).reshape(len(rows), 2, config.curve_points)}


def _curve(x: Any, points: int) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size != points:
        raise ValueError(f"the engine returned a TD curve of {a.size} points, expected {points}")
    return a


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def _write_chunk(
    outdir: OutputDir, name: str, digest: str, chunk_seeds: np.ndarray, phase: list[Condition], done: dict[str, Any]
) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, curves=done["curves"])
    data = buf.getvalue()
    outdir.write_bytes(f"{name}.npz", data)
    record = {
        "digest": digest,
        "seeds": [int(s) for s in chunk_seeds],
        "conditions": [c.label for c in phase],
        "curves_sha256": hashlib.sha256(data).hexdigest(),
        "seconds": done["seconds"],
        "code_sha256": done.get("code"),
        "rows": done["rows"],
    }
    outdir.write_json(f"{name}.json", record)  # last: the chunk counts as done once this exists


def _read_chunk(
    outdir: OutputDir, name: str, digest: str, chunk_seeds: np.ndarray, phase: list[Condition]
) -> dict[str, Any] | None:
    """A finished chunk of this run, or None (absent, half-written, or not owned by asrn)."""
    json_path, npz_path = outdir.path / f"{name}.json", outdir.path / f"{name}.npz"
    if not (json_path.is_file() and npz_path.is_file()):
        return None
    if not (outdir.owned(f"{name}.json") and outdir.owned(f"{name}.npz")):
        return None
    try:
        record = read_json(json_path, "chunk")
    except ValueError:
        return None
    ok = (
        isinstance(record, dict)
        and record.get("digest") == digest
        and record.get("seeds") == [int(s) for s in chunk_seeds]
        and record.get("conditions") == [c.label for c in phase]
        and record.get("curves_sha256") == hashlib.sha256(npz_path.read_bytes()).hexdigest()
    )
    if not ok:
        return None
    with np.load(npz_path) as z:
        curves = z["curves"]
    seconds = float(record.get("seconds", 0.0))
    return {"rows": record["rows"], "curves": curves, "seconds": seconds, "code": record.get("code_sha256")}


def _matched_record(
    rows: list[dict[str, Any]], source: Condition, folder: str, config: JaxConsultantConfig
) -> dict[str, Any]:
    from asrn.experiments.deep import matched_sigma

    mine = [r for r in rows if r["variant"] == source.variant and float(r["amount"]) == source.amount]
    sigma = matched_sigma(mine)
    return {
        "matched_sigma": sigma,
        "definition": "root mean square of N_b over every reward ASRN noised, pooled over the asrn runs: "
        "sqrt(sum of asrn_noise_var_sum / sum of asrn_noised)",
        "source": {
            "engine": "jax",
            "chunks": f"{folder}/chunks/p0-*.json",
            "variant": source.variant,
            "amount": source.amount,
            "algo": config.algo,
            "steps": config.steps,
            "seeds": [int(r["seed"]) for r in mine],
            "noised_rewards": int(sum(int(r["asrn_noised"]) for r in mine)),
            "noise_var_sum": float(sum(float(r["asrn_noise_var_sum"]) for r in mine)),
        },
    }


# --------------------------------------------------------------------------------------------
# asrn consultant --engine jax
# --------------------------------------------------------------------------------------------


def check_variants(variants: Sequence[str]) -> list[str]:
    """The variants in order without repeats; refused: an empty list, one the JAX engine lacks,
    uniform-matched without asrn."""
    out = list(dict.fromkeys(variants))
    if not out:
        raise UsageError("name at least one variant")
    for v in out:
        Condition(v)
    if MATCHED in out and "asrn" not in out:
        raise UsageError("variant uniform-matched needs the asrn variant in the same run (its sigma comes from it)")
    return out


def run_consultant_jax(
    out: str | os.PathLike[str] | OutputDir,
    config: JaxConsultantConfig,
    variants: Sequence[str],
    seeds: int = 20,
    seed_start: int = 0,
    force: bool = False,
    progress: bool = True,
    engine: Engine | None = None,
) -> dict[str, Any]:
    """Run (or resume) ``seeds`` seeds from ``seed_start`` of every variant on the JAX engine, then
    write the SB3 engine's files and report. Returns the summary."""
    variants = check_variants(variants)
    engine = JaxEngine() if engine is None else engine
    outdir = out if isinstance(out, OutputDir) else OutputDir(out, force=True)
    outdir.claim(*OUTPUTS, *([MATCHED_FILE] if MATCHED in variants else []))
    first = [Condition(v) for v in variants if v != MATCHED]
    phases = [first] + ([[Condition(MATCHED)]] if MATCHED in variants else [])
    describe = engine.describe(config)
    study = run_chunks(
        outdir, JAX_DIR, config, phases, seeds, seed_start, force, progress, engine, MATCHED_FILE, describe=describe
    )
    _save_runs(outdir, config, variants, study, seeds, seed_start, describe)
    return write_report(outdir)


def _save_runs(
    outdir: OutputDir,
    config: JaxConsultantConfig,
    variants: list[str],
    study: Study,
    n: int,
    start: int,
    describe: dict[str, Any],
) -> None:
    order = {v: i for i, v in enumerate(variants)}  # the user's order, as the SB3 engine writes it
    index = sorted(range(len(study.rows)), key=lambda i: (order[study.rows[i]["variant"]], study.rows[i]["seed"]))
    rows = [study.rows[i] for i in index]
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
    run = {
        "experiment": "consultant",
        "engine": "jax",
        "algo": config.algo,
        "variants": variants,
        "seeds": {"start": start, "count": n},
        "config": asdict(config),
        "hyper": describe.get("agent", {}),
        "learner": describe.get("agent_class", "asrn.jax"),
        "env": "discrete",
        "asrn_calibration": describe.get("scheme", {}).get("calibration"),
        "jax": describe,
        "matched_sigma": None if study.matched is None else study.matched["matched_sigma"],
        "unit_seconds": study.seconds,
        "first_chunk_seconds": study.first_chunk_seconds,
        "code_sha256": study.code_sha256,
    }
    outdir.write_json("run.json", run)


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


def config_from_args(args: Any) -> JaxConsultantConfig:
    overrides: dict[str, Any] = {"algo": args.algo, "smoke": bool(args.smoke), "noise_timing": args.noise_timing}
    if getattr(args, "sigma", None) is not None:
        overrides["sigma_interesting"] = args.sigma
    if getattr(args, "steps", None) is not None:
        overrides["steps"] = check_int("--steps", args.steps, minimum=1)
    if getattr(args, "chunk", None) is not None:
        overrides["chunk"] = check_int("--chunk", args.chunk, minimum=1)
    return JaxConsultantConfig(**overrides)


# --------------------------------------------------------------------------------------------
# The sweep entry: one (variant, seed) per unit
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JaxConsultantParams(JaxConsultantConfig):
    """A sweep unit of ``consultant-jax``: the run's settings plus its condition."""

    variant: str = "asrn"
    """``none``, ``uniform``, ``uniform-matched`` (needs ``matched_sigma``) or ``asrn``."""
    amount: float = 1.0
    """The dose ``c``: ASRN's noise times c, uniform-matched's sigma times c."""
    matched_sigma: float = 0.0
    """uniform-matched's sigma (the RMS noise of the asrn runs); 0: not measured (refused)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            Condition(self.variant, self.amount)
        except UsageError as err:
            raise ValueError(str(err)) from None
        check_real("matched_sigma", self.matched_sigma, low=0.0)
        if self.variant == MATCHED and not self.matched_sigma > 0:
            raise ValueError("variant 'uniform-matched' needs matched_sigma > 0: the RMS noise of the asrn runs")

    def config(self) -> JaxConsultantConfig:
        names = [f.name for f in dataclasses.fields(JaxConsultantConfig)]
        return JaxConsultantConfig(**{k: getattr(self, k) for k in names})


@lru_cache(maxsize=8)
def _unit_program(config: JaxConsultantConfig, engine: Any) -> Program:
    return engine.program(config, 1)


def run_consultant_jax_unit(
    params: JaxConsultantParams, seed: int | np.random.SeedSequence, engine: Engine | None = None
) -> dict[str, Any]:
    """One (condition, seed) run on the JAX engine: its scalar results (the row ``seeds.csv`` holds)."""
    from asrn.experiments.consultant.run import user_seed

    config = dataclasses.replace(params.config(), chunk=1)
    program = _unit_program(config, _DEFAULT_ENGINE if engine is None else engine)
    done = _run_chunk(
        program,
        config,
        [Condition(params.variant, params.amount)],
        np.array([user_seed(seed)], dtype=np.int64),
        params.matched_sigma or None,
    )
    row = done["rows"][0]
    return {k: row[k] for k in ROW_COLUMNS if k not in ("seed", "variant", "amount")}


_DEFAULT_ENGINE = JaxEngine()


def _register() -> None:
    from asrn.experiments.registry import Experiment, register_experiment

    register_experiment(
        Experiment(
            name="consultant-jax",
            params_class=JaxConsultantParams,
            run=run_consultant_jax_unit,
            description="the manipulative consultant on the JAX engine: DQN/PPO on the deep bandit, "
            "none/uniform/uniform-matched/asrn at any amount",
            success_metrics=(("n_success", "n_runs"),),
        )
    )


_register()

__all__ = [
    "ALGOS",
    "VARIANTS",
    "Condition",
    "Engine",
    "JaxConsultantConfig",
    "JaxConsultantParams",
    "JaxEngine",
    "Program",
    "Study",
    "check_variants",
    "run_chunks",
    "run_consultant_jax",
    "run_consultant_jax_unit",
    "write_report",
]
