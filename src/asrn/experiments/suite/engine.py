"""The suite on the JAX engine: a task's environment, its agent's config, and the compiled program
that trains a batch of seeds under one condition and scores them.

A program is compiled once per (task, algorithm, batch width) and reused for every condition and
every chunk of seeds: the condition is data (:class:`asrn.jax.scheme.NoiseParams`), so none, asrn
and uniform-matched share one compile. Per run it returns the final greedy policy's mean return
over ``eval_episodes`` episodes of the task without its reward wrapper, the mean return of the
training episodes (over the run's stretches), the training curve, and what ASRN did.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from typing import Any

import numpy as np

from asrn.experiments.suite.tasks import Task

N_BINS = 10
"""ASRN's bins (the paper's 10)."""
EVAL_STREAM = 0xE7A1
RANDOM_STREAM = 0x5A4D
SMOKE = {
    "dqn": dict(
        steps=1200, learning_starts=200, buffer_size=1000, batch_size=16, net_width=16, net_depth=1, curve_points=6
    ),
    "ppo": dict(n_epochs=2, net_width=16, net_depth=1, curve_points=6),
}
"""What ``--smoke`` changes: a tiny network and budget, the same code path."""


def build_env(task: Task, wrapped: bool = True) -> tuple[Any, Any]:
    """``(env, env_params)`` of ``task``, with its reward wrapper when ``wrapped``."""
    if task.env == "asrn/DeepBandit":
        from asrn.jax.envs import DeepBandit

        env = DeepBandit(**dict(task.env_kwargs))
        params = env.default_params
    else:
        import gymnax

        env, params = gymnax.make(task.env, **dict(task.env_kwargs))
    if task.env_params:
        params = params.replace(**dict(task.env_params))
    if task.end_is_terminal:
        from asrn.jax.wrappers import EndIsTerminal

        env = EndIsTerminal(env)
    if wrapped and task.wrapper is not None:
        from asrn.jax.wrappers import RewardNoise, RewardScale

        kind, value = task.wrapper
        env = RewardNoise(env, value) if kind == "noise" else RewardScale(env, value)
    return env, params


def agent_module(algo: str) -> Any:
    return importlib.import_module(f"asrn.jax.{algo}")


def agent_config(task: Task, algo: str, smoke: bool = False, curve_points: int = 20) -> Any:
    """The agent's config: the task's hyper-parameters and budget (a field the agent lacks is refused)."""
    module = agent_module(algo)
    cls = module.DQNConfig if algo == "dqn" else module.PPOConfig
    names = {f.name for f in dataclasses.fields(cls)}
    wanted: dict[str, Any] = {**dict(task.hyper[algo]), "steps": int(task.budget[algo]), "curve_points": curve_points}
    if smoke:
        wanted.update(_smoke(algo, wanted, cls))
    wanted["steps"] = whole_budget(algo, wanted, cls)
    missing = sorted(k for k in wanted if k not in names)
    if missing:
        raise ValueError(f"task {task.id} ({algo}): {cls.__name__} has no field for {', '.join(missing)}")
    return cls(**wanted)


def whole_budget(algo: str, wanted: dict[str, Any], cls: type) -> int:
    """The budget rounded up to whole blocks (DQN: ``train_freq`` steps; PPO: a rollout of
    ``n_envs * n_steps``), as SB3 ends a run with the block under way when it reaches its budget."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    if algo == "dqn":
        unit = int(wanted.get("train_freq", defaults["train_freq"]))
    else:
        unit = int(wanted.get("n_envs", defaults.get("n_envs", 1))) * int(wanted.get("n_steps", defaults["n_steps"]))
    steps = int(wanted["steps"])
    return -(-steps // unit) * unit


def _smoke(algo: str, wanted: dict[str, Any], cls: type) -> dict[str, Any]:
    out = dict(SMOKE[algo])
    if algo == "dqn":
        tf = min(int(wanted.get("train_freq", 4)), 16)
        out["train_freq"] = tf
        out["steps"] = out["steps"] // tf * tf
        out["target_update_interval"] = min(int(wanted.get("target_update_interval", 250)), 100)
        if int(wanted.get("gradient_steps", 1)) > 1:
            out["gradient_steps"] = 2
        out.pop("net_arch", None)
        wanted.pop("net_arch", None)
    else:
        defaults = {f.name: f.default for f in dataclasses.fields(cls)}
        n_envs = min(int(wanted.get("n_envs", defaults.get("n_envs", 1))), 4)
        n_steps = min(int(wanted.get("n_steps", defaults["n_steps"])), 32)
        if "n_envs" in defaults:
            out["n_envs"] = n_envs
        out["n_steps"] = n_steps
        out["batch_size"] = max(2, n_envs * n_steps // 4)
        out["steps"] = 24 * n_envs * n_steps  # enough learned transitions for ASRN's fit to have spread
    return out


def calibration(agent: Any) -> int:
    """ASRN's K: a tenth of the run's learned transitions (the consultant's rule), at least the bins."""
    return max(int(agent.learned_transitions()) // 10, N_BINS)


class Program:
    """A compiled batch of ``batch`` runs of one task and algorithm (any condition)."""

    def __init__(self, task: Task, algo: str, batch: int, smoke: bool, eval_episodes: int, curve_points: int):
        import jax
        import jax.numpy as jnp

        from asrn.jax import scheme as sch
        from asrn.jax.seeding import seed_keys

        self.batch = batch
        self._jax, self._sch, self._seed_keys = jax, sch, seed_keys
        module = agent_module(algo)
        self.agent = agent_config(task, algo, smoke, curve_points)
        env, params = build_env(task, wrapped=True)
        eval_env, eval_params = build_env(task, wrapped=False)
        self.scheme = sch.SchemeParams(n_bins=N_BINS, calibration=calibration(self.agent))
        options = {"xla_backend_optimization_level": 0} if smoke else None
        self._train = module.make_train(self.agent, env, params, self.scheme, compiler_options=options)
        self.reward_scale = task.wrapper[1] if task.wrapper and task.wrapper[0] == "scale" else 1.0
        from asrn.jax.evaluate import make_evaluate

        self._evaluate = make_evaluate(self.agent, eval_env, eval_params, episodes=eval_episodes)
        self._eval_keys = jax.vmap(lambda k: jax.random.fold_in(k, EVAL_STREAM))
        self._jnp = jnp

    def run(self, seeds: np.ndarray, noise: tuple[float, float, float]) -> dict[str, np.ndarray]:
        """Train ``seeds`` (at most ``batch``; padded with copies of the last, dropped after) under
        the condition ``noise`` = (asrn_scale, uniform_sigma, always_sigma)."""
        seeds = np.asarray(seeds, dtype=np.int64)
        n = len(seeds)
        if not 1 <= n <= self.batch:
            raise ValueError(f"a program of {self.batch} runs got {n} seeds")
        padded = np.concatenate([seeds, np.full(self.batch - n, seeds[-1], dtype=np.int64)])
        keys = self._seed_keys(padded)
        leaves = [self._jnp.full((self.batch,), float(x), self._jnp.float32) for x in noise]
        out = self._train(keys, self._sch.NoiseParams(*leaves))
        final = np.asarray(self._evaluate(out, self._eval_keys(keys)), dtype=np.float64)
        curve = np.asarray(out.episode_returns, dtype=np.float64) / self.reward_scale
        train = np.asarray(out.mean_episode_return, dtype=np.float64) / self.reward_scale
        state = out.scheme
        var_sum = np.asarray(state.noise_sq_sum, dtype=np.float64)
        noised = np.asarray(state.n_noised, dtype=np.int64)
        active = any(float(x) != 0.0 for x in noise)
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.where(noised > 0, np.sqrt(var_sum / np.maximum(noised, 1)), np.nan)
        result = {
            "final_return": final,
            "train_return": train,
            "curve": curve,
            "asrn_calibrated": np.asarray(state.fitted, dtype=bool) & active,
            "asrn_noised": np.where(active, noised, 0),
            "asrn_noise_var_sum": np.where(active, var_sum, 0.0),
            "asrn_noise_rms": np.where(active, rms, np.nan),
        }
        return {k: v[:n] for k, v in result.items()}


def random_return(task: Task, episodes: int, seed: int = 0) -> float:
    """``R_random``: the mean return of a uniformly random policy on the task without its wrapper."""
    import jax

    from asrn.jax import evaluate

    env, params = build_env(task, wrapped=False)
    value = evaluate.random_return(env, params, jax.random.fold_in(jax.random.key(seed), RANDOM_STREAM), episodes)
    if not math.isfinite(value):  # pragma: no cover - an environment bug
        raise ValueError(f"task {task.id}: the random policy's return is not finite")
    return value


__all__ = ["N_BINS", "Program", "agent_config", "build_env", "calibration", "random_return"]
