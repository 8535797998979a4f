"""Speed of the JAX DQN (asrn.jax.dqn) against Stable-Baselines3's DQN, measured in the same run.

Prints env-steps per second of SB3's DQN (one torch thread) and of the JAX DQN for N = 1 and
N = 256 seeds in one program, on the consultant (the deep bandit, ASRN at replay, the SB3 engine's
consultant settings) and on CartPole-v1 (gymnax's, plain DQN, the same settings), each JAX
program's compile time apart (every rate is measured on the compiled program, after a first call),
the memory of a 1000-seed run (the peak RSS of a child process that compiles and runs it, against
one that runs a single seed), and the load average (other work on a shared machine slows every
number). XLA runs one thread (``XLA_FLAGS`` set before jax is imported) and torch one thread, so
that both engines use one core. Its last line:

    speedup: per-seed <x>x, aggregate <y>x

per-seed = JAX N=1 / SB3, aggregate = JAX N=256 (all seeds' steps) / SB3, each the smaller of the
two environments' ratios, in env-steps per second of this process's CPU time (both engines run
one thread, so CPU time is their work, less what other work on a shared machine costs them; the
wall-time ratios are printed too).

    python benchmarks/bench_jax.py                 # the consultant's 6000 steps
    python benchmarks/bench_jax.py --steps 2000    # shorter (the same steps for every engine)
    python benchmarks/bench_jax.py --no-memory     # without the 1000-seed children
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
).strip()

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import NamedTuple  # noqa: E402

import numpy as np  # noqa: E402

SB3_TIMINGS = ("consultant", "cartpole")


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count() or 0} cores)"


def dqn_config(steps: int):
    from asrn.jax.dqn import DQNConfig

    return DQNConfig(steps=steps)


def calibration(steps: int) -> int:
    """ASRN's K as the consultant sets it: a tenth of the learned transitions."""
    return max(dqn_config(steps).learned_transitions() // 10, 10)


class Rate(NamedTuple):
    """Env-steps per second of CPU time (this process's, so other work on the machine counts
    less) and of wall time."""

    cpu: float
    wall: float


def sb3_rate(env_name: str, steps: int) -> Rate:
    """Env-steps/s of SB3's DQN (asrn.learners.ASRNDQN) at the consultant's settings, one torch thread."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.vec_env import DummyVecEnv

    from asrn.envs.deep_bandit import DeepBanditEnv
    from asrn.experiments.consultant.config import ALGORITHMS
    from asrn.learners import ASRNDQN
    from asrn.scheme import ASRNConfig

    th.set_num_threads(1)
    if env_name == "consultant":
        venv, asrn = DummyVecEnv([DeepBanditEnv]), ASRNConfig(calibration=calibration(steps))
    else:
        venv, asrn = DummyVecEnv([lambda: gym.make("CartPole-v1")]), None
    hyper = dict(ALGORITHMS["dqn"].hyper)
    model = ASRNDQN(
        "MlpPolicy", venv, asrn=asrn, gamma=0.9, policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu", **hyper
    )
    cpu, wall = time.process_time(), time.perf_counter()
    model.learn(steps)
    return Rate(steps / (time.process_time() - cpu), steps / (time.perf_counter() - wall))


def jax_program(env_name: str, steps: int, n: int):
    """``(compiled train, its arguments, compile seconds)`` of the JAX DQN for ``n`` seeds."""
    import jax

    from asrn.jax import dqn, envs, scheme, seeding

    if env_name == "consultant":
        env = envs.DeepBandit()
        env_params, sch, cond = env.default_params, scheme.SchemeParams(calibration=calibration(steps)), "asrn"
    else:
        import gymnax

        env, env_params = gymnax.make("CartPole-v1")
        sch, cond = None, "none"
    train = dqn.make_train(dqn_config(steps), env, env_params, sch)
    keys = seeding.seed_keys(np.arange(n))
    noise = scheme.stack_noise_params([scheme.noise_params(cond)] * n)
    start = time.process_time()
    compiled = train.jitted.lower(keys, noise).compile()
    compile_s = time.process_time() - start
    jax.block_until_ready(compiled(keys, noise))  # a first call: buffers allocated, caches warm
    return compiled, (keys, noise), compile_s


def jax_rate(env_name: str, steps: int, n: int, repeats: int) -> tuple[Rate, float]:
    """``(aggregate env-steps/s, compile seconds)``: the best of ``repeats`` timed calls."""
    import jax

    compiled, args, compile_s = jax_program(env_name, steps, n)
    cpu_best, wall_best = best_times(jax, compiled, args, repeats)
    return Rate(n * steps / cpu_best, n * steps / wall_best), compile_s


def best_times(jax, compiled, args, repeats: int) -> tuple[float, float]:
    """The least CPU and wall seconds of ``repeats`` calls of a compiled program (after its compile)."""
    cpu_best = wall_best = np.inf
    for _ in range(repeats):
        cpu, wall = time.process_time(), time.perf_counter()
        jax.block_until_ready(compiled(*args))
        cpu_best = min(cpu_best, time.process_time() - cpu)
        wall_best = min(wall_best, time.perf_counter() - wall)
    return cpu_best, wall_best


def memory_child(n: int, steps: int) -> dict[str, float]:
    """What a fresh process that compiles and runs the consultant's JAX DQN for ``n`` seeds uses:
    its peak RSS, its RSS growth over the run (compile done, results held) and XLA's own count of
    the program's buffers (arguments, outputs, temporaries), all in bytes."""
    here = os.path.dirname(os.path.abspath(__file__))
    code = f"import sys; sys.path.insert(0, {here!r}); import bench_jax as b; b._memory_probe({steps}, {n})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=os.environ)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _rss() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) * 1024
    return float("nan")


def _memory_probe(steps: int, n: int) -> None:
    import jax

    compiled, args, _ = jax_program("consultant", steps, n)  # compiled and called once
    ma = compiled.memory_analysis()
    before = _rss()
    out = jax.block_until_ready(compiled(*args))
    grown = _rss() - before
    del out
    buffers = ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"peak_rss": peak, "run_rss_growth": grown, "xla_buffers": float(buffers)}))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000, help="env steps of every run (default: 6000)")
    parser.add_argument("--seeds", type=int, default=256, help="seeds of the many-seed program (default: 256)")
    parser.add_argument("--repeats", type=int, default=1, help="timed calls per JAX program, the best kept")
    parser.add_argument("--memory-seeds", type=int, default=1000, help="seeds of the memory child (default: 1000)")
    parser.add_argument(
        "--memory-steps", type=int, default=1000, help="its env steps (the state's size does not grow with them)"
    )
    parser.add_argument("--no-memory", action="store_true", help="skip the memory children")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.memory_steps <= dqn_config(args.steps).learning_starts:
        parser.error(f"--memory-steps must exceed learning_starts ({dqn_config(args.steps).learning_starts})")

    import jax

    print(f"bench_jax: {args.steps} env steps per run, {load()}")
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, XLA_FLAGS={os.environ['XLA_FLAGS']}")
    results: dict[str, dict[str, float]] = {}
    for env_name in SB3_TIMINGS:
        sb3 = sb3_rate(env_name, args.steps)
        one, compile_one = jax_rate(env_name, args.steps, 1, args.repeats)
        many, compile_many = jax_rate(env_name, args.steps, args.seeds, args.repeats)
        results[env_name] = {
            **{f"sb3_{k}": v for k, v in sb3._asdict().items()},
            **{f"jax_1_{k}": v for k, v in one._asdict().items()},
            **{f"jax_n_{k}": v for k, v in many._asdict().items()},
            "compile_1_cpu_s": compile_one,
            "compile_n_cpu_s": compile_many,
        }
        what = "ASRN at replay" if env_name == "consultant" else "plain"
        print(f"{env_name} ({what}), env-steps/s of CPU time (of wall time), ratio to SB3 in CPU time:")
        print(f"  SB3 DQN, 1 torch thread: {sb3.cpu:9.0f} ({sb3.wall:7.0f})")
        print(
            f"  JAX DQN, N=1:            {one.cpu:9.0f} ({one.wall:7.0f})  {one.cpu / sb3.cpu:5.1f}x  "
            f"compile {compile_one:4.1f} s CPU"
        )
        print(
            f"  JAX DQN, N={args.seeds:<4d}         {many.cpu:9.0f} ({many.wall:7.0f})  {many.cpu / sb3.cpu:5.1f}x  "
            f"compile {compile_many:4.1f} s CPU  ({many.cpu / args.seeds:.0f} per seed)"
        )
        print(
            f"  wall-time ratios: N=1 {one.wall / sb3.wall:.1f}x, N={args.seeds} {many.wall / sb3.wall:.1f}x; {load()}"
        )
    if not args.no_memory:
        base = memory_child(1, args.memory_steps)
        big = memory_child(args.memory_seeds, args.memory_steps)
        per_seed = (big["xla_buffers"] - base["xla_buffers"]) / (args.memory_seeds - 1)
        results["memory"] = {"seeds_1": base, f"seeds_{args.memory_seeds}": big, "xla_bytes_per_seed": per_seed}
        gib = 2**30
        print(
            f"memory (consultant), {args.memory_seeds} seeds: peak RSS {big['peak_rss'] / gib:.2f} GiB "
            f"(1 seed: {base['peak_rss'] / gib:.2f} GiB, the compiler's peak); the program's buffers "
            f"{big['xla_buffers'] / gib:.2f} GiB (XLA), {per_seed / 2**10:.0f} KiB per seed; a second call "
            f"grows RSS by {big['run_rss_growth'] / gib:.2f} GiB"
        )
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"this process's peak RSS: {own / 2**30:.2f} GiB; {load()}")
    per_seed_x = min(results[k]["jax_1_cpu"] / results[k]["sb3_cpu"] for k in SB3_TIMINGS)
    aggregate_x = min(results[k]["jax_n_cpu"] / results[k]["sb3_cpu"] for k in SB3_TIMINGS)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"steps": args.steps, "seeds": args.seeds, "results": results, "load": os.getloadavg()}, fh, indent=2
            )
    print(f"speedup: per-seed {per_seed_x:.1f}x, aggregate {aggregate_x:.1f}x")


if __name__ == "__main__":
    main()
