"""Wall-time overhead of the ASRN deep learners over their Stable-Baselines3 parents.

For each algorithm and environment, three models learn side by side in one process with the same
seed and settings, in rotating order so that machine load affects them alike:

- the SB3 parent (``DQN``, ``PPO``, ``A2C``, ``SAC``, ``TD3``);
- the asrn subclass with ASRN off: an A/A control, whose difference from the parent is the noise
  floor of the measurement on this machine;
- the asrn subclass with ASRN on, calibrated during the warm-up, so that every timed step bins
  update magnitudes and noises rewards.

The reported overhead is the median over rounds of (time / parent's time - 1), with quartiles, for
wall time (the target) and for CPU time (less disturbed by other jobs on a shared machine), and the
ratio of the fastest rounds (the least disturbed estimate when other jobs load the machine).
Target: ASRN on at most +5% over the parent. Environments: ``consultant`` (the deep bandits:
``asrn/DeepBandit-v0`` for DQN, PPO, A2C; ``asrn/ContinuousDeepBandit-v0`` for SAC, TD3) and
``classic`` (CartPole-v1 for the discrete learners, Pendulum-v1 for the continuous ones). On
CartPole every reward is 1, so ``N_b = 0`` and ASRN's noise is exactly 0: the three models follow
the same trajectory and only ASRN's own computation differs.

    python benchmarks/bench_deep.py [--algo dqn ppo a2c sac td3] [--env consultant classic]
                                    [--steps N] [--rounds 20]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

ALGOS = ("dqn", "ppo", "a2c", "sac", "td3")
ENVS = ("consultant", "classic")
NET = dict(net_arch=[64, 64])
# Per algorithm: SB3 settings, ASRN's K (reached during the warm-up), warm-up and timed steps.
SETTINGS: dict[str, dict[str, Any]] = {
    "dqn": dict(
        kwargs=dict(learning_starts=200, batch_size=32, buffer_size=10000, train_freq=1, target_update_interval=250),
        calibration=3200,  # 100 gradient steps of 32
        warmup=400,
        steps=500,
    ),
    "ppo": dict(kwargs=dict(n_steps=256, batch_size=64, n_epochs=4), calibration=256, warmup=1024, steps=512),
    "a2c": dict(kwargs=dict(n_steps=5), calibration=200, warmup=400, steps=500),
    "sac": dict(
        kwargs=dict(learning_starts=200, batch_size=64, buffer_size=10000), calibration=6400, warmup=400, steps=300
    ),
    "td3": dict(
        kwargs=dict(learning_starts=200, batch_size=64, buffer_size=10000), calibration=6400, warmup=400, steps=300
    ),
}


def _make_env(algo: str, env: str):
    import gymnasium as gym

    from asrn.envs.deep_bandit import ContinuousDeepBanditEnv, DeepBanditEnv

    continuous = algo in ("sac", "td3")
    if env == "consultant":
        return ContinuousDeepBanditEnv(n_features=8) if continuous else DeepBanditEnv(n_features=8)
    return gym.make("Pendulum-v1" if continuous else "CartPole-v1")


def _classes(algo: str) -> tuple[type, type]:
    import stable_baselines3 as sb3

    import asrn.learners as learners

    return getattr(sb3, algo.upper()), getattr(learners, f"ASRN{algo.upper()}")


def _models(algo: str, env: str) -> dict[str, Any]:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from asrn.scheme import ASRNConfig

    parent, child = _classes(algo)
    cfg = SETTINGS[algo]

    def build(cls: type, **extra: Any) -> Any:
        venv = DummyVecEnv([lambda: _make_env(algo, env)])
        return cls("MlpPolicy", venv, policy_kwargs=dict(NET), seed=0, device="cpu", **cfg["kwargs"], **extra)

    return {
        f"SB3 {parent.__name__}": build(parent),
        f"{child.__name__}, ASRN off": build(child),
        f"{child.__name__}, ASRN on": build(child, asrn=ASRNConfig(calibration=cfg["calibration"])),
    }


def _time_rounds(models: dict[str, Any], steps: int, rounds: int) -> tuple[dict[str, list[float]], ...]:
    wall: dict[str, list[float]] = {k: [] for k in models}
    cpu: dict[str, list[float]] = {k: [] for k in models}
    names = list(models)
    for i in range(rounds):
        for name in names[i % 3 :] + names[: i % 3]:  # rotate the order: no position is favoured
            start, start_cpu = time.perf_counter(), time.process_time()
            models[name].learn(steps, reset_num_timesteps=False)
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return wall, cpu


def _asrn_share(model: Any, steps: int) -> float:
    """Fraction of a learn() call spent in ASRN's own step (less disturbed by machine load than a ratio)."""
    name = "_asrn_rollout_end" if hasattr(model, "_asrn_rollout_end") else "asrn_target"
    inner = getattr(model, name)
    spent = [0.0]

    def timed(*args: Any) -> Any:
        start = time.perf_counter()
        try:
            return inner(*args)
        finally:
            spent[0] += time.perf_counter() - start

    setattr(model, name, timed)
    if name == "_asrn_rollout_end":
        model.rollout_buffer.asrn_hook = timed
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    delattr(model, name)
    if name == "_asrn_rollout_end":
        model.rollout_buffer.asrn_hook = model._asrn_rollout_end
    return spent[0] / total


