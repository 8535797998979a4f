"""The suite's plain learners (condition ``none``) trained by Stable-Baselines3 itself, to cross-check
the JAX engine at the same settings.

:func:`run_sb3` trains SB3's DQN or PPO on the Gymnasium environment of the task's id (the classic
tasks: ``CartPole-v1``, ``Acrobot-v1``, ``MountainCar-v0``) with the task's hyper-parameters and
budget from :data:`asrn.experiments.suite.tasks.TASKS`, then scores the final policy as the suite
does: the mean return of ``eval_episodes`` deterministic episodes (DQN: argmax Q; PPO: the argmax
of its logits), each from its own seeded reset. :func:`cross_check` compares those returns with the
JAX engine's rows of the same (task, algorithm) and :func:`cross_markdown` prints the table.

The settings are the JAX agent's config as the suite builds it (:func:`settings`): the JAX config's
defaults (:data:`JAX_DEFAULTS`, tested against the dataclasses) overlaid with the task's row, each
mapped to its SB3 argument:

- ``net_width`` / ``net_depth`` (or ``net_arch``) -> ``policy_kwargs["net_arch"]``: DQN's Q-network
  ``[w] * d``, PPO's separate ``dict(pi=[w] * d, vf=[w] * d)``; PPO's ``activation`` ->
  ``activation_fn`` (``nn.Tanh``, SB3's default, or ``nn.ReLU``);
- DQN: ``train_freq`` -> ``(train_freq, "step")``, ``gradient_steps`` as is (``-1``: as many as
  the rollout's steps), ``tau=1`` (a hard target copy), one environment;
- PPO: ``n_envs`` -> a ``DummyVecEnv`` of that many Monitor-wrapped environments (seeded by SB3:
  ``seed + i``); ``normalize=True`` -> ``VecNormalize`` of observations and rewards with the
  algorithm's ``gamma`` (as the zoo builds it), its statistics frozen for the evaluation;
  ``*_schedule="linear"`` -> :class:`Linear`, SB3's callable of ``progress_remaining``
  (the zoo's ``lin_X``);
- the budget -> ``learn(total_timesteps=budget)``; every other field the SB3 argument of its name.

What is the same in the two engines (read from :mod:`asrn.jax.dqn`, :mod:`asrn.jax.ppo` and
:mod:`asrn.jax._nets` against SB3 2.x):

- the networks and their initialisation: DQN's ReLU MLP as torch's ``nn.Linear`` (uniform in
  ``+-1/sqrt(fan_in)``, weights and biases); PPO's separate tanh MLPs with SB3's orthogonal init
  (gain ``sqrt 2`` hidden, 0.01 policy head, 1 value head, zero biases);
- the optimiser: Adam after a global-norm gradient clip (DQN ``max_grad_norm`` 10, Adam eps
  1e-8, torch's default; PPO eps 1e-5, as SB3's ``ActorCriticPolicy`` sets it);
- DQN: Huber (smooth L1) loss; uniform replay from the filled part of the buffer; random actions
  while ``num_timesteps < learning_starts``; epsilon linear over ``exploration_fraction`` of the
  run; training after a rollout once ``num_timesteps > learning_starts``; a time-limit truncation
  bootstraps from the last observation (SB3's ``handle_timeout_termination``); the target copied
  every ``target_update_interval`` env steps: SB3 copies in ``_on_step`` during the rollout, the
  JAX engine at the rollout's end, but no gradient step falls between, so it is the same copy;
- PPO: GAE(lambda) with the truncation bootstrap ``r + gamma V(s_final)`` folded into the reward;
  advantages normalised per minibatch (``std`` with ``ddof=1``, as torch); clipped surrogate, value
  MSE without clipping, entropy; the learning rate and clip range set once per rollout from
  ``progress_remaining = 1 - steps done / steps``; ``VecNormalize``'s updates (the reset
  observations enter the statistics, rewards divided by the running discounted return's std,
  both clipped at 10, eps 1e-8, ``RunningMeanStd`` from count 1e-4);
- the evaluation: deterministic actions, PPO's observations normalised by the frozen statistics,
  on the task without noise.

What differs:

- the environments: Gymnasium's CartPole, Acrobot and MountainCar here, gymnax's JAX ports there
  (the same dynamics, time limits 500 / 500 / 200 and start distributions; gymnax computes in
  float32, Gymnasium's Acrobot integrates in float64);
- every random stream (numpy, torch and the environments' seeds here, ``jax.random`` keys there),
  so seed ``k`` of one engine is not seed ``k`` of the other: the comparison is unpaired;
- the budget: SB3 runs whole rollouts, so a budget that is not a multiple of ``train_freq`` (DQN)
  or ``n_envs * n_steps`` (PPO) is overshot to the next multiple (``steps`` in each result), and
  the last rollout's ``progress_remaining`` (hence a linear learning rate and clip range) is then
  slightly below 0; the JAX configs take only whole multiples;
- DQN's first action: SB3's ``exploration_rate`` is 0 until its first ``_on_step``, so with
  ``learning_starts=0`` (Acrobot) its first action is greedy, the JAX engine's is drawn with
  epsilon 1;
- the order of a PPO rollout's transitions (SB3 flattens env-major, JAX time-major) before the
  shuffle into minibatches, and floating point (torch and XLA kernels).

The training return is the mean return of every training episode that ended (SB3's ``Monitor``
below any ``VecNormalize``: the environment's own rewards), as the JAX engine's
``mean_episode_return``.

Command (resumable: one JSON file per (task, algorithm, seed), written atomically as it finishes;
a rerun computes only the missing ones)::

    python -m asrn.experiments.suite.sb3_check --tasks CartPole-v1 Acrobot-v1 --algo dqn ppo \\
        --seeds 10 --out DIR [--workers N] [--smoke] [--compare JAX_DIR/runs.csv]

writes ``DIR/runs/<task>/<algo>/seed-<k>.json`` and ``DIR/runs.csv`` (task, group, algo, variant,
seed, final_return, train_return, engine, seconds, steps); with ``--compare`` also
``DIR/cross_check.json`` and ``DIR/cross_check.md`` against the JAX engine's ``runs.csv``.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import importlib.metadata as metadata
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from asrn._io import OutputDir, UsageError, locked_dir, read_json
from asrn._validate import check_int
from asrn.experiments.suite import tasks as table

FORMAT = "asrn-suite-sb3"
FORMAT_VERSION = 1
ENGINE = "sb3"
EVAL_STREAM = 0xE7A1
"""Mixed with a run's seed into the seeds of its evaluation episodes' resets."""
DEFAULT_TASKS = ("CartPole-v1", "Acrobot-v1")
COLUMNS = (
    "task",
    "group",
    "algo",
    "variant",
    "seed",
    "final_return",
    "train_return",
    "engine",
    "seconds",
    "steps",
)
N_RESAMPLES = 10000

JAX_DEFAULTS: dict[str, dict[str, Any]] = {
    "dqn": dict(
        learning_rate=1e-3,
        buffer_size=2000,
        learning_starts=500,
        batch_size=32,
        train_freq=4,
        gradient_steps=1,
        target_update_interval=250,
        exploration_fraction=0.5,
        exploration_initial_eps=1.0,
        exploration_final_eps=0.02,
        gamma=0.9,
        max_grad_norm=10.0,
        net_width=64,
        net_depth=2,
        net_arch=None,
        torso="auto",
    ),
    "ppo": dict(
        learning_rate=3e-4,
        learning_rate_schedule="constant",
        n_steps=256,
        n_envs=1,
        batch_size=64,
        n_epochs=10,
        gamma=0.9,
        gae_lambda=0.95,
        clip_range=0.2,
        clip_range_schedule="constant",
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        normalize_advantage=True,
        normalize=False,
        net_width=64,
        net_depth=2,
        net_arch=None,
        activation="tanh",
        torso="auto",
    ),
}
"""The defaults of :class:`asrn.jax.dqn.DQNConfig` and :class:`asrn.jax.ppo.PPOConfig` for every
field that decides training here (a test compares them with the dataclasses)."""

JAX_ONLY = {
    "dqn": ("steps", "curve_points", "noise_timing", "loss", "marked_action"),
    "ppo": ("steps", "curve_points"),
}
"""Fields of the JAX configs with no SB3 counterpart: the budget (passed to ``learn``), the logs'
resolution, when ASRN draws its noise and the action a marked-only condition noises (no ASRN
here), and DQN's TD loss (SB3's DQN has only the Huber loss, the JAX default; the suite's tasks
keep it)."""

SMOKE = {
    "dqn": dict(steps=600, learning_starts=100, buffer_size=1000, batch_size=16, net_width=16, net_depth=1),
    "ppo": dict(n_epochs=2, net_width=16, net_depth=1),
}
"""What ``--smoke`` changes: a tiny network and a budget of a few hundred steps, the same code path."""


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------


def _task(task_id: str) -> table.Task:
    if task_id not in table.TASKS:
        import difflib

        close = difflib.get_close_matches(task_id, list(table.TASKS), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise UsageError(f"unknown task {task_id!r}{hint}")
    task = table.TASKS[task_id]
    if task.group != "classic":
        classic = ", ".join(t.id for t in table.TASKS.values() if t.group == "classic")
        raise UsageError(
            f"task {task_id!r} has no Gymnasium environment of that id; the SB3 cross-check runs {classic}"
        )
    return task


def settings(task_id: str, algo: str, smoke: bool = False) -> dict[str, Any]:
    """The JAX agent's settings for ``task_id`` and ``algo``: its config's defaults, the task's
    hyper-parameters over them, ``steps`` the task's budget (tiny with ``smoke``)."""
    task = _task(task_id)
    if algo not in JAX_DEFAULTS:
        raise UsageError(f"--algo {algo!r}: the cross-check runs {', '.join(JAX_DEFAULTS)}")
    hyper = dict(task.hyper[algo])
    if hyper.get("loss", "huber") != "huber":
        raise ValueError(f"task {task_id} ({algo}): loss {hyper['loss']!r}; SB3's DQN has only the Huber loss")
    unknown = sorted(set(hyper) - set(JAX_DEFAULTS[algo]) - set(JAX_ONLY[algo]))
    if unknown:
        raise ValueError(f"task {task_id} ({algo}): no SB3 argument for {', '.join(unknown)}")
    out: dict[str, Any] = {**JAX_DEFAULTS[algo], **hyper, "steps": int(task.budget[algo])}
    for name in JAX_ONLY[algo]:
        if name != "steps":
            out.pop(name, None)
    if out["torso"] not in ("auto", "mlp"):
        raise ValueError(f"task {task_id} ({algo}): torso {out['torso']!r}; SB3's MlpPolicy is an MLP")
    if smoke:
        out.update(_smoke(algo, out))
    return out


