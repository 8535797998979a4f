"""Speed of the suite's JAX programs (DQN and PPO at the task table's settings) against Stable-Baselines3's.

Prints, on CartPole-v1 and Catch-bsuite, env-steps per second of SB3's DQN and PPO (one torch
thread) and of the suite's JAX training programs for N = 1 and N = 64 seeds in one program, each
JAX program's compile time apart (every rate is measured on the compiled program, after a first
call), the ratios JAX / SB3 per seed (N = 1) and aggregate (N = 64, all seeds' steps), in CPU time
of this process and in wall time, the suite's time so far (the sum of its chunk records'
``meta["seconds"]``, per algorithm), and the load average at the start and at the end (other work
on a shared machine slows every number).

The settings are the suite's: the task's row of :data:`asrn.experiments.suite.tasks.TASKS` built as
:class:`asrn.experiments.suite.engine.Program` builds it (its reward wrapper, ASRN's scheme in the
program, the condition ``none`` as data: one program serves every condition), and for SB3
:func:`asrn.experiments.suite.sb3_check.settings` / ``build_model``, the same settings mapped to
SB3's arguments (on Catch, SB3 trains bsuite's own ``Catch`` through a Gymnasium adapter, its board
flattened; gymnax's port is what the JAX engine steps). Training only: no evaluation on either side.
``--steps`` shortens every budget alike (DQN's ``learning_starts`` keeps its share of the run), and
each budget is rounded up to whole rollouts as the suite rounds it, the same steps for both
engines. XLA runs one thread (the flags of ``bench_jax``, set before jax is imported) and torch one
thread, so that both engines use one core. Its last line:

    speedup: per-seed <x>x, aggregate <y>x

per-seed = JAX N=1 / SB3, aggregate = JAX N=64 (all seeds' steps) / SB3, each the smallest over
the environments and both algorithms, in env-steps per second of this process's CPU time (the
lines above it give each algorithm's, the smaller of its environments', and every ratio in wall
time too).

After each environment's and algorithm's rates, its compute ceiling: the float32 FLOPs of its
training per env step, counted from its config (:func:`config_flops`), the measured rate of one
XLA thread on the largest dense layer at the training batch (:func:`matmul_rate`: ``tanh(x @ W)``
in a jitted ``lax.fori_loop``, about 1 s after a warm-up call), the GFLOP/s each engine achieved
(FLOPs per step times its env-steps/s) as a fraction of that rate, and the largest per-seed
JAX / SB3 ratio the rate allows (the matmul rate over SB3's achieved GFLOP/s: a JAX program running
every dense layer at the measured matmul rate, doing nothing else). The counting rule: a dense
layer ``[m, k] x [k, n]`` is ``2 m k n`` FLOPs (biases, activations, losses, the optimiser, the
replay buffer and the environment are not counted); a backward pass is twice its forward.

- DQN: per gradient step, the online network's forward and backward on the batch
  (``batch_size`` rows) plus the target network's forward on the batch, i.e. four forwards of
  ``batch_size`` rows; the run's gradient steps (``n_updates``: ``gradient_steps`` per block of
  ``train_freq`` env steps, ``-1`` meaning ``train_freq``, none in the blocks before
  ``learning_starts``) spread over its steps; plus one forward of one row per env step (acting,
  counted on every step as the JAX program computes it).
- PPO: per rollout of ``n_envs * n_steps`` transitions, one forward of both networks (the policy's
  MLP to ``n_actions`` logits and the value's MLP to one value, separate) on every transition for
  acting and the values, then ``n_epochs`` passes over the rollout of forward and backward of both:
  ``(1 + 3 n_epochs)`` forwards of both networks per env step (the rollout's last values and the
  truncation bootstraps left out).

The observation's size and the number of actions are the gymnax environment's
(``observation_space(params).shape``, ``num_actions``). A convolutional torso (MinAtar's images)
is not counted: its ceiling is skipped with the reason printed.

    python benchmarks/bench_suite.py                           # the table's budgets (50000 to 100000 steps)
    python benchmarks/bench_suite.py --steps 20000             # shorter (the same steps for every engine)
    python benchmarks/bench_suite.py --steps 2000 --seeds 4    # a quick look (its numbers mean little)
    python benchmarks/bench_suite.py --results DIR             # the suite's time so far from another folder
    python benchmarks/bench_suite.py --cost minatar classic --steps 10000   # what those tasks will cost
    python benchmarks/bench_suite.py --totals docs/results/suite docs/results/suite-minatar  # hours spent

``--cost TASK ...`` (task ids or groups of the table) prints instead, per task and algorithm, the JAX
engine's env-steps/s of CPU time for one chunk's seeds (``--seeds``, default 10 there: the suite's
chunk) at ``--steps``, and the CPU hours the task's row costs at the table's budget for the seeds
the suite runs it at (30; MinAtar 10) under its three conditions: ``seeds x 3 x budget / rate``,
compiles and evaluation left out. No SB3 run.

``--totals DIR ...`` prints only what the runs in those folders cost so far (the sum of the seconds
of their records, the suite's chunks or an SB3 check's runs, per algorithm and folder, and over
them all), and runs nothing.
"""

