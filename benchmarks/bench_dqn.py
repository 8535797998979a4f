"""Wall-time overhead of ASRNDQN (ASRN on, calibrated) over Stable-Baselines3's DQN.

Both learn the same environment with the same seed and settings, in alternating order within one
process, so that machine load affects both alike; the reported overhead is the median over the
pairs of (ASRNDQN time / DQN time - 1). ASRN calibrates during the warm-up, so every timed step
bins TD errors and noises rewards. Target: at most 5%.

    python benchmarks/bench_dqn.py [--steps 500] [--pairs 20] [--env deep-bandit|cartpole]
"""

from __future__ import annotations

import argparse
import statistics
import time


def _make_env(name: str):
    import gymnasium as gym

    from asrn.envs.deep_bandit import DeepBanditEnv

    return DeepBanditEnv(n_features=8) if name == "deep-bandit" else gym.make("CartPole-v1")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="timed environment steps per learn() call")
    parser.add_argument("--pairs", type=int, default=20, help="timed (DQN, ASRNDQN) pairs")
    parser.add_argument("--env", choices=("deep-bandit", "cartpole"), default="deep-bandit")
    parser.add_argument("--noise-timing", choices=("replay", "store"), default="replay")
    args = parser.parse_args(argv)

    import torch as th
    from stable_baselines3 import DQN
    from stable_baselines3.common.vec_env import DummyVecEnv

    from asrn.learners.dqn import ASRNDQN
    from asrn.scheme import ASRNConfig

    th.set_num_threads(1)
    settings = dict(
        learning_starts=200, batch_size=32, buffer_size=10000, train_freq=1, gradient_steps=1,
        target_update_interval=250, policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu",
    )  # fmt: skip
    plain = DQN("MlpPolicy", DummyVecEnv([lambda: _make_env(args.env)]), **settings)
    noised = ASRNDQN(
        "MlpPolicy",
        DummyVecEnv([lambda: _make_env(args.env)]),
        asrn=ASRNConfig(calibration=3200),
        noise_timing=args.noise_timing,
        **settings,
    )
    # Warm-up: fill the buffers and finish ASRN's calibration (100 gradient steps of 32).
    for model in (plain, noised):
        model.learn(400)
    assert noised.asrn_scheme.calibrated, "ASRN must be calibrated before timing"

    def timed(model) -> tuple[float, float]:
        wall, cpu = time.perf_counter(), time.process_time()
        model.learn(args.steps, reset_num_timesteps=False)
        return time.perf_counter() - wall, time.process_time() - cpu

    wall = {"dqn": [], "asrn": []}
    cpu = {"dqn": [], "asrn": []}
    for i in range(args.pairs):
        order = (("dqn", plain), ("asrn", noised)) if i % 2 == 0 else (("asrn", noised), ("dqn", plain))
        for name, model in order:
            w, c = timed(model)
            wall[name].append(w)
            cpu[name].append(c)

    def overhead(times: dict[str, list[float]]) -> tuple[float, list[float]]:
        ratios = [a / d - 1.0 for a, d in zip(times["asrn"], times["dqn"], strict=True)]
        return statistics.median(ratios), ratios

    med = statistics.median
    print(f"env {args.env}, {args.steps} steps x {args.pairs} alternating pairs, noise timing {args.noise_timing}")
    for label, key in (("SB3 DQN", "dqn"), ("ASRNDQN", "asrn")):
        print(f"  {label}  wall median {med(wall[key]):.3f} s ({args.steps / med(wall[key]):.0f} steps/s), "
              f"CPU median {med(cpu[key]):.3f} s")  # fmt: skip
    for label, times in (("wall", wall), ("CPU", cpu)):
        m, ratios = overhead(times)
        spread = ", ".join(f"{100 * r:+.1f}" for r in ratios)
        print(f"  overhead ({label} time) median {100 * m:+.1f}%   pairs: {spread}")
    scheme = noised.asrn_scheme
    print(f"  ASRN calibrated: {scheme.calibrated}, rewards seen {scheme.seen}, N_b max {scheme.N.max():.2f}")
    print("  target: overhead at most +5%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