def _smoke(algo: str, s: dict[str, Any]) -> dict[str, Any]:
    out = dict(SMOKE[algo])
    out["net_arch"] = None
    if algo == "dqn":
        out["train_freq"] = min(int(s["train_freq"]), 16)
        out["target_update_interval"] = min(int(s["target_update_interval"]), 100)
        if int(s["gradient_steps"]) > 1:
            out["gradient_steps"] = 2
        out["learning_starts"] = min(int(s["learning_starts"]), out["learning_starts"])
    else:
        n_envs, n_steps = min(int(s["n_envs"]), 4), min(int(s["n_steps"]), 32)
        out.update(n_envs=n_envs, n_steps=n_steps, batch_size=max(2, n_envs * n_steps // 4))
        out["steps"] = 4 * n_envs * n_steps
    return out


def hidden(s: Mapping[str, Any]) -> list[int]:
    """The hidden widths: ``net_arch``, else ``net_depth`` layers of ``net_width``."""
    if s.get("net_arch") is not None:
        return [int(w) for w in s["net_arch"]]
    return [int(s["net_width"])] * int(s["net_depth"])


class Linear:
    """SB3's schedule ``value * progress_remaining`` (the zoo's ``lin_X``): from ``value`` at the
    start of training to 0 at its end."""

    def __init__(self, value: float):
        self.value = float(value)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.value

    def __repr__(self) -> str:
        return f"Linear({self.value!r})"


def _schedule(value: float, kind: str) -> Any:
    if kind == "constant":
        return float(value)
    if kind == "linear":
        return Linear(value)
    raise ValueError(f"unknown schedule {kind!r} (constant or linear)")


def sb3_kwargs(algo: str, s: Mapping[str, Any]) -> dict[str, Any]:
    """The SB3 constructor's arguments for the settings ``s`` (without the env, policy and seed)."""
    if algo == "dqn":
        return dict(
            learning_rate=float(s["learning_rate"]),
            buffer_size=int(s["buffer_size"]),
            learning_starts=int(s["learning_starts"]),
            batch_size=int(s["batch_size"]),
            tau=1.0,
            gamma=float(s["gamma"]),
            train_freq=(int(s["train_freq"]), "step"),
            gradient_steps=int(s["gradient_steps"]),
            target_update_interval=int(s["target_update_interval"]),
            exploration_fraction=float(s["exploration_fraction"]),
            exploration_initial_eps=float(s["exploration_initial_eps"]),
            exploration_final_eps=float(s["exploration_final_eps"]),
            max_grad_norm=float(s["max_grad_norm"]),
            policy_kwargs=dict(net_arch=hidden(s)),
        )
    import torch.nn as nn

    activation = {"tanh": nn.Tanh, "relu": nn.ReLU}[s["activation"]]
    widths = hidden(s)
    return dict(
        learning_rate=_schedule(s["learning_rate"], s["learning_rate_schedule"]),
        n_steps=int(s["n_steps"]),
        batch_size=int(s["batch_size"]),
        n_epochs=int(s["n_epochs"]),
        gamma=float(s["gamma"]),
        gae_lambda=float(s["gae_lambda"]),
        clip_range=_schedule(s["clip_range"], s["clip_range_schedule"]),
        normalize_advantage=bool(s["normalize_advantage"]),
        ent_coef=float(s["ent_coef"]),
        vf_coef=float(s["vf_coef"]),
        max_grad_norm=float(s["max_grad_norm"]),
        policy_kwargs=dict(net_arch=dict(pi=list(widths), vf=list(widths)), activation_fn=activation),
    )


# --------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------


def build_model(task_id: str, algo: str, seed: int, smoke: bool = False) -> tuple[Any, dict[str, Any]]:
    """SB3's model for one run, untrained, and its settings (:func:`settings`)."""
    import gymnasium as gym
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    seed = check_int("seed", seed, minimum=0)
    s = settings(task_id, algo, smoke)
    env_id = table.TASKS[task_id].env
    n_envs = int(s["n_envs"]) if algo == "ppo" else 1
    venv: Any = DummyVecEnv([lambda: Monitor(gym.make(env_id)) for _ in range(n_envs)])
    if algo == "ppo" and s["normalize"]:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=float(s["gamma"]))
    cls = DQN if algo == "dqn" else PPO
    model = cls("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **sb3_kwargs(algo, s))
    return model, s


def monitors(model: Any) -> list[Any]:
    """The ``Monitor`` of each of the model's training environments."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    venv = model.get_env()
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return list(venv.envs)


def eval_seeds(seed: int, episodes: int) -> list[int]:
    """The reset seeds of a run's evaluation episodes (from the run's seed and :data:`EVAL_STREAM`)."""
    return [int(x) for x in np.random.SeedSequence([EVAL_STREAM, int(seed)]).generate_state(episodes)]


def evaluate(model: Any, env_id: str, seeds: Sequence[int]) -> np.ndarray:
    """The returns of the model's deterministic policy, one episode per reset seed; observations are
    normalised by the model's ``VecNormalize`` statistics, frozen, when it has one."""
    import gymnasium as gym

    norm = model.get_vec_normalize_env()
    if norm is not None:
        norm.training = False  # frozen: evaluation observations do not move the statistics
    env = gym.make(env_id)
    returns = []
    try:
        for s in seeds:
            obs, _ = env.reset(seed=int(s))
            total, done = 0.0, False
            while not done:
                x = norm.normalize_obs(obs) if norm is not None else obs
                action, _ = model.predict(x, deterministic=True)
                obs, reward, terminated, truncated, _ = env.step(int(action))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return np.asarray(returns, dtype=np.float64)


def _versions() -> dict[str, str | None]:
    out = {}
    for dist in ("stable-baselines3", "torch", "gymnasium", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def run_sb3(task_id: str, algo: str, seed: int, eval_episodes: int = table.EVAL_EPISODES, smoke: bool = False) -> dict:
    """Train SB3's ``algo`` on ``task_id`` with seed ``seed`` (one torch thread) and score it.

    Returns the suite's row (task, group, algo, variant ``"none"``, seed, final_return: the mean
    over ``eval_episodes`` deterministic episodes, train_return: the mean return of the training
    episodes, engine ``"sb3"``, seconds: the whole run's wall time) with ``steps`` (the env steps
    SB3 took), ``train_seconds``, ``train_episodes``, ``eval_returns`` and the ``settings``.
    """
    import torch

    torch.set_num_threads(1)
    eval_episodes = check_int("eval_episodes", eval_episodes, minimum=1)
    t0 = time.perf_counter()
    model, s = build_model(task_id, algo, seed, smoke)
    t1 = time.perf_counter()
    model.learn(total_timesteps=int(s["steps"]))
    train_seconds = time.perf_counter() - t1
    episodes = [float(r) for m in monitors(model) for r in m.get_episode_rewards()]
    task = table.TASKS[task_id]
    returns = evaluate(model, task.env, eval_seeds(seed, eval_episodes))
    model.get_env().close()
    return {
        "task": task.id,
        "group": task.group,
        "algo": algo,
        "variant": "none",
        "seed": int(seed),
        "final_return": float(returns.mean()),
        "train_return": float(np.mean(episodes)) if episodes else math.nan,
        "engine": ENGINE,
        "seconds": time.perf_counter() - t0,
        "steps": int(model.num_timesteps),
        "train_seconds": train_seconds,
        "train_episodes": len(episodes),
        "eval_returns": returns.tolist(),
        "settings": _plain(s),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


# --------------------------------------------------------------------------------------------
# Many runs, resumable
# --------------------------------------------------------------------------------------------


def run_name(task_id: str, algo: str, seed: int) -> str:
    return f"runs/{task_id}/{algo}/seed-{seed:04d}.json"


def run_spec(task_id: str, algo: str, seed: int, eval_episodes: int, smoke: bool) -> dict[str, Any]:
    """What decides a run's numbers (a file holding another spec is not this run)."""
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "task": task_id,
        "algo": algo,
        "seed": int(seed),
        "eval_episodes": int(eval_episodes),
        "smoke": bool(smoke),
        "settings": _plain(settings(task_id, algo, smoke)),
    }


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _read_run(outdir: OutputDir, name: str, digest: str) -> dict[str, Any] | None:
    path = outdir.path / name
    if not path.is_file():
        return None
    if not outdir.owned(name):
        raise UsageError(f"{os.fspath(path)!r} was not written by asrn (or changed since); move it away and rerun")
    record = read_json(path, "SB3 run")
    if not isinstance(record, dict) or record.get("digest") != digest or not isinstance(record.get("row"), dict):
        if outdir.force:
            return None
        raise UsageError(f"{os.fspath(path)!r} holds a run with other settings; pass --force to recompute it")
    return record


def _worker_init() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"


def _job(task_id: str, algo: str, seed: int, eval_episodes: int, smoke: bool) -> dict[str, Any]:
    return run_sb3(task_id, algo, seed, eval_episodes, smoke)


def _eta(left: list[tuple[str, str, int]], done: dict[tuple[str, str], list[float]], workers: int) -> str:
    if not left:
        return "done"
    per_step = [t / s for k, v in done.items() for t, s in v]
    if not per_step:
        return "time left unknown yet"
    total = 0.0
    for task_id, algo, steps in left:
        seen = done.get((task_id, algo))
        total += np.mean([t for t, _ in seen]) if seen else np.mean(per_step) * steps
    minutes = total / max(1, min(workers, len(left))) / 60
    return f"about {minutes:.0f} min left" if minutes >= 1 else "under a minute left"


def run_many(
    outdir: OutputDir,
    task_ids: Sequence[str],
    algos: Sequence[str],
    seeds: Sequence[int],
    workers: int = 1,
    eval_episodes: int = table.EVAL_EPISODES,
    smoke: bool = False,
    progress: bool = True,
) -> tuple[list[dict[str, Any]], int]:
    """Every (task, algo, seed) into ``outdir``, the finished ones read back; returns the rows in
    (task, algo, seed) order and how many runs this call computed. ``workers > 1``: a spawned
    process pool, one torch thread each; the driver alone writes."""
    workers = check_int("--workers", workers, minimum=1)
    jobs = [(t, a, int(k)) for t in task_ids for a in algos for k in seeds]
    digests = {j: _digest(run_spec(*j, eval_episodes, smoke)) for j in jobs}  # refusals before any run
    rows: dict[tuple[str, str, int], dict[str, Any]] = {}
    todo = []
    for job in jobs:
        record = _read_run(outdir, run_name(*job), digests[job])
        if record is None:
            todo.append(job)
        else:
            rows[job] = record["row"]
    if progress and jobs:
        print(f"{len(jobs) - len(todo)} of {len(jobs)} runs found in {os.fspath(outdir.path)}; {len(todo)} to run")
    timings: dict[tuple[str, str], list[tuple[float, int]]] = {}
    left = {j: int(settings(j[0], j[1], smoke)["steps"]) for j in todo}

    def finished(job: tuple[str, str, int], row: dict[str, Any]) -> None:
        spec = run_spec(*job, eval_episodes, smoke)
        outdir.write_json(run_name(*job), {"digest": digests[job], "spec": spec, "row": row, "versions": _versions()})
        rows[job] = row
        left.pop(job, None)
        timings.setdefault(job[:2], []).append((float(row["seconds"]), int(row["steps"])))
        if progress:
            n = len(jobs) - len(left)
            eta = _eta([(t, a, s) for (t, a, _), s in left.items()], timings, workers)
            print(
                f"[{n}/{len(jobs)}] {job[0]} {job[1]} seed {job[2]}: final {row['final_return']:.1f}, "
                f"train {row['train_return']:.1f}, {row['seconds']:.0f} s; {eta}",
                flush=True,
            )

    if workers == 1 or len(todo) <= 1:
        for job in todo:
            finished(job, _job(*job, eval_episodes, smoke))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx, initializer=_worker_init) as pool:
            futures = {pool.submit(_job, *job, eval_episodes, smoke): job for job in todo}
            try:
                for future in as_completed(futures):
                    finished(futures[future], future.result())
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    return [rows[j] for j in jobs], len(todo)


def write_runs_csv(outdir: OutputDir, rows: Iterable[Mapping[str, Any]]) -> None:
    """``DIR/runs.csv`` from the rows (a runs.csv an earlier call wrote is replaced)."""
    if (outdir.path / "runs.csv").exists():
        outdir.remove("runs.csv")  # refused, naming it, when asrn did not write it
    outdir.write_csv("runs.csv", [{k: r[k] for k in COLUMNS} for r in rows], COLUMNS)


# --------------------------------------------------------------------------------------------
# The cross-check
# --------------------------------------------------------------------------------------------


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a ``runs.csv`` (either engine's)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _returns(rows: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str], np.ndarray]:
    """Final returns per (task, algo), condition ``none`` only (rows without a variant count as none)."""
    out: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        if str(r.get("variant", "none")) != "none":
            continue
        x = float(r["final_return"])
        if math.isfinite(x):
            out.setdefault((str(r["task"]), str(r["algo"])), []).append(x)
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def unpaired_difference(x: np.ndarray, y: np.ndarray, n_resamples: int = N_RESAMPLES, seed: int = 0) -> dict:
    """``mean(x) - mean(y)`` with a percentile bootstrap 95% interval that resamples ``x`` and ``y``
    independently (two sets of different runs)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.size == 0 or y.size == 0:
        raise ValueError("unpaired_difference needs runs on both sides")
    rng = np.random.default_rng(seed)
    mx = x[rng.integers(0, x.size, (n_resamples, x.size))].mean(axis=1)
    my = y[rng.integers(0, y.size, (n_resamples, y.size))].mean(axis=1)
    d = mx - my
    low, high = np.quantile(d, [0.025, 0.975])
    return {"value": float(x.mean() - y.mean()), "low": float(low), "high": float(high), "method": "bootstrap-unpaired"}


def _side(x: np.ndarray, n_resamples: int, seed: int) -> dict[str, Any]:
    from asrn import stats

    mean = stats.bootstrap_ci(x, np.mean, n_resamples=n_resamples, seed=seed)
    return {"seeds": int(x.size), "mean": mean.value, "low": mean.low, "high": mean.high, "iqm": float(stats.iqm(x))}


def cross_check(
    jax_rows: Iterable[Mapping[str, Any]],
    sb3_rows: Iterable[Mapping[str, Any]],
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Per (task, algo) with runs of both engines (condition ``none``): each engine's mean final
    return with a bootstrap 95% interval, IQM and seeds; the difference of means JAX - SB3 with an
    unpaired bootstrap interval; ``P(JAX > SB3)`` (ties half, :func:`asrn.stats.probability_of_improvement`);
    and a verdict: ``agree`` when the difference's interval holds 0, else ``jax higher`` / ``jax lower``.
    Rows may come from ``runs.csv`` (strings) or from the engines directly."""
    from asrn import stats

    jax, sb3 = _returns(jax_rows), _returns(sb3_rows)
    out = []
    for key in [k for k in jax if k in sb3]:
        x, y = jax[key], sb3[key]
        diff = unpaired_difference(x, y, n_resamples, seed)
        poi = stats.probability_of_improvement(x, y, n_resamples=n_resamples, seed=seed)
        verdict = "agree" if diff["low"] <= 0.0 <= diff["high"] else "jax higher" if diff["low"] > 0 else "jax lower"
        out.append(
            {
                "task": key[0],
                "algo": key[1],
                "jax": _side(x, n_resamples, seed),
                "sb3": _side(y, n_resamples, seed),
                "difference": diff,
                "p_jax_better": {"value": poi.value, "low": poi.low, "high": poi.high},
                "verdict": verdict,
            }
        )
    return out


def cross_markdown(results: Sequence[Mapping[str, Any]]) -> str:
    """The cross-check as a Markdown table."""
    lines = [
        "| task | algo | JAX mean [95%] | JAX IQM | SB3 mean [95%] | SB3 IQM | JAX - SB3 [95%] | P(JAX > SB3) [95%] "
        "| seeds (JAX / SB3) | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        j, s, d, p = r["jax"], r["sb3"], r["difference"], r["p_jax_better"]
        lines.append(
            f"| {r['task']} | {r['algo']} | {j['mean']:.1f} [{j['low']:.1f}, {j['high']:.1f}] | {j['iqm']:.1f} "
            f"| {s['mean']:.1f} [{s['low']:.1f}, {s['high']:.1f}] | {s['iqm']:.1f} "
            f"| {d['value']:+.1f} [{d['low']:+.1f}, {d['high']:+.1f}] "
            f"| {p['value']:.2f} [{p['low']:.2f}, {p['high']:.2f}] "
            f"| {j['seeds']} / {s['seeds']} | {r['verdict']} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m asrn.experiments.suite.sb3_check",
        description=(
            "Train the suite's plain DQN and PPO (condition none) with Stable-Baselines3 itself on the classic "
            "tasks, at the task table's settings; write one JSON file per (task, algo, seed) as it finishes, "
            "then DIR/runs.csv. Rerun the same command to resume. --compare: the cross-check against the JAX "
            "engine's runs.csv (DIR/cross_check.json and cross_check.md)."
        ),
    )
    p.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS), metavar="TASK", help="classic task ids")
    p.add_argument("--algo", nargs="+", default=["dqn", "ppo"], choices=["dqn", "ppo"], help="algorithms")
    p.add_argument("--seeds", type=int, default=10, metavar="N", help="seeds per (task, algo)")
    p.add_argument("--seed-start", type=int, default=0, metavar="S", help="the first seed: seeds S .. S+N-1")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (an interrupted call resumes from it)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (one torch thread each)")
    p.add_argument("--eval-episodes", type=int, default=None, metavar="E", help="evaluation episodes (32; 4 smoke)")
    p.add_argument("--smoke", action="store_true", help="a few hundred steps, tiny networks: its numbers mean nothing")
    p.add_argument("--force", action="store_true", help="recompute runs whose files hold other settings")
    p.add_argument("--compare", metavar="CSV", help="the JAX engine's runs.csv to cross-check against")
    p.add_argument("--no-progress", action="store_true", help="no progress lines")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return _main(args)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def _main(args: argparse.Namespace) -> int:
    episodes = args.eval_episodes if args.eval_episodes is not None else (4 if args.smoke else table.EVAL_EPISODES)
    task_ids, algos = list(dict.fromkeys(args.tasks)), list(dict.fromkeys(args.algo))
    try:  # every refusal before anything runs
        seeds = check_int("--seeds", args.seeds, minimum=1)
        start = check_int("--seed-start", args.seed_start, minimum=0)
        workers = check_int("--workers", args.workers, minimum=1)
        episodes = check_int("--eval-episodes", episodes, minimum=1)
        for t in task_ids:
            for a in algos:
                settings(t, a, args.smoke)
    except ValueError as err:
        raise UsageError(str(err)) from None
    jax_rows = None
    if args.compare:
        try:
            jax_rows = read_rows(args.compare)
        except OSError as err:
            raise UsageError(f"--compare {args.compare!r}: {err.strerror or err}") from None
    outdir = OutputDir(args.out, force=args.force)
    with locked_dir(outdir.path, command="asrn.experiments.suite.sb3_check"):
        rows, computed = run_many(
            outdir, task_ids, algos, range(start, start + seeds), workers, episodes, args.smoke, not args.no_progress
        )
        write_runs_csv(outdir, rows)
        written = ["runs.csv"]
        if jax_rows is not None:
            results = cross_check(jax_rows, rows)
            for name in ("cross_check.json", "cross_check.md"):
                if (outdir.path / name).exists():
                    outdir.remove(name)
            outdir.write_json("cross_check.json", results, allow_nan=False)
            outdir.write_text("cross_check.md", cross_markdown(results))
            written += ["cross_check.json", "cross_check.md"]
    print(f"{computed} runs computed; wrote {', '.join(os.fspath(outdir.path / n) for n in written)}")
    return 0


__all__ = [
    "COLUMNS",
    "JAX_DEFAULTS",
    "Linear",
    "build_model",
    "cross_check",
    "cross_markdown",
    "eval_seeds",
    "evaluate",
    "main",
    "monitors",
    "read_rows",
    "run_many",
    "run_sb3",
    "sb3_kwargs",
    "settings",
    "unpaired_difference",
    "write_runs_csv",
]

if __name__ == "__main__":
    sys.exit(main())