from __future__ import annotations

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import glob  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from typing import Any, NamedTuple  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from bench_jax import Rate, best_times, load  # noqa: E402  # sets XLA_FLAGS (one XLA thread); nothing above imports jax

ENVS = ("CartPole-v1", "Catch-bsuite")
ALGOS = ("dqn", "ppo")


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------


def task_at(task_id: str, algo: str, steps: int | None = None) -> Any:
    """The task's row, with ``steps`` as ``algo``'s budget when given (DQN's ``learning_starts``
    scaled with it, so that the run learns over the same share of its steps)."""
    from asrn.experiments.suite import sb3_check
    from asrn.experiments.suite.tasks import TASKS

    task = TASKS[task_id]
    if steps is None:
        return task
    hyper = dict(task.hyper[algo])
    if algo == "dqn":
        starts = int(hyper.get("learning_starts", sb3_check.JAX_DEFAULTS["dqn"]["learning_starts"]))
        hyper["learning_starts"] = round(starts * steps / int(task.budget[algo]))
    return dataclasses.replace(task, budget={**task.budget, algo: steps}, hyper={**task.hyper, algo: hyper})


def sb3_settings(task: Any, algo: str, cfg: Any) -> dict[str, Any]:
    """SB3's settings of the JAX config ``cfg``: :func:`sb3_check.settings` of the task (on a task
    it refuses, Catch, its JAX defaults overlaid with the row, as it builds them), at ``cfg``'s
    budget; refused unless every setting is the JAX config's."""
    from asrn.experiments.suite import sb3_check

    if task.group == "classic":
        s = sb3_check.settings(task.id, algo)
    else:
        s = {**sb3_check.JAX_DEFAULTS[algo], **task.hyper[algo]}
        for name in sb3_check.JAX_ONLY[algo]:
            s.pop(name, None)
    s["steps"] = int(cfg.steps)
    if algo == "dqn":
        s["learning_starts"] = int(cfg.learning_starts)
    for name, value in s.items():
        theirs = getattr(cfg, name, value)
        if (tuple(value) if isinstance(value, list) else value) != theirs:
            raise RuntimeError(f"{task.id} ({algo}): SB3's {name}={value!r}, the JAX config's {theirs!r}")
    return s


# --------------------------------------------------------------------------------------------
# Stable-Baselines3
# --------------------------------------------------------------------------------------------


