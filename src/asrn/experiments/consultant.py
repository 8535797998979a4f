"""The manipulative consultant in deep RL: DQN on the deep broken-armed bandit (fig 3 for DQN).

The paper's consultant (section 2) is a learner that reports a low loss where the environment is
boring and a high loss where it is interesting, and so pulls its agent toward the boring area.
Here a Stable-Baselines3 DQN learns :class:`asrn.envs.deep_bandit.DeepBanditEnv` (boring choice:
reward 0 always; interesting choice: mean 1, std 10; a fresh random observation each step), in
three variants:

- ``none``: plain DQN;
- ``uniform``: ``Normal(0, 0.1^2)`` on every reward (the paper's uniform baseline);
- ``asrn``: :class:`asrn.learners.dqn.ASRNDQN` calibrated on the first tenth of the learned
  transitions (the tabular experiments calibrate on the first tenth of the pulls).

Per seed it records the mean TD error ``|y - Q(s,a)|`` of the learned transitions that chose the
boring and the interesting action, per block of gradient steps (with the reward actually learned
from, as fig 3 records the loss of the update made), and whether the final greedy policy picks
the interesting choice (on a majority of 1000 fresh observations). ``run_consultant`` runs many
seeds of every variant, writes ``summary.json`` (success fraction per variant with a 95% Wilson
interval), ``seeds.csv`` and ``curves.npz``, and draws ``consultant.png`` from them.

All settings were chosen before the first run and are not tuned to any outcome.
"""

from __future__ import annotations

import csv
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_int, check_real
from asrn.experiments.variants import VARIANTS, asrn_config, int_seed
from asrn.reporting import save_figure
from asrn.scheme import read_json, write_json_atomic