def bench(algo: str, env: str, steps: int | None, rounds: int) -> list[str]:
    """Time one algorithm on one environment; return the printed lines."""
    cfg = SETTINGS[algo]
    steps = steps or cfg["steps"]
    models = _models(algo, env)
    for model in models.values():
        model.learn(cfg["warmup"])
    names = list(models)
    scheme = models[names[2]].asrn_scheme
    assert scheme.calibrated, f"{algo}: ASRN must be calibrated before timing (seen {scheme.seen})"
    wall, cpu = _time_rounds(models, steps, rounds)
    med = statistics.median
    lines = [f"{algo} on {env} ({_make_env(algo, env).spec.id if env == 'classic' else 'deep bandit'}), "
             f"{steps} steps x {rounds} rounds"]  # fmt: skip
    for name in names:
        lines.append(f"  {name:22s} wall median {med(wall[name]):.3f} s ({steps / med(wall[name]):.0f} steps/s)")
    for name in names[1:]:
        for label, times in (("wall", wall), ("CPU", cpu)):
            ratios = [a / d - 1.0 for a, d in zip(times[name], times[names[0]], strict=True)]
            q1, q2, q3 = statistics.quantiles(ratios, n=4)
            quartiles = f"quartiles {100 * q1:+.1f}, {100 * q3:+.1f}"
            fastest = 100 * (min(times[name]) / min(times[names[0]]) - 1.0)
            lines.append(
                f"  {name} vs {names[0]}, {label:4s} time: median {100 * q2:+.1f}% ({quartiles}); "
                f"fastest rounds {fastest:+.1f}%"
            )
    share = _asrn_share(models[names[2]], steps)
    lines.append(f"  time inside ASRN's own code (ASRN on, one more learn() of {steps} steps): {100 * share:.1f}%")
    noise_rms = scheme.noise_rms
    lines.append(f"  ASRN: rewards seen {scheme.seen}, noised {scheme.noised}, N_b max {scheme.N.max():.3f}, "
                 f"noise RMS {noise_rms:.3f}")  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", nargs="+", choices=ALGOS, default=list(ALGOS))
    parser.add_argument("--env", nargs="+", choices=ENVS, default=list(ENVS))
    parser.add_argument("--steps", type=int, default=None, help="timed environment steps per learn() call")
    parser.add_argument("--rounds", type=int, default=20, help="timed rounds (one learn() call per model each)")
    args = parser.parse_args(argv)

    import os

    import torch as th

    th.set_num_threads(1)
    print(f"load average before the run: {os.getloadavg()[0]:.2f}; target: ASRN on at most +5% over the parent")
    for algo in args.algo:
        for env in args.env:
            for line in bench(algo, env, args.steps, args.rounds):
                print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
