"""What trains a chunk of consultant runs: the JAX agents on the JAX deep bandit, one compiled
program per batch shape, and the rows a chunk's runs give.

:class:`JaxEngine` builds the agent's config from the SB3 engine's settings, the scheme's and the
environment's parameters, and a program (:class:`Program`) that trains a batch of runs, each a
seed under a condition's numbers, and scores its final greedy policy. :func:`chunk_rows` turns a
program's output into the rows of ``seeds.csv``. The code that makes a chunk's numbers (the
agent, the scheme, the environment, the seeds' keys, this module and the settings') is what
:meth:`JaxEngine.code_files` digests: a study resumed under other code is refused.

Importing this module imports no JAX; building a program does.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import asdict
from typing import Any, Protocol

import numpy as np

from asrn._io import UsageError
from asrn.experiments.consultant_jax.config import Condition, JaxConsultantConfig, asrn_fields

PPO_SLICE = 1
"""Runs per call of the PPO program (see :class:`_JaxProgram`)."""
EVAL_STREAM = 0xE7A1
CODE_MODULES = (
    "asrn.jax._nets",
    "asrn.jax.scheme",
    "asrn.jax.envs",
    "asrn.jax.seeding",
    "asrn.experiments.consultant_jax.engine",
    "asrn.experiments.consultant_jax.config",
)
"""The modules whose source makes a chunk's numbers, the agent's apart (:meth:`JaxEngine.code_files`)."""
BORING, INTERESTING = 0, 1
"""The deep bandit's actions (:data:`asrn.jax.envs.BORING`, :data:`asrn.jax.envs.INTERESTING`),
here without importing JAX."""
FIXED_BYTES = 256 * 2**20
"""Memory of a process running a compiled program before its runs allocate (jax, XLA's runtime
and the compiled code): added to the agents' own estimate (``estimate_bytes``)."""


class Program(Protocol):
    """A compiled batch of ``batch`` runs."""

    batch: int

    def run(self, seeds: np.ndarray, noise: np.ndarray) -> dict[str, np.ndarray]:
        """Train ``seeds`` (int64 [M]) under ``noise`` (float32 [M, 5], :class:`~.config.Condition`'s
        numbers); return per run: ``score`` [M], ``td_boring`` and ``td_interesting`` [M, P],
        ``interesting_share`` [M], ``asrn_calibrated`` [M], ``asrn_noised`` [M], ``asrn_noise_var_sum``
        [M], ``noise_sq_by_action`` and ``learned_by_action`` [M, 2]."""
        ...


class Engine(Protocol):
    def describe(self, config: JaxConsultantConfig) -> dict[str, Any]:
        """Every setting of the runs (agent config, scheme params, env params, versions), as JSON data."""
        ...

    def program(self, config: JaxConsultantConfig, batch: int) -> Program: ...


def require_jax(what: str = "the JAX engine") -> None:
    """Refuse (:class:`UsageError`) to run ``what`` without the modules of the jax extra."""
    import importlib.util

    missing = []
    for m in ("jax", "flax", "optax"):
        try:
            found = importlib.util.find_spec(m) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(m)
    if missing:
        raise UsageError(f"{what} needs {', '.join(missing)}: pip install 'asrn[jax]'")