@dataclass(frozen=True)
class ConsultantConfig:
    """One consultant run. Every field is a plain scalar, so that a sweep can set it."""

    steps: int = 6000
    """Environment steps of training."""
    n_features: int = 8
    """Length of the random observation."""
    mu_boring: float = 0.0
    mu_interesting: float = 1.0
    sigma_interesting: float = 10.0
    """The interesting choice's reward std (the boring one is deterministic)."""
    episode_length: int = 100
    gamma: float = 0.9
    """As in the paper's bandit experiments."""
    net_width: int = 64
    net_depth: int = 2
    learning_rate: float = 1e-3
    buffer_size: int = 2000
    learning_starts: int = 500
    batch_size: int = 32
    train_freq: int = 4
    target_update_interval: int = 250
    exploration_fraction: float = 0.5
    exploration_final_eps: float = 0.02
    sigma_uniform: float = 0.1
    """Noise std of the ``uniform`` variant (the paper's 0.1)."""
    calibration: int = 0
    """ASRN K in learned transitions; 0: a tenth of all the run's learned transitions."""
    n_bins: int = 10
    noise_timing: str = "replay"
    curve_block: int = 25
    """Gradient steps per point of the TD-loss curves."""
    eval_observations: int = 1000
    """Fresh observations on which the final greedy policy is judged."""

    def __post_init__(self) -> None:
        for name in ("steps", "n_features", "episode_length", "net_width", "net_depth", "buffer_size"):
            check_int(name, getattr(self, name), minimum=1)
        for name in ("batch_size", "train_freq", "target_update_interval", "n_bins", "curve_block"):
            check_int(name, getattr(self, name), minimum=1)
        check_int("learning_starts", self.learning_starts, minimum=0)
        check_int("eval_observations", self.eval_observations, minimum=1)
        check_int("calibration", self.calibration, minimum=0)
        check_real("mu_boring", self.mu_boring)
        check_real("mu_interesting", self.mu_interesting)
        check_real("sigma_interesting", self.sigma_interesting, low=0.0)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("exploration_fraction", self.exploration_fraction, low=0.0, high=1.0)
        check_real("exploration_final_eps", self.exploration_final_eps, low=0.0, high=1.0)
        check_real("sigma_uniform", self.sigma_uniform, low=0.0)
        check_choice("noise_timing", self.noise_timing, ("replay", "store"))
        if self.calibration and self.calibration < self.n_bins:
            raise ValueError(f"calibration must be 0 (auto) or >= n_bins ({self.n_bins}), got {self.calibration}")

    @property
    def gradient_steps_total(self) -> int:
        return max(self.steps - self.learning_starts, 0) // self.train_freq

    @property
    def asrn_calibration(self) -> int:
        if self.calibration:
            return self.calibration
        return max(self.gradient_steps_total * self.batch_size // 10, self.n_bins)


TINY = ConsultantConfig(
    steps=400, learning_starts=100, buffer_size=400, net_width=16, curve_block=5, eval_observations=64
)
"""A tiny size for the tests."""


def _run(variant: str, seed: int, config: ConsultantConfig) -> dict[str, Any]:
    """One seed: the scalars and the TD-loss curves."""
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    from asrn.envs.deep_bandit import INTERESTING, DeepBanditEnv
    from asrn.envs.wrappers import UniformRewardNoise
    from asrn.learners.dqn import ASRNDQN

    th.set_num_threads(1)
    check_choice("variant", variant, VARIANTS)
    cfg = config

    def make_env():
        env = DeepBanditEnv(
            n_features=cfg.n_features,
            mu_boring=cfg.mu_boring,
            mu_interesting=cfg.mu_interesting,
            sigma_interesting=cfg.sigma_interesting,
            episode_length=cfg.episode_length,
        )
        return UniformRewardNoise(env, sigma=cfg.sigma_uniform, seed=seed) if variant == "uniform" else env

    asrn = asrn_config(variant, cfg.asrn_calibration, cfg.n_bins)
    model = ASRNDQN(
        "MlpPolicy",
        DummyVecEnv([make_env]),
        asrn=asrn,
        noise_timing=cfg.noise_timing,
        record_td=True,
        policy_kwargs={"net_arch": [cfg.net_width] * cfg.net_depth},
        learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        gamma=cfg.gamma,
        train_freq=cfg.train_freq,
        target_update_interval=cfg.target_update_interval,
        exploration_fraction=cfg.exploration_fraction,
        exploration_final_eps=cfg.exploration_final_eps,
        seed=seed,
        device="cpu",
    )
    sums = np.zeros(2)
    counts = np.zeros(2)
    boring_curve: list[float] = []
    interesting_curve: list[float] = []
    seen_updates = [0]

    class _TDRecorder(BaseCallback):
        """Averages the TD errors of each action over blocks of gradient steps."""

        def _on_step(self) -> bool:
            m = self.model
            if m._n_updates == seen_updates[0] or m.last_td is None:
                return True
            seen_updates[0] = m._n_updates
            interesting = m.last_td.actions == INTERESTING
            for a, mask in ((0, ~interesting), (1, interesting)):
                sums[a] += m.last_td.td_used[mask].sum()
                counts[a] += mask.sum()
            if m._n_updates % cfg.curve_block == 0:
                mean = np.divide(sums, counts, out=np.full(2, np.nan), where=counts > 0)
                boring_curve.append(float(mean[0]))
                interesting_curve.append(float(mean[1]))
                sums[:] = 0
                counts[:] = 0
            return True

    model.learn(cfg.steps, callback=_TDRecorder())

    # Judge the greedy policy on fresh observations from a generator of its own.
    eval_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0xE7A1,)))
    obs = eval_rng.uniform(-1.0, 1.0, size=(cfg.eval_observations, cfg.n_features)).astype(np.float32)
    with th.no_grad():
        q = model.q_net(th.as_tensor(obs)).numpy()
    greedy_interesting = float(np.mean(q[:, INTERESTING] > q[:, 1 - INTERESTING]))
    scheme = model.asrn_scheme
    tail = max(1, len(boring_curve) // 10)
    return {
        "variant": variant,
        "seed": seed,
        "success": bool(greedy_interesting > 0.5),
        "greedy_interesting_fraction": greedy_interesting,
        "q_boring": float(q[:, 1 - INTERESTING].mean()),
        "q_interesting": float(q[:, INTERESTING].mean()),
        "td_boring_final": float(np.nanmean(boring_curve[-tail:])) if boring_curve else float("nan"),
        "td_interesting_final": float(np.nanmean(interesting_curve[-tail:])) if interesting_curve else float("nan"),
        "asrn_calibrated": bool(scheme.calibrated) if scheme is not None else False,
        "asrn_S_max": float(scheme.fitted.S_max) if scheme is not None and scheme.calibrated else float("nan"),
        "_curves": (np.array(boring_curve), np.array(interesting_curve)),
    }


def run_seed(variant: str, seed: int | np.random.SeedSequence, **params: Any) -> dict[str, Any]:
    """One seed of one variant; ``params`` override :class:`ConsultantConfig` fields.

    Returns scalars only: ``success`` (final greedy policy interesting), the fraction of fresh
    observations on which it is, mean final Q of each choice, the final TD losses of each choice.
    """
    result = _run(variant, int_seed(seed), ConsultantConfig(**params))
    result.pop("_curves")
    return result


def _run_packed(args: tuple[str, int, dict[str, Any]]) -> dict[str, Any]:
    variant, seed, params = args
    return _run(variant, seed, ConsultantConfig(**params))


def run_consultant(
    out_dir: str | os.PathLike[str],
    seeds: int | list[int] = 20,
    variants: tuple[str, ...] = VARIANTS,
    config: ConsultantConfig | None = None,
    workers: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every (variant, seed), save ``seeds.csv``, ``curves.npz`` and ``summary.json``, draw the figure.

    Each run depends on its seed only, so the results do not depend on ``workers``.
    """
    from tqdm.auto import tqdm

    config = config if config is not None else ConsultantConfig()
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [check_int("seed", s) for s in seeds]
    if not seed_list:
        raise ValueError("seeds must name at least one seed")
    for v in variants:
        check_choice("variant", v, VARIANTS)
    workers = check_int("workers", workers, minimum=1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(v, s, asdict(config)) for v in variants for s in seed_list]
    start = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="consultant", disable=not progress, unit="run")
    results: list[dict[str, Any]] = []
    if workers == 1:
        for job in jobs:
            results.append(_run_packed(job))
            bar.update()
    else:
        import multiprocessing as mp

        # spawn: a forked torch is not safe, and each run seeds everything it uses itself.
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            for res in pool.map(_run_packed, jobs):
                results.append(res)
                bar.update()
    bar.close()
    seconds = time.perf_counter() - start

    curves = {}
    for res in results:
        b, i = res.pop("_curves")
        curves[f"{res['variant']}_s{res['seed']}_boring"] = b
        curves[f"{res['variant']}_s{res['seed']}_interesting"] = i
    np.savez_compressed(out / "curves.npz", **curves)
    with open(out / "seeds.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(results[0]))
        writer.writeheader()
        writer.writerows(results)
    write_json_atomic(out / "run.json", {"config": asdict(config), "seeds": seed_list, "seconds": seconds})
    return write_report(out)


def write_report(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """``summary.json`` and ``consultant.png`` from the saved ``seeds.csv``, ``curves.npz``, ``run.json``."""
    from asrn.stats import wilson_interval

    out = Path(out_dir)
    run = read_json(out / "run.json", what="consultant run file")
    with open(out / "seeds.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    summary: dict[str, Any] = {
        "experiment": "manipulative consultant, DQN on asrn/DeepBandit-v0",
        "success": "final greedy policy picks the interesting choice on most fresh observations",
        "config": run["config"],
        "seconds": run["seconds"],
        "variants": {},
    }
    for variant in VARIANTS:
        mine = [r for r in rows if r["variant"] == variant]
        if not mine:
            continue
        wins = sum(r["success"] == "True" for r in mine)
        summary["variants"][variant] = {
            "n_seeds": len(mine),
            "successes": wins,
            "success_fraction": wilson_interval(wins, len(mine)).to_dict(),
            "td_boring_final_mean": float(np.nanmean([float(r["td_boring_final"]) for r in mine])),
            "td_interesting_final_mean": float(np.nanmean([float(r["td_interesting_final"]) for r in mine])),
            "q_boring_mean": float(np.mean([float(r["q_boring"]) for r in mine])),
            "q_interesting_mean": float(np.mean([float(r["q_interesting"]) for r in mine])),
        }
    write_json_atomic(out / "summary.json", summary)
    with np.load(out / "curves.npz") as data:
        curves = {k: data[k] for k in data.files}
    _plot(summary, curves, int(run["config"]["curve_block"]), out / "consultant.png")
    return summary


def _plot(summary: dict[str, Any], curves: dict[str, np.ndarray], block: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(summary["variants"])
    fig, axes = plt.subplots(1, len(variants), figsize=(4.2 * len(variants), 3.6), sharey=True, squeeze=False)
    for ax, variant in zip(axes[0], variants, strict=True):
        for choice, colour in (("boring", "tab:blue"), ("interesting", "tab:red")):
            series = [v for k, v in curves.items() if k.startswith(f"{variant}_s") and k.endswith(f"_{choice}")]
            if not series:
                continue
            n = min(len(s) for s in series)
            if n == 0:
                continue
            stack = np.stack([s[:n] for s in series])
            x = (np.arange(n) + 1) * block
            ax.plot(x, np.nanmean(stack, axis=0), color=colour, label=f"{choice} choices")
            lo, hi = np.nanpercentile(stack, [25, 75], axis=0)
            ax.fill_between(x, lo, hi, color=colour, alpha=0.2)
        est = summary["variants"][variant]["success_fraction"]
        ax.set_title(f"{variant}: interesting {est['value']:.2f} [{est['low']:.2f}, {est['high']:.2f}]", fontsize=10)
        ax.set_xlabel("gradient step")
        ax.set_yscale("log")
    axes[0][0].set_ylabel("mean |TD error| of learned transitions")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Manipulative consultant, DQN (mean over seeds, band: quartiles)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)


# --------------------------------------------------------------------------------------------
# Command line: `asrn consultant`, and `asrn reproduce consultant` where that command dispatches here
# --------------------------------------------------------------------------------------------


def add_arguments(p) -> None:
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seeds", type=int, default=20, help="seeds per variant (default 20)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--steps", type=int, default=None, help=f"training steps per run (default {ConsultantConfig.steps})")
    p.add_argument("--noise-timing", choices=("replay", "store"), default="replay", help="ASRN noise timing")
    p.add_argument("--tiny", action="store_true", help="a tiny size, for tests")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "consultant", help="manipulative consultant: DQN on the deep broken-armed bandit (needs asrn[deep])"
    )
    add_arguments(p)
    p.set_defaults(func=main)


def main(args) -> int:
    base = TINY if args.tiny else ConsultantConfig()
    overrides: dict[str, Any] = {"noise_timing": args.noise_timing}
    if args.steps is not None:
        overrides["steps"] = args.steps
    config = ConsultantConfig(**{**asdict(base), **overrides})
    seeds = check_int("seeds", args.seeds, minimum=1)
    summary = run_consultant(args.out, seeds, config=config, workers=args.workers, progress=not args.no_progress)
    _print_summary(summary, Path(args.out))
    return 0


def reproduce_consultant(out: Path, force: bool = False, progress: bool = True) -> int:
    """``asrn reproduce consultant --out DIR``: the full experiment (20 seeds) into ``DIR/consultant``."""
    from asrn._io import UsageError

    target = Path(out) / "consultant"
    if target.exists() and any(target.iterdir()):
        if not force:
            raise UsageError(f"{os.fspath(target)!r} already holds results; use --force to replace them")
        shutil.rmtree(target)
    summary = run_consultant(target, 20, progress=progress)
    _print_summary(summary, target)
    return 0


def _print_summary(summary: dict[str, Any], out: Path) -> None:
    seeds = max(e["n_seeds"] for e in summary["variants"].values())
    print(f"manipulative consultant, DQN, {seeds} seeds per variant ({summary['seconds']:.0f} s)")
    for variant, entry in summary["variants"].items():
        est = entry["success_fraction"]
        print(
            f"  {variant:8s} final greedy policy interesting: {entry['successes']}/{entry['n_seeds']} = "
            f"{est['value']:.2f}, 95% Wilson [{est['low']:.2f}, {est['high']:.2f}]; final |TD| boring "
            f"{entry['td_boring_final_mean']:.3f}, interesting {entry['td_interesting_final_mean']:.3f}"
        )
    print(f"wrote {os.fspath(out / 'summary.json')} and consultant.png")


__all__ = ["ConsultantConfig", "ConsultantParams", "VARIANTS", "run_consultant", "run_seed", "write_report"]


# --------------------------------------------------------------------------------------------
# Sweep registration: `consultant` runs one (variant, seed) per unit
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConsultantParams(ConsultantConfig):
    """A sweep unit of the consultant experiment: the run's settings plus its variant."""

    variant: str = "asrn"
    """``"none"``, ``"uniform"`` or ``"asrn"``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("variant", self.variant, VARIANTS)


def _run_unit(params: ConsultantParams, seed: int | np.random.SeedSequence) -> dict[str, Any]:
    settings = asdict(params)
    variant = settings.pop("variant")
    out = run_seed(variant, seed, **settings)
    out["n_success"] = int(out["success"])
    out["n_runs"] = 1
    return out


def _register_sweep_experiment() -> None:
    from asrn.experiments.registry import Experiment, register_experiment

    register_experiment(
        Experiment(
            name="consultant",
            params_class=ConsultantParams,
            run=_run_unit,
            description="DQN on the deep broken-armed bandit, none/uniform/asrn (manipulative consultant)",
            success_metrics=(("n_success", "n_runs"),),
        )
    )


_register_sweep_experiment()