class CatchEnv(gym.Env):
    """bsuite's Catch (``bsuite.environments.catch.Catch``, a dm_env environment) as a Gymnasium
    environment: the board flattened to float32, the ball's arrival at the bottom a termination."""

    def __init__(self, rows: int = 10, columns: int = 5):
        from bsuite.environments.catch import Catch

        self._catch, self._shape = Catch, (rows, columns)
        self._env = Catch(rows, columns)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (rows * columns,), np.float32)
        self.action_space = gym.spaces.Discrete(3)

    @staticmethod
    def _obs(timestep: Any) -> np.ndarray:
        return np.asarray(timestep.observation, dtype=np.float32).reshape(-1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env = self._catch(*self._shape, seed=seed)
        return self._obs(self._env.reset()), {}

    def step(self, action: Any):
        timestep = self._env.step(int(action))
        return self._obs(timestep), float(timestep.reward), bool(timestep.last()), False, {}


def bsuite_missing() -> str | None:
    """Why bsuite's Catch cannot be built here, or ``None`` when it can."""
    try:
        from bsuite.environments import catch  # noqa: F401
    except ImportError as err:
        return f"bsuite's Catch cannot be imported ({err}); pip install bsuite"
    return None


def sb3_model(task: Any, algo: str, s: dict[str, Any]) -> Any:
    """SB3's untrained model of the settings ``s``, seed 0."""
    from asrn.experiments.suite import sb3_check

    if task.group == "classic":
        model, _ = sb3_check.build_model(task.id, algo, 0)
        if algo == "dqn":
            model.learning_starts = int(s["learning_starts"])  # read at every step: a shortened budget's
        return model
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    n_envs = int(s["n_envs"]) if algo == "ppo" else 1
    venv: Any = DummyVecEnv([lambda: Monitor(CatchEnv()) for _ in range(n_envs)])
    if algo == "ppo" and s["normalize"]:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=float(s["gamma"]))
    cls = DQN if algo == "dqn" else PPO
    return cls("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **sb3_check.sb3_kwargs(algo, s))


def sb3_rate(task: Any, algo: str, s: dict[str, Any]) -> Rate:
    """Env-steps/s of SB3's ``algo`` learning ``s["steps"]`` steps, one torch thread."""
    import torch

    torch.set_num_threads(1)
    model = sb3_model(task, algo, s)
    cpu, wall = time.process_time(), time.perf_counter()
    model.learn(total_timesteps=int(s["steps"]))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    steps = int(model.num_timesteps)
    model.get_env().close()
    return Rate(steps / cpu, steps / wall)


# --------------------------------------------------------------------------------------------
# The JAX engine
# --------------------------------------------------------------------------------------------


def jax_config(task: Any, algo: str) -> Any:
    from asrn.experiments.suite import engine

    return engine.agent_config(task, algo)


def jax_program(task: Any, algo: str, n: int) -> tuple[Any, tuple[Any, Any], Rate]:
    """``(compiled training program, its arguments, compile seconds as Rate(cpu, wall))`` of the
    suite's ``algo`` on ``task`` for ``n`` seeds, condition ``none``, called once."""
    import jax

    from asrn.experiments.suite import engine
    from asrn.jax import scheme, seeding

    cfg = jax_config(task, algo)
    env, env_params = engine.build_env(task, wrapped=True)
    sch = scheme.SchemeParams(n_bins=engine.N_BINS, calibration=engine.calibration(cfg))
    train = engine.agent_module(algo).make_train(cfg, env, env_params, sch)
    keys = seeding.seed_keys(np.arange(n))
    noise = scheme.stack_noise_params([scheme.noise_params("none")] * n)
    cpu, wall = time.process_time(), time.perf_counter()
    compiled = train.jitted.lower(keys, noise).compile()
    seconds = Rate(time.process_time() - cpu, time.perf_counter() - wall)
    jax.block_until_ready(compiled(keys, noise))  # a first call: buffers allocated, caches warm
    return compiled, (keys, noise), seconds


def jax_rate(task: Any, algo: str, n: int, repeats: int) -> tuple[Rate, Rate]:
    """``(aggregate env-steps/s, compile seconds)``: the best of ``repeats`` timed calls."""
    import jax

    steps = int(jax_config(task, algo).steps)
    compiled, args, compile_s = jax_program(task, algo, n)
    cpu_best, wall_best = best_times(jax, compiled, args, repeats)
    return Rate(n * steps / cpu_best, n * steps / wall_best), compile_s


# --------------------------------------------------------------------------------------------
# The compute ceiling
# --------------------------------------------------------------------------------------------


class FlopCount(NamedTuple):
    """The float32 FLOPs of a training run's dense layers, per env step (the counting rule of the
    module's docstring)."""

    per_step: float
    """FLOPs per env step, the run's average."""
    forward: int
    """FLOPs of one forward pass of one row (DQN: the Q-network; PPO: the policy and the value together)."""
    batch: int
    """Rows of the training's forward and backward passes (DQN's ``batch_size``, PPO's minibatch)."""
    layer: tuple[int, int]
    """The largest dense layer's ``(k, n)`` (the most ``k * n``; the first of equals)."""
    detail: str
    """How ``per_step`` is made, in words."""


def mlp_layers(n_in: int, hidden: tuple[int, ...], n_out: int) -> list[tuple[int, int]]:
    """The ``(k, n)`` of each dense layer of an MLP from ``n_in`` inputs through ``hidden`` to ``n_out``."""
    widths = [int(n_in), *(int(w) for w in hidden), int(n_out)]
    if min(widths) < 1:
        raise ValueError(f"every width must be >= 1, got {widths}")
    return list(zip(widths[:-1], widths[1:], strict=True))


def dense_flops(m: int, k: int, n: int) -> int:
    """FLOPs of ``[m, k] x [k, n]``: ``2 m k n``."""
    return 2 * int(m) * int(k) * int(n)


def forward_flops(layers: list[tuple[int, int]], rows: int = 1) -> int:
    """FLOPs of one forward pass of ``rows`` rows through the dense ``layers``."""
    return sum(dense_flops(rows, k, n) for k, n in layers)


def _largest(layers: list[tuple[int, int]]) -> tuple[int, int]:
    return max(layers, key=lambda kn: kn[0] * kn[1])


def dqn_flops(
    n_obs: int,
    n_actions: int,
    hidden: tuple[int, ...],
    batch_size: int,
    train_freq: int,
    gradient_steps: int,
    steps: int | None = None,
    learning_starts: int = 0,
) -> FlopCount:
    """DQN's FLOPs per env step: ``n_updates * 4 * F(batch_size) / steps + F(1)``, ``F(m)`` one forward
    of ``m`` rows of the Q-network (online forward + backward, 3 F, and the target's forward, F, per
    gradient step; one forward per env step to act). ``gradient_steps=-1`` is ``train_freq``; with
    ``steps`` the blocks before ``learning_starts`` (``(k + 1) * train_freq <= learning_starts``) make
    none (the config's ``n_updates``), without it every block makes its gradient steps."""
    if gradient_steps == 0 or gradient_steps < -1 or train_freq < 1 or batch_size < 1:
        raise ValueError(
            f"gradient_steps >= 1 or -1, train_freq and batch_size >= 1; got {gradient_steps}, "
            f"{train_freq}, {batch_size}"
        )
    layers = mlp_layers(n_obs, hidden, n_actions)
    grad = int(train_freq) if gradient_steps == -1 else int(gradient_steps)
    if steps is None:
        updates_per_step = grad / int(train_freq)
    else:
        blocks = int(steps) // int(train_freq)
        updates_per_step = (blocks - int(learning_starts) // int(train_freq)) * grad / int(steps)
    update = 4 * forward_flops(layers, batch_size)
    act = forward_flops(layers)
    return FlopCount(
        per_step=updates_per_step * update + act,
        forward=act,
        batch=int(batch_size),
        layer=_largest(layers),
        detail=f"{updates_per_step:.3g} updates/step x {update / 1e6:.3g} MFLOP + act {act / 1e6:.3g} MFLOP",
    )


def ppo_flops(n_obs: int, n_actions: int, hidden: tuple[int, ...], n_epochs: int, batch_size: int) -> FlopCount:
    """PPO's FLOPs per env step: ``(1 + 3 n_epochs) * (F_pi + F_v)``, one-row forwards of the policy's
    MLP (to ``n_actions``) and the value's (to 1): one forward of both per transition to act and
    value it, ``n_epochs`` forward + backward passes of both over the rollout (its minibatches
    together cover it once per epoch, whatever ``batch_size``, which is the passes' rows)."""
    if n_epochs < 1 or batch_size < 1:
        raise ValueError(f"n_epochs and batch_size must be >= 1, got {n_epochs}, {batch_size}")
    pi, vf = mlp_layers(n_obs, hidden, n_actions), mlp_layers(n_obs, hidden, 1)
    both = forward_flops(pi) + forward_flops(vf)
    passes = 1 + 3 * int(n_epochs)
    return FlopCount(
        per_step=float(passes * both),
        forward=both,
        batch=int(batch_size),
        layer=_largest(pi + vf),
        detail=f"1 + 3 x {n_epochs} epochs = {passes} forwards x {both / 1e3:.3g} kFLOP, policy + value",
    )


def config_flops(cfg: Any, algo: str, obs_shape: tuple[int, ...], n_actions: int) -> FlopCount:
    """:func:`dqn_flops` or :func:`ppo_flops` of the agent config ``cfg`` (a ``DQNConfig`` or a
    ``PPOConfig``) for observations of ``obs_shape``; ``ValueError`` for a convolutional torso
    (``torso="conv"``, or ``"auto"`` on an image of rank 3), which is not counted."""
    shape = tuple(int(d) for d in obs_shape)
    torso = cfg.torso if cfg.torso != "auto" else ("conv" if len(shape) == 3 else "mlp")
    if torso != "mlp":
        raise ValueError(f"a convolutional torso (observation {shape}) is not counted, only MLPs")
    n_obs = math.prod(shape)
    if algo == "dqn":
        return dqn_flops(
            n_obs,
            n_actions,
            cfg.hidden,
            cfg.batch_size,
            cfg.train_freq,
            cfg.gradient_steps,
            steps=cfg.steps,
            learning_starts=cfg.learning_starts,
        )
    if algo == "ppo":
        return ppo_flops(n_obs, n_actions, cfg.hidden, cfg.n_epochs, cfg.batch_size)
    raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {algo!r}")


def task_flops(task: Any, algo: str) -> FlopCount:
    """:func:`config_flops` of the task's config, on its gymnax environment as :func:`jax_program` builds it."""
    from asrn.experiments.suite import engine

    env, env_params = engine.build_env(task, wrapped=True)
    shape = tuple(env.observation_space(env_params).shape)
    return config_flops(jax_config(task, algo), algo, shape, int(env.num_actions))


def matmul_rate(m: int, k: int, n: int, seconds: float = 1.0) -> Rate:
    """GFLOP/s (of CPU time, of wall time) of ``x = tanh(x @ W)``, ``x`` f32[m, k], ``W`` f32[k, n],
    in a jitted ``lax.fori_loop`` (for ``k != n`` each iteration is ``tanh(tanh(x @ W) @ W.T)``, two
    products of ``2 m k n``), on this process's XLA threads: a warm-up call, loops doubled until one
    takes 0.1 s, then one of about ``seconds`` timed. Only the products are counted."""
    import jax
    import jax.numpy as jnp

    square = k == n

    @jax.jit
    def loop(x, w, iters):
        def body(_, x):
            y = jnp.tanh(x @ w)
            return y if square else jnp.tanh(y @ w.T)

        return jax.lax.fori_loop(0, iters, body, x)

    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.standard_normal((m, k)), jnp.float32)
    w = jnp.asarray(rng.standard_normal((k, n)) * (2.0 / math.sqrt(k)), jnp.float32)  # gain 2: no decay to 0

    def timed(iters: int) -> Rate:
        cpu, wall = time.process_time(), time.perf_counter()
        jax.block_until_ready(loop(x, w, jnp.int32(iters)))
        return Rate(time.process_time() - cpu, time.perf_counter() - wall)

    timed(1)  # the compile and a first call
    iters = 8
    while (t := timed(iters)).wall < 0.1 and iters < 2**30:
        iters *= 2
    iters = max(1, math.ceil(iters * seconds / max(t.wall, 1e-9)))
    t = timed(iters)
    flops = iters * dense_flops(m, k, n) * (1 if square else 2)
    return Rate(flops / t.cpu / 1e9, flops / t.wall / 1e9)


def ceiling(count: FlopCount, mm: Rate, rates: dict[str, Rate]) -> dict[str, Any]:
    """The ceiling's figures: per engine (``rates``: env-steps/s) its achieved GFLOP/s (``count``'s
    FLOPs per step times its rate) and their fraction of the matmul rate ``mm``, per clock; with
    ``"sb3"`` among them, ``max_per_seed_{cpu,wall}``: the matmul rate over SB3's achieved rate."""
    out: dict[str, Any] = {
        "flops_per_step": count.per_step,
        "forward_flops": count.forward,
        "flops_detail": count.detail,
        "matmul_shape": [count.batch, *count.layer],
        "matmul_gflops_cpu": mm.cpu,
        "matmul_gflops_wall": mm.wall,
    }
    for name, rate in rates.items():
        for clock in ("cpu", "wall"):
            achieved = count.per_step * getattr(rate, clock) / 1e9
            out[f"{name}_gflops_{clock}"] = achieved
            out[f"{name}_fraction_{clock}"] = achieved / getattr(mm, clock)
    if "sb3" in rates:
        for clock in ("cpu", "wall"):
            out[f"max_per_seed_{clock}"] = getattr(mm, clock) / out[f"sb3_gflops_{clock}"]
    return out


def ceiling_lines(count: FlopCount, c: dict[str, Any], labels: dict[str, str]) -> list[str]:
    """The ceiling's printed lines (``labels``: the engines of ``c``, as printed)."""
    m, k, n = c["matmul_shape"]
    lines = [
        f"  compute ceiling: {count.per_step / 1e6:.3g} MFLOP/env step ({count.detail})",
        f"    matmul [{m},{k}]x[{k},{n}], 1 XLA thread: {c['matmul_gflops_cpu']:.1f} GFLOP/s CPU "
        f"({c['matmul_gflops_wall']:.1f} wall)",
        "    achieved GFLOP/s CPU (wall), fraction of the matmul's: "
        + "; ".join(
            f"{label} {c[f'{name}_gflops_cpu']:.2f} ({c[f'{name}_gflops_wall']:.2f}) "
            f"{c[f'{name}_fraction_cpu']:.3f} ({c[f'{name}_fraction_wall']:.3f})"
            for name, label in labels.items()
        ),
    ]
    if "max_per_seed_cpu" in c:
        lines.append(
            f"    largest per-seed JAX/SB3 the matmul rate allows: {c['max_per_seed_cpu']:.1f}x CPU "
            f"({c['max_per_seed_wall']:.1f}x wall)"
        )
    return lines


# --------------------------------------------------------------------------------------------
# The suite's time so far
# --------------------------------------------------------------------------------------------


def cost_seeds(task: Any) -> int:
    """The seeds per condition the suite runs ``task`` at: 10 for MinAtar, 30 for the rest."""
    return 10 if task.group == "minatar" else 30


def cost_lines(task_ids: list[str], algos: list[str], steps: int, n: int, repeats: int) -> list[dict[str, Any]]:
    """Measure and print the projected CPU cost of each task and algorithm (``--cost``)."""
    from asrn.experiments.suite.tasks import TASKS

    out = []
    for task_id in task_ids:
        full = TASKS[task_id]
        for algo in algos:
            budget = int(full.budget[algo])
            task = task_at(task_id, algo, min(steps, budget))
            rate, compile_s = jax_rate(task, algo, n, repeats)
            seeds = cost_seeds(full)
            hours = seeds * 3 * budget / rate.cpu / 3600
            out.append(
                {
                    "task": task_id,
                    "algo": algo,
                    "rate_cpu": rate.cpu,
                    "budget": budget,
                    "seeds": seeds,
                    "hours": hours,
                    "compile_cpu_s": compile_s.cpu,
                }
            )
            print(
                f"  {task_id} {algo.upper()}: {rate.cpu:8.0f} env-steps/s CPU at N={n} ({rate.wall:.0f} wall), "
                f"compile {compile_s.cpu:.1f} s CPU; {budget} steps x {seeds} seeds x 3 conditions: {hours:.2f} CPU h"
            )
    total = sum(r["hours"] for r in out)
    print(f"cost: {total:.1f} CPU h for {len(task_ids)} task{'s' * (len(task_ids) != 1)} x {', '.join(algos)}")
    return out


def suite_time(results: str) -> dict[str, dict[str, float]]:
    """Per algorithm, from the run records under ``results/runs/<task>/<algo>/``: the suite's chunk
    records (``chunks/*.json``, ``meta["seconds"]`` and ``meta["seeds"]``) or an SB3 check's run
    records (``seed-*.json``, ``row["seconds"]``, one run each, no chunk); the chunks, the runs, the
    tasks, the sum of their seconds, and the records that could not be read (``"unreadable"``)."""
    out: dict[str, dict[str, Any]] = {}
    for pattern in (("chunks", "*.json"), ("seed-*.json",)):
        for path in sorted(glob.glob(os.path.join(results, "runs", "*", "*", *pattern))):
            algo_dir = os.path.dirname(os.path.dirname(path)) if len(pattern) == 2 else os.path.dirname(path)
            algo, task = os.path.basename(algo_dir), os.path.basename(os.path.dirname(algo_dir))
            entry = out.setdefault(algo, {"chunks": 0, "runs": 0, "seconds": 0.0, "unreadable": 0, "tasks": set()})
            try:
                with open(path, encoding="utf-8") as fh:
                    record = json.load(fh)
                if len(pattern) == 2:
                    seconds, runs = float(record["meta"]["seconds"]), len(record["meta"]["seeds"])
                else:
                    seconds, runs = float(record["row"]["seconds"]), 1
            except (OSError, ValueError, KeyError, TypeError):
                entry["unreadable"] += 1
                continue
            entry["chunks"] += len(pattern) == 2
            entry["runs"] += runs
            entry["seconds"] += seconds
            entry["tasks"].add(task)
    return {a: {**e, "tasks": len(e["tasks"])} for a, e in sorted(out.items())}


def suite_time_lines(results: str, totals: dict[str, dict[str, float]] | None = None) -> list[str]:
    """``suite_time(results)`` (or ``totals``, already read from it) as lines."""
    totals = suite_time(results) if totals is None else totals
    if not totals:
        return [f"the suite so far: no run records under {os.path.join(results, 'runs')}"]
    lines = [f"the suite so far ({results}), the sum of its run records' seconds:"]
    for algo, e in {**totals, "all": _sum(totals.values())}.items():
        bad = f", {e['unreadable']} unreadable records left out" if e["unreadable"] else ""
        where = f" on {e['tasks']} task{'s' * (e['tasks'] != 1)}" if algo != "all" else ""
        lines.append(
            f"  {algo}: {e['chunks']} chunks, {e['runs']} runs{where}: {e['seconds']:.0f} s "
            f"({e['seconds'] / 3600:.2f} h){bad}"
        )
    return lines


def totals_lines(folders: list[str]) -> list[str]:
    """``--totals``: each folder's hours, and their sum over the folders."""
    lines: list[str] = []
    grand = []
    for folder in folders:
        totals = suite_time(folder)
        lines += suite_time_lines(folder, totals)
        grand += list(totals.values())
    if len(folders) > 1 and grand:
        e = _sum(grand)
        lines.append(
            f"all {len(folders)} folders: {e['chunks']} chunks, {e['runs']} runs: {e['seconds']:.0f} s "
            f"({e['seconds'] / 3600:.2f} h)"
        )
    return lines


def _sum(entries: Any) -> dict[str, float]:
    entries = list(entries)
    return {k: sum(e[k] for e in entries) for k in ("chunks", "runs", "seconds", "unreadable")}


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> None:
    from asrn.experiments.suite.tasks import TASKS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, help="env steps of every run, shorter than the table's budgets")
    parser.add_argument(
        "--seeds", type=int, help="seeds of the many-seed program (default: 64; --cost: 10, the suite's chunk)"
    )
    parser.add_argument("--repeats", type=int, default=1, help="timed calls per JAX program, the best kept")
    parser.add_argument("--algo", nargs="+", choices=ALGOS, default=list(ALGOS), help="algorithms (default: both)")
    parser.add_argument("--env", nargs="+", choices=ENVS, default=list(ENVS), help="environments (default: both)")
    parser.add_argument("--results", default="docs/results/suite", help="the suite's results folder")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument(
        "--cost", nargs="+", metavar="TASK", help="task ids or groups: their projected CPU hours instead (no SB3 run)"
    )
    parser.add_argument(
        "--totals", nargs="+", metavar="DIR", help="suite folders: only their chunk hours so far (runs nothing)"
    )
    args = parser.parse_args(argv)
    if args.totals:
        missing = [d for d in args.totals if not os.path.isdir(d)]
        if missing:
            parser.error(f"--totals: no such folder: {', '.join(missing)}")
        for line in totals_lines(args.totals):
            print(line)
        return
    if args.cost:
        from asrn.experiments.suite.tasks import select

        try:
            ids = [t.id for t in select(args.cost)]
        except ValueError as err:
            parser.error(str(err))
        steps = 10_000 if args.steps is None else args.steps
        n = 10 if args.seeds is None else args.seeds
        if steps < 1 or n < 1 or args.repeats < 1:
            parser.error("--steps, --seeds and --repeats must be at least 1")
        print(f"bench_suite --cost: {steps} env steps per run, N={n}, {load()}")
        rows = cost_lines(ids, list(dict.fromkeys(args.algo)), steps, n, args.repeats)
        print(f"end: {load()}")
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"steps": steps, "seeds": n, "cost": rows, "load_end": os.getloadavg()}, fh, indent=2)
        return
    if args.seeds is None:
        args.seeds = 64
    envs, algos = list(dict.fromkeys(args.env)), list(dict.fromkeys(args.algo))
    shortest = min(int(TASKS[e].budget[a]) for e in envs for a in algos)
    if args.steps is not None and not 1 <= args.steps <= shortest:
        parser.error(f"--steps shortens the budgets: from 1 to {shortest}, got {args.steps}")
    if args.seeds < 2 or args.repeats < 1:
        parser.error("--seeds must be at least 2 and --repeats at least 1")

    import jax

    print(f"bench_suite: {'the table budgets' if args.steps is None else args.steps} env steps per run, {load()}")
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}")
    no_bsuite = bsuite_missing()
    n = args.seeds
    results: dict[str, dict[str, dict[str, float]]] = {}
    for env_name in envs:
        for algo in algos:
            task = task_at(env_name, algo, args.steps)
            cfg = jax_config(task, algo)
            s = sb3_settings(task, algo, cfg)
            name = algo.upper()
            print(
                f"{env_name} {name} ({cfg.steps} env steps per run), env-steps/s of CPU time (of wall time), "
                "ratio to SB3 in CPU time (in wall time):"
            )
            sb3 = None
            if env_name == "Catch-bsuite" and no_bsuite:
                print(f"  SB3 {name}: skipped, {no_bsuite}")
            else:
                sb3 = sb3_rate(task, algo, s)
                print(f"  SB3 {name}, 1 torch thread: {sb3.cpu:9.0f} ({sb3.wall:7.0f})")
            one, compile_one = jax_rate(task, algo, 1, args.repeats)
            many, compile_many = jax_rate(task, algo, n, args.repeats)
            for label, rate, comp, extra in (
                ("N=1", one, compile_one, ""),
                (f"N={n}", many, compile_many, f"  ({many.cpu / n:.0f} per seed)"),
            ):
                ratio = f"{rate.cpu / sb3.cpu:6.1f}x ({rate.wall / sb3.wall:5.1f}x)" if sb3 else " " * 15
                print(
                    f"  JAX {name}, {label + ':':<16s}{rate.cpu:9.0f} ({rate.wall:7.0f})  {ratio}  "
                    f"compile {comp.cpu:5.1f} s CPU ({comp.wall:5.1f} s wall){extra}"
                )
            row = {
                "steps": int(cfg.steps),
                **{f"jax_1_{k}": v for k, v in one._asdict().items()},
                **{f"jax_n_{k}": v for k, v in many._asdict().items()},
                **{f"compile_1_{k}_s": v for k, v in compile_one._asdict().items()},
                **{f"compile_n_{k}_s": v for k, v in compile_many._asdict().items()},
            }
            if sb3 is not None:
                row.update({f"sb3_{k}": v for k, v in sb3._asdict().items()})
            try:
                count = task_flops(task, algo)
            except ValueError as err:
                print(f"  compute ceiling: skipped, {err}")
            else:
                engines = {"sb3": ("SB3", sb3), "jax_1": ("JAX N=1", one), "jax_n": (f"JAX N={n}", many)}
                engines = {k: v for k, v in engines.items() if v[1] is not None}
                mm = matmul_rate(count.batch, *count.layer)
                c = ceiling(count, mm, {k: rate for k, (_, rate) in engines.items()})
                for line in ceiling_lines(count, c, {k: label for k, (label, _) in engines.items()}):
                    print(line)
                row["ceiling"] = c
            results.setdefault(env_name, {})[algo] = row
            print(f"  {load()}")
    for line in suite_time_lines(args.results):
        print(line)
    print(f"end: {load()}")
    speedups: dict[str, dict[str, float]] = {}
    for algo in algos:
        rows = {e: results[e][algo] for e in envs if "sb3_cpu" in results[e][algo]}
        if not rows:
            continue
        x = {
            f"{what}_{clock}": min(r[f"jax_{k}_{clock}"] / r[f"sb3_{clock}"] for r in rows.values())
            for what, k in (("per_seed", "1"), ("aggregate", "n"))
            for clock in ("cpu", "wall")
        }
        speedups[algo] = x
        print(
            f"speedup {algo}: per-seed {x['per_seed_cpu']:.1f}x, aggregate {x['aggregate_cpu']:.1f}x in CPU time "
            f"(wall time: {x['per_seed_wall']:.1f}x, {x['aggregate_wall']:.1f}x), the smaller of {', '.join(rows)}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "steps": args.steps,
                    "seeds": n,
                    "results": results,
                    "speedups": speedups,
                    "suite": suite_time(args.results),
                    "load_end": os.getloadavg(),
                },
                fh,
                indent=2,
            )
    if speedups:
        per_seed = min(x["per_seed_cpu"] for x in speedups.values())
        aggregate = min(x["aggregate_cpu"] for x in speedups.values())
        print(f"speedup: per-seed {per_seed:.1f}x, aggregate {aggregate:.1f}x")
    else:
        print("speedup: none measured (no SB3 run)")


if __name__ == "__main__":
    main()