class JaxEngine:
    """The real engine: :mod:`asrn.jax.dqn` / :mod:`asrn.jax.ppo` on :class:`asrn.jax.envs.DeepBandit`."""

    @staticmethod
    def _agent_module(algo: str) -> Any:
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
            wanted["loss"] = config.loss
            wanted["marked_action"] = BORING  # what oracle-boring noises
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
            "agent": _plain(asdict(agent)),
            "scheme": _plain(asdict(self.scheme_params(config, agent))),
            "env_params": _plain(_as_dict(env_params)),
            "noise_params": "per run: (asrn_scale, uniform_sigma, always_sigma, inverted, marked_only), see "
            "seeds.csv noise_* columns",
            "versions": versions,
        }

    def code_files(self, config: JaxConsultantConfig) -> dict[str, str]:
        """SHA-256 of each module whose source makes a chunk's numbers (:data:`CODE_MODULES` and
        the agent's): what a resumed study must have been computed with."""
        from asrn.jax.runner import code_files

        return code_files((*CODE_MODULES, f"asrn.jax.{config.algo}"))

    def estimate_bytes(self, config: JaxConsultantConfig, batch: int) -> int:
        """Memory of a program of ``batch`` runs (:data:`FIXED_BYTES` and the agent's own estimate of
        the runs one call trains, the scheme's calibration buffer of ``K`` per run counted: PPO trains
        :data:`PPO_SLICE` at a time)."""
        module = self._agent_module(config.algo)
        agent = self.agent_config(config)
        per_call = min(batch, PPO_SLICE) if config.algo == "ppo" else batch
        n_actions, obs_shape = 2, (config.n_features,)
        calibration = self.calibration(config, agent)
        return FIXED_BYTES + int(module.estimate_bytes(agent, obs_shape, n_actions, per_call, calibration=calibration))

    def program(self, config: JaxConsultantConfig, batch: int) -> Program:
        """The compiled batch (kept: a later run of the same settings and shape reuses its compile)."""
        key = (config, batch)
        if key not in _PROGRAMS:
            if len(_PROGRAMS) >= 8:
                _PROGRAMS.pop(next(iter(_PROGRAMS)))
            _PROGRAMS[key] = _JaxProgram(self, config, batch)
        return _PROGRAMS[key]


_PROGRAMS: dict[tuple[JaxConsultantConfig, int], Program] = {}


