"""Wall-time overhead of ASRNDQN (ASRN on, calibrated) over Stable-Baselines3's DQN.

All learn the same environment with the same seed and settings, in rotating order within one
process, so that machine load affects them alike; the reported overhead is the median over the
rounds of (time / SB3 DQN time - 1). ASRN calibrates during the warm-up, so every timed step
bins TD errors and noises rewards. ASRNDQN with ASRN off (SB3's own update) is timed too, as an
A/A control: its difference from SB3 DQN is the measurement's noise floor. Target: at most 5%.

    python benchmarks/bench_dqn.py [--steps 500] [--rounds 20] [--env deep-bandit|cartpole|highway]
"""

from __future__ import annotations

import argparse
import statistics
import time


def _make_env(name: str):
    import gymnasium as gym

    from asrn.envs.deep_bandit import DeepBanditEnv

    if name == "deep-bandit":
        return DeepBanditEnv(n_features=8)
    if name == "highway":
        # The driving experiment's env: where the ASRN step is measured against real env steps.
        from asrn.experiments.drive import DriveConfig, make_env

        return make_env("none", 0, DriveConfig())
    return gym.make("CartPole-v1")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="timed environment steps per learn() call")
    parser.add_argument("--rounds", type=int, default=20, help="timed rounds (one learn() call per model each)")
    parser.add_argument("--env", choices=("deep-bandit", "cartpole", "highway"), default="deep-bandit")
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
    def build(cls, **extra):
        return cls("MlpPolicy", DummyVecEnv([lambda: _make_env(args.env)]), **settings, **extra)

    models = {
        "SB3 DQN": build(DQN),
        # A/A control: ASRNDQN with ASRN off runs SB3's own update, so its difference from
        # "SB3 DQN" is the noise floor of the measurement on this machine.
        "ASRNDQN, ASRN off": build(ASRNDQN),
        "ASRNDQN, ASRN on": build(ASRNDQN, asrn=ASRNConfig(calibration=3200), noise_timing=args.noise_timing),
    }
    # Warm-up: fill the buffers and finish ASRN's calibration (100 gradient steps of 32).
    for model in models.values():
        model.learn(400)
    noised = models["ASRNDQN, ASRN on"]
    assert noised.asrn_scheme.calibrated, "ASRN must be calibrated before timing"

    wall: dict[str, list[float]] = {k: [] for k in models}
    cpu: dict[str, list[float]] = {k: [] for k in models}
    names = list(models)
    for i in range(args.rounds):
        for name in names[i % 3 :] + names[: i % 3]:  # rotate the order: no position is favoured
            w, c = time.perf_counter(), time.process_time()
            models[name].learn(args.steps, reset_num_timesteps=False)
            wall[name].append(time.perf_counter() - w)
            cpu[name].append(time.process_time() - c)

    med = statistics.median
    print(f"env {args.env}, {args.steps} steps x {args.rounds} rounds, order rotated, noise timing {args.noise_timing}")
    for name in names:
        print(f"  {name:18s} wall median {med(wall[name]):.3f} s ({args.steps / med(wall[name]):.0f} steps/s), "
              f"CPU median {med(cpu[name]):.3f} s")  # fmt: skip
    for name in names[1:]:
        for label, times in (("wall", wall), ("CPU", cpu)):
            ratios = [a / d - 1.0 for a, d in zip(times[name], times["SB3 DQN"], strict=True)]
            q1, q2, q3 = statistics.quantiles(ratios, n=4)
            quartiles = f"quartiles {100 * q1:+.1f}, {100 * q3:+.1f}"
            print(f"  {name} vs SB3 DQN, {label:4s} time: median {100 * q2:+.1f}% ({quartiles})")
    scheme = noised.asrn_scheme
    print(f"  ASRN calibrated: {scheme.calibrated}, rewards seen {scheme.seen}, N_b max {scheme.N.max():.2f}")
    print("  target: ASRN on at most +5% over SB3 DQN")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