class _JaxProgram:
    def __init__(self, engine: JaxEngine, config: JaxConsultantConfig, batch: int):
        import jax

        from asrn.jax import envs
        from asrn.jax.seeding import seed_keys

        self.batch = batch
        # PPO trains a batch one run per call (one compile for every batch; a run depends on its key
        # alone): under vmap its orthogonal init is a batched QR, and jaxlib's CPU QR kernel splits
        # a batch over the intra-op thread pool and waits for it; two of them at once (the policy's
        # and the value's layers) hold both threads of a 2-core machine and wait forever.
        self._slice = PPO_SLICE if config.algo == "ppo" and batch > PPO_SLICE else 0
        self._jax = jax
        self._seed_keys = seed_keys
        module = engine._agent_module(config.algo)
        agent = engine.agent_config(config)
        env, env_params = engine.env(config)
        from asrn.jax import scheme

        self._scheme = scheme
        self._train = module.make_train(agent, env, env_params, engine.scheme_params(config, agent))
        n_eval = config.eval_observations
        self._tail = max(1, config.curve_points // 10)

        def score_one(params: Any, key: Any) -> Any:
            obs = envs.sample_obs(jax.random.fold_in(key, EVAL_STREAM), env_params, n_eval)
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
        if n.ndim != 2 or n.shape[1] not in (3, 5):
            raise ValueError(f"noise must be float32 [runs, 5] (or [runs, 3] without the controls), got {n.shape}")
        params = self._scheme.NoiseParams(*(jnp.asarray(n[:, i]) for i in range(n.shape[1])))
        try:
            out = self._train(keys, params)
            score = np.asarray(self._score(out.params, keys), dtype=np.float64)
        except Exception as err:  # XLA's allocation failure: one line (exit 1), not a traceback
            if "RESOURCE_EXHAUSTED" in str(err) or "Out of memory" in str(err):
                raise MemoryError(f"XLA could not allocate a batch of {len(seeds)} runs: {str(err)[:200]}") from None
            raise
        state = out.scheme
        counts = np.asarray(out.td_count, dtype=np.float64)[:, :, -self._tail :].sum(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = counts[:, 1] / counts.sum(axis=1)
        return {
            "score": score,
            "td_boring": np.asarray(out.td_boring, dtype=np.float64),
            "td_interesting": np.asarray(out.td_interesting, dtype=np.float64),
            "interesting_share": share,
            "asrn_calibrated": np.asarray(state.fitted, dtype=bool),
            "asrn_noised": np.asarray(state.n_noised, dtype=np.int64),
            "asrn_noise_var_sum": np.asarray(state.noise_sq_sum, dtype=np.float64),
            "noise_sq_by_action": np.asarray(out.noise_sq_by_action, dtype=np.float64),
            "learned_by_action": np.asarray(out.learned_by_action, dtype=np.int64),
        }


def chunk_rows(
    out: dict[str, np.ndarray],
    config: JaxConsultantConfig,
    conditions: list[Condition],
    seeds: np.ndarray,
    noise: np.ndarray,
) -> tuple[list[dict[str, Any]], np.ndarray]:
    """The rows of a chunk's runs (condition-major, then seed) and their TD curves [runs, 2, P],
    from a program's output for ``np.tile(seeds, len(conditions))`` under ``noise``."""
    width = len(seeds)
    tail = max(1, config.curve_points // 10)
    rows, curves = [], []
    for j in range(width * len(conditions)):
        c = conditions[j // width]
        boring = _curve(out["td_boring"][j], config.curve_points)
        interesting = _curve(out["td_interesting"][j], config.curve_points)
        score = float(out["score"][j])
        numbers = tuple(float(x) for x in noise[j]) + (0.0,) * (5 - len(noise[j]))
        by_action = _by_action(out, j)
        rows.append(
            {
                "seed": int(seeds[j % width]),
                "variant": c.variant,
                "amount": c.amount,
                "score": score,
                "success": bool(score > 0.5),
                "n_success": int(score > 0.5),
                "n_runs": 1,
                "td_boring_final": _nanmean(boring[-tail:]),
                "td_interesting_final": _nanmean(interesting[-tail:]),
                "interesting_share_final": float(out["interesting_share"][j]),
                **asrn_fields(
                    numbers,
                    bool(out["asrn_calibrated"][j]),
                    int(out["asrn_noised"][j]),
                    float(out["asrn_noise_var_sum"][j]),
                ),
                "reward_scale": 1.0,
                "noise_asrn_scale": numbers[0],
                "noise_uniform_sigma": numbers[1],
                "noise_always_sigma": numbers[2],
                "noise_inverted": numbers[3],
                "noise_marked_only": numbers[4],
                **by_action,
            }
        )
        curves.append(np.stack([boring, interesting]))
    return rows, np.array(curves, dtype=np.float64).reshape(len(rows), 2, config.curve_points)


def run_chunk(
    program: Program,
    config: JaxConsultantConfig,
    conditions: list[Condition],
    seeds: np.ndarray,
    matched: float | dict[str, Any] | None,
) -> tuple[list[dict[str, Any]], np.ndarray]:
    """Train every condition of ``conditions`` on every seed of ``seeds`` (no padding: the program's
    batch is ``len(conditions) * len(seeds)``); returns :func:`chunk_rows`. ``matched``: what
    :meth:`~.config.Condition.noise` takes (uniform-matched's sigma, or the matched-sigma record)."""
    seeds = np.asarray(seeds, dtype=np.int64)
    numbers = [c.noise(config, matched) for c in conditions]
    noise = np.repeat(np.array(numbers, dtype=np.float32), len(seeds), axis=0)
    out = program.run(np.tile(seeds, len(conditions)), noise)
    return chunk_rows(out, config, conditions, seeds, noise)


def _by_action(out: dict[str, np.ndarray], j: int) -> dict[str, Any]:
    """Where run ``j``'s noise went: learned transitions and noise RMS per choice (nan: none learned)."""
    if "learned_by_action" not in out:  # an engine that does not log it
        return {
            k: math.nan for k in ("learned_boring", "learned_interesting", "noise_rms_boring", "noise_rms_interesting")
        }
    learned, sq = np.asarray(out["learned_by_action"][j]), np.asarray(out["noise_sq_by_action"][j], dtype=np.float64)
    row: dict[str, Any] = {}
    for name, a in (("boring", BORING), ("interesting", INTERESTING)):
        row[f"learned_{name}"] = int(learned[a])
        row[f"noise_rms_{name}"] = math.sqrt(sq[a] / learned[a]) if learned[a] else math.nan
    return row


def _curve(x: Any, points: int) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size != points:
        raise ValueError(f"the engine returned a TD curve of {a.size} points, expected {points}")
    return a


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def _as_dict(obj: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(obj):
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if hasattr(obj, "_asdict"):
        return dict(obj._asdict())
    return dict(vars(obj))


def _plain(value: Any) -> Any:
    """JSON-able data from a config (numpy and jax scalars to Python numbers, tuples to lists)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    arr = np.asarray(value)
    return arr.item() if arr.ndim == 0 else arr.tolist()


__all__ = ["CODE_MODULES", "PPO_SLICE", "Engine", "JaxEngine", "Program", "chunk_rows", "require_jax", "run_chunk"]
