"""The driving experiment (paper fig 7) on highway-env's ``highway-fast-v0``.

The paper trained the AutonomousDrivingCookbook's DQN in AirSim; neither runs here (SPEC section 4),
so the car drives in highway-env instead, with the DQN settings its documentation gives for
``highway-fast-v0``: net_arch [256, 256], learning rate 5e-4, buffer 15000, learning starts 200,
batch 32, gamma 0.8, train_freq 1, gradient_steps 1, target update every 50 steps (other settings:
SB3's defaults). Three variants, as in fig 7:

- ``none``: plain DQN;
- ``uniform``: every reward gets ``Normal(0, 0.1^2)`` noise (:class:`asrn.envs.wrappers.UniformRewardNoise`);
- ``asrn``: :class:`asrn.learners.dqn.ASRNDQN`, calibrated on the first tenth of the learned
  transitions by default.

An episode ends with a crash or at the time limit ``duration`` (seconds; highway-fast takes one
decision per second, so seconds = steps / policy_frequency). The default 100 s is far beyond the
drives the paper reports (13-18 s), so a crash, not the limit, ends almost every episode.

The paper's metric: for each episode index, the longest drive (seconds) among the last 20 episodes,
box-filtered over 30 episodes ('valid' mode); per variant the mean and the range over seeds, and
``summary.json`` with each variant's final value (mean over seeds, 95% bootstrap interval). The
longest of 20 drives reaches the time limit as soon as one of them does, so ``summary.json`` and
the figure's second panel add statistics that do not saturate: over each run's last 100 episodes
the mean drive length, the fraction ended by a crash and the fraction that reached the limit.

Layout of ``--out DIR``::

    DIR/runs/<variant>_s<seed>/episodes.csv   one run's episodes
    DIR/runs/<variant>_s<seed>/checkpoint/    model (+ ASRN state), replay buffer, RNG and log state
    DIR/runs/<variant>_s<seed>/done.json      written when the run has finished
    DIR/episodes.csv                          every run in DIR: variant, seed, episode, steps, seconds, crashed, return
    DIR/drive.png, DIR/summary.json           the metric, redrawn from the CSV files alone

A run that is interrupted resumes from its last checkpoint (the partial episode at the checkpoint is
dropped, the environment is reseeded from the seed and the step count); a finished run is skipped.
"""

from __future__ import annotations

import csv
import os
import random
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_int, check_real
from asrn.experiments.variants import VARIANTS, asrn_config
from asrn.reporting import save_figure
from asrn.scheme import read_json, write_json_atomic

ENV_ID = "highway-fast-v0"
EPISODE_FIELDS = ("variant", "seed", "episode", "steps", "seconds", "crashed", "return")
LAST_EPISODES = 20
"""The metric's window: the longest drive among the last 20 episodes (paper fig 7)."""
BOX = 30
"""The metric's box filter, in episodes (paper fig 7)."""


@dataclass(frozen=True)
class DriveConfig:
    """One driving run's settings. DQN settings: highway-env's documented ``highway-fast-v0`` ones."""

    steps: int = 20000
    """Environment steps (decisions) of training."""
    duration: int = 100
    """Episode time limit in seconds (highway-env ``duration``); long, so that crashes end episodes."""
    sigma: float = 0.1
    """Noise std of the ``uniform`` variant (the paper's 0.1)."""
    calibration: int | None = None
    """ASRN K in learned transitions; default a tenth of the run's (steps - learning_starts) * batch."""
    n_bins: int = 10
    """ASRN bins."""
    noise_timing: str = "replay"
    """ASRN noise timing (see :mod:`asrn.learners.dqn`)."""
    checkpoint_every: int = 2000
    """Steps between checkpoints."""
    net_arch: tuple[int, ...] = (256, 256)
    learning_rate: float = 5e-4
    buffer_size: int = 15000
    learning_starts: int = 200
    batch_size: int = 32
    gamma: float = 0.8
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 50
    torch_threads: int = 1
    """Torch intra-op threads per run (runs are parallelised over processes, not threads)."""

    def __post_init__(self) -> None:
        check_int("steps", self.steps, minimum=1)
        check_int("duration", self.duration, minimum=1)
        check_real("sigma", self.sigma, low=0.0)
        check_int("n_bins", self.n_bins, minimum=1)
        if self.calibration is not None:
            check_int("calibration", self.calibration, minimum=self.n_bins)
        check_choice("noise_timing", self.noise_timing, ("replay", "store"))
        check_int("checkpoint_every", self.checkpoint_every, minimum=1)
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps", "target_update_interval"):
            check_int(name, getattr(self, name), minimum=1)
        check_int("learning_starts", self.learning_starts, minimum=0)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_int("torch_threads", self.torch_threads, minimum=1)
        if not self.net_arch or any(check_int("net_arch", n, minimum=1) != n for n in self.net_arch):
            raise ValueError(f"net_arch must be a non-empty tuple of positive integers, got {self.net_arch!r}")

    @property
    def asrn_calibration(self) -> int:
        if self.calibration is not None:
            return self.calibration
        learned = max(self.steps - self.learning_starts, 0) * self.gradient_steps // self.train_freq * self.batch_size
        return max(learned // 10, self.n_bins)


SMOKE = DriveConfig(
    steps=80, duration=20, learning_starts=20, buffer_size=500, batch_size=8, checkpoint_every=40, net_arch=(16,)
)
"""A tiny run for the tests: seconds, not hours."""


# --------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------


def make_env(variant: str, seed: int, config: DriveConfig):
    """highway-fast with a long time limit, Monitor-wrapped (raw returns), uniform noise outside."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the environments)
    from stable_baselines3.common.monitor import Monitor

    from asrn.envs.wrappers import UniformRewardNoise

    env = gym.make(ENV_ID, config={"duration": config.duration})
    env = Monitor(env)
    if variant == "uniform":
        env = UniformRewardNoise(env, sigma=config.sigma, seed=seed)
    return env


def _policy_frequency(env) -> float:
    return float(env.unwrapped.config["policy_frequency"])


def run_seed(
    variant: str,
    seed: int,
    steps: int | None = None,
    out_dir: str | os.PathLike[str] = "runs/drive",
    config: DriveConfig | None = None,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict[str, Any]:
    """Train one run (resuming from its checkpoint), write its episodes; return its scalar results.

    Args:
        variant: ``"none"``, ``"uniform"`` or ``"asrn"``.
        seed: the run's seed (model, environment, noise).
        steps: overrides ``config.steps``.
        out_dir: the experiment directory (the run lives in ``out_dir/runs/<variant>_s<seed>``).
        config: the run's settings (default :class:`DriveConfig`).
        progress: show a tqdm bar.
        stop_after: stop (with a checkpoint) once this many steps are done, as an interruption would;
            for tests of resuming.

    Returns:
        ``{"variant", "seed", "steps", "episodes", "final_metric", "crash_fraction", "seconds"}``.
    """
    check_choice("variant", variant, VARIANTS)
    seed = check_int("seed", seed, minimum=0)
    config = config if config is not None else DriveConfig()
    if steps is not None:
        config = DriveConfig(**{**asdict(config), "steps": check_int("steps", steps, minimum=1)})
    run_dir = Path(out_dir) / "runs" / f"{variant}_s{seed}"
    done_file = run_dir / "done.json"
    if done_file.exists():
        return read_json(done_file, what="run summary")
    run_dir.mkdir(parents=True, exist_ok=True)
    with _RunLock(run_dir / "lock"):
        if done_file.exists():  # finished by another process while this one waited to start
            return read_json(done_file, what="run summary")
        trainer = _Trainer(variant, seed, config, run_dir)
        finished = trainer.train(progress=progress, stop_after=stop_after)
    seconds = trainer.wall_seconds()
    episodes = trainer.episodes
    _write_run_csv(run_dir / "episodes.csv", episodes)
    result = {
        "variant": variant,
        "seed": seed,
        "steps": trainer.num_timesteps,
        "episodes": len(episodes),
        "final_metric": _final_metric([e["seconds"] for e in episodes]),
        "crash_fraction": float(np.mean([e["crashed"] for e in episodes])) if episodes else float("nan"),
        "seconds": seconds,
        "finished": finished,
        "config": asdict(config),
    }
    if finished:
        write_json_atomic(done_file, result)
        shutil.rmtree(run_dir / "checkpoint", ignore_errors=True)
    return result


class RunLocked(RuntimeError):
    """Another live process is training this run."""


class _RunLock:
    """An exclusive lock on one run directory: two processes must never train the same run.

    The lock file holds the owner's pid; a lock left by a process that no longer exists is taken over.
    """

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> _RunLock:
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                owner = self._owner()
                if owner is not None and _alive(owner):
                    raise RunLocked(f"{os.fspath(self.path.parent)!r} is being trained by process {owner}") from None
                self.path.unlink(missing_ok=True)  # stale: its owner is gone
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(str(os.getpid()))
            return self
        raise RunLocked(f"could not lock {os.fspath(self.path)!r}")

    def _owner(self) -> int | None:
        try:
            return int(self.path.read_text().strip())
        except (OSError, ValueError):
            return None

    def __exit__(self, *exc: object) -> None:
        self.path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Trainer:
    """Builds or restores the model of one run and trains it with checkpoints."""

    def __init__(self, variant: str, seed: int, config: DriveConfig, run_dir: Path):
        self.variant, self.seed, self.config, self.run_dir = variant, seed, config, run_dir
        self.ckpt_dir = run_dir / "checkpoint"
        self.episodes: list[dict[str, Any]] = []
        self.previous_seconds = 0.0
        """Wall time spent by earlier processes on this run (from the checkpoint)."""
        self.num_timesteps = 0
        self._start = time.perf_counter()

    def wall_seconds(self) -> float:
        return self.previous_seconds + (time.perf_counter() - self._start)

    def _build(self):
        import torch as th
        from stable_baselines3.common.vec_env import DummyVecEnv

        from asrn.learners.dqn import ASRNDQN

        th.set_num_threads(self.config.torch_threads)
        cfg = self.config
        env = DummyVecEnv([lambda: make_env(self.variant, self.seed, cfg)])
        self.policy_frequency = _policy_frequency(env.envs[0])
        asrn = asrn_config(self.variant, cfg.asrn_calibration, cfg.n_bins)
        state_file = self.ckpt_dir / "state.json"
        if state_file.exists():
            state = read_json(state_file, what="checkpoint state")
            model = ASRNDQN.load(self.ckpt_dir / state["model"], env=env, device="cpu")
            model.load_replay_buffer(self.ckpt_dir / state["replay"])
            self.episodes = list(state["episodes"])
            self.previous_seconds = float(state["seconds"])
            _set_global_rng_state(state["rng"])
            # The episode in progress at the checkpoint is lost; start a fresh one, seeded from the step count.
            env.seed(int(np.random.SeedSequence([self.seed, model.num_timesteps]).generate_state(1)[0]))
            return model
        return ASRNDQN(
            "MlpPolicy",
            env,
            asrn=asrn,
            noise_timing=cfg.noise_timing,
            policy_kwargs={"net_arch": list(cfg.net_arch)},
            learning_rate=cfg.learning_rate,
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            gamma=cfg.gamma,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            target_update_interval=cfg.target_update_interval,
            seed=self.seed,
            device="cpu",
            verbose=0,
        )

    def train(self, progress: bool, stop_after: int | None) -> bool:
        from stable_baselines3.common.callbacks import BaseCallback
        from tqdm.auto import tqdm

        self._start = time.perf_counter()
        model = self._build()
        trainer = self
        target = self.config.steps if stop_after is None else min(stop_after, self.config.steps)
        remaining = target - model.num_timesteps
        self.num_timesteps = model.num_timesteps
        if remaining <= 0:
            return model.num_timesteps >= self.config.steps
        bar = tqdm(
            total=self.config.steps,
            initial=model.num_timesteps,
            desc=f"drive {self.variant} seed {self.seed}",
            disable=not progress,
            mininterval=5.0,
            unit="step",
        )

        class _Log(BaseCallback):
            def _on_step(self) -> bool:
                for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                    if done and "episode" in info:
                        trainer._record(info)
                bar.update(self.model.n_envs)
                n = self.model.num_timesteps
                if n % trainer.config.checkpoint_every == 0 and n < target:
                    trainer._checkpoint(self.model)
                return True

        # learn() counts the steps already done toward its schedules, so a resumed run keeps the
        # exploration schedule of an uninterrupted one.
        model.learn(remaining, callback=_Log(), reset_num_timesteps=model.num_timesteps == 0)
        bar.close()
        self.num_timesteps = model.num_timesteps
        finished = model.num_timesteps >= self.config.steps
        if not finished:
            self._checkpoint(model)
        return finished

    def _record(self, info: dict[str, Any]) -> None:
        length = int(info["episode"]["l"])
        crashed = bool(info.get("crashed", False)) and not bool(info.get("TimeLimit.truncated", False))
        self.episodes.append(
            {
                "variant": self.variant,
                "seed": self.seed,
                "episode": len(self.episodes),
                "steps": length,
                "seconds": length / self.policy_frequency,
                "crashed": int(crashed),
                "return": float(info["episode"]["r"]),
            }
        )

    def _checkpoint(self, model) -> None:
        """Write model, buffer and state; ``state.json`` is written last, so it always names a whole set."""
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        tag = f"{model.num_timesteps:09d}"
        model.save(self.ckpt_dir / f"model-{tag}.zip")
        model.save_replay_buffer(self.ckpt_dir / f"replay-{tag}.pkl")
        state = {
            "model": f"model-{tag}.zip",
            "replay": f"replay-{tag}.pkl",
            "num_timesteps": model.num_timesteps,
            "episodes": self.episodes,
            "seconds": self.wall_seconds(),
            "rng": _global_rng_state(),
        }
        write_json_atomic(self.ckpt_dir / "state.json", state)
        for old in self.ckpt_dir.iterdir():
            if old.name not in (state["model"], state["replay"], "state.json"):
                old.unlink()
        _write_run_csv(self.run_dir / "episodes.csv", self.episodes)


def _global_rng_state() -> dict[str, Any]:
    """SB3 draws exploration and replay samples from the global generators it seeds; keep them."""
    import torch as th

    # Read, not seeded: these are the streams SB3 itself seeds from the model seed.
    name, keys, pos, has_gauss, gauss = np.random.get_state()  # noqa: NPY002
    py_version, py_state, py_gauss = random.getstate()
    return {
        "numpy": [name, keys.tolist(), int(pos), int(has_gauss), float(gauss)],
        "python": [py_version, list(py_state), py_gauss],
        "torch": th.get_rng_state().tolist(),
    }


def _set_global_rng_state(state: dict[str, Any]) -> None:
    import torch as th

    name, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, gauss))  # noqa: NPY002
    version, py_state, py_gauss = state["python"]
    random.setstate((version, tuple(py_state), py_gauss))
    th.set_rng_state(th.tensor(state["torch"], dtype=th.uint8))


def _write_run_csv(path: Path, episodes: list[dict[str, Any]]) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=EPISODE_FIELDS)
        writer.writeheader()
        writer.writerows(episodes)
    os.replace(tmp, path)


# --------------------------------------------------------------------------------------------
# Analysis: reads only the CSV files
# --------------------------------------------------------------------------------------------


def metric_curve(seconds: Any) -> np.ndarray:
    """The paper's fig 7 metric of one run: max over the last 20 episodes, then a 30-episode box filter.

    Point ``i`` of the max is over episodes ``i-19 .. i`` (defined from episode 19 on); the box
    filter is in 'valid' mode, so a run of ``E`` episodes gives ``E - 19 - 29`` points.
    """
    x = np.asarray(seconds, dtype=np.float64)
    if x.size < LAST_EPISODES + BOX - 1:
        return np.empty(0)
    windows = np.lib.stride_tricks.sliding_window_view(x, LAST_EPISODES)
    longest = windows.max(axis=1)
    return np.convolve(longest, np.ones(BOX) / BOX, mode="valid")


def _final_metric(seconds: list[float]) -> float:
    curve = metric_curve(seconds)
    return float(curve[-1]) if curve.size else float("nan")


def read_episodes(out_dir: str | os.PathLike[str]) -> dict[tuple[str, int], list[dict[str, Any]]]:
    """Every run's episodes under ``out_dir/runs``, keyed by (variant, seed)."""
    runs: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for path in sorted((Path(out_dir) / "runs").glob("*_s*/episodes.csv")):
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        for row in rows:
            row["seed"], row["episode"], row["steps"] = int(row["seed"]), int(row["episode"]), int(row["steps"])
            row["seconds"], row["return"] = float(row["seconds"]), float(row["return"])
            row["crashed"] = int(row["crashed"])
        if rows:
            runs[(rows[0]["variant"], rows[0]["seed"])] = rows
    return runs


TAIL = 100
"""Episodes at the end of a run over which the secondary statistics are taken."""


def mean_curve(seconds: Any) -> np.ndarray:
    """Episode length (seconds) box-filtered over 30 episodes: a companion of :func:`metric_curve`
    that, unlike the longest drive, does not sit at the time limit once a single episode reaches it."""
    x = np.asarray(seconds, dtype=np.float64)
    if x.size < BOX:
        return np.empty(0)
    return np.convolve(x, np.ones(BOX) / BOX, mode="valid")


def write_report(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Gather the runs in ``out_dir`` into ``episodes.csv``, ``summary.json`` and ``drive.png``.

    Besides the paper's metric, each run's last ``TAIL`` episodes give its mean drive length, the
    fraction ended by a crash and the fraction that reached the time limit (where the longest
    drive saturates). Only finished runs enter the estimates and the figure: a run cut short has
    fewer episodes of a less trained agent, so its last values are not comparable.
    """
    from asrn.stats import bootstrap_ci

    out_dir = Path(out_dir)
    runs = read_episodes(out_dir)
    if not runs:
        raise ValueError(f"no runs found under {os.fspath(out_dir / 'runs')!r}")
    all_rows = [row for key in sorted(runs) for row in runs[key]]
    _write_run_csv(out_dir / "episodes.csv", all_rows)
    summary: dict[str, Any] = {
        "metric": f"longest drive (s) in the last {LAST_EPISODES} episodes, box filter {BOX}, final value",
        "env": ENV_ID,
        "estimate": "mean over the finished runs, 95% percentile bootstrap over seeds",
        "tail_episodes": TAIL,
        "variants": {},
    }
    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for (variant, seed), rows in sorted(runs.items()):
        done_file = out_dir / "runs" / f"{variant}_s{seed}" / "done.json"
        done = read_json(done_file, what="run summary") if done_file.exists() else None
        seconds = np.array([r["seconds"] for r in rows])
        crashed = np.array([r["crashed"] for r in rows], dtype=bool)
        curve = metric_curve(seconds)
        duration = float(done["config"]["duration"]) if done else float("nan")
        entry = summary["variants"].setdefault(variant, {"seeds": {}})
        entry["seeds"][str(seed)] = {
            "finished": done is not None,
            "steps": int(done["steps"]) if done else int(seconds.sum()),
            "episodes": len(rows),
            "duration_limit_s": duration,
            "final_metric": float(curve[-1]) if curve.size else None,
            "tail_mean_seconds": float(seconds[-TAIL:].mean()),
            "tail_crash_fraction": float(crashed[-TAIL:].mean()),
            "tail_time_limit_fraction": float((~crashed[-TAIL:]).mean()),
            "wall_seconds": float(done["seconds"]) if done else None,
        }
        if curve.size and done is not None:
            curves.setdefault(variant, []).append((curve, mean_curve(seconds)))
    for entry in summary["variants"].values():
        finished = [s for s in entry["seeds"].values() if s["finished"] and s["final_metric"] is not None]
        entry["n_seeds"] = len(finished)
        for key in ("final_metric", "tail_mean_seconds", "tail_crash_fraction", "tail_time_limit_fraction"):
            if finished:
                values = np.array([s[key] for s in finished])
                entry[key] = bootstrap_ci(values, np.mean, seed=0).to_dict()
    write_json_atomic(out_dir / "summary.json", summary)
    _plot(curves, out_dir / "drive.png")
    return summary


def _plot(curves: dict[str, list[tuple[np.ndarray, np.ndarray]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    colours = {"none": "tab:blue", "uniform": "tab:green", "asrn": "tab:red"}
    for k, (ax, offset, ylabel) in enumerate(
        (
            (axes[0], LAST_EPISODES + BOX - 1, f"longest drive in last {LAST_EPISODES} episodes (s), box {BOX}"),
            (axes[1], BOX, f"drive length (s), box {BOX}"),
        )
    ):
        for variant in VARIANTS:
            if variant not in curves:
                continue
            series = [c[k] for c in curves[variant]]
            n = min(len(c) for c in series)
            stack = np.stack([c[:n] for c in series])
            x = np.arange(n) + offset
            label = f"{variant} ({len(stack)} seed{'s' if len(stack) > 1 else ''})"
            ax.plot(x, stack.mean(axis=0), color=colours[variant], label=label)
            if len(stack) > 1:
                ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=colours[variant], alpha=0.2)
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        if ax.lines:
            ax.legend()
        else:
            msg = f"no finished run with {LAST_EPISODES + BOX - 1} episodes yet"
            ax.text(0.5, 0.5, msg, ha="center", transform=ax.transAxes)
    axes[0].set_title("the paper's fig 7 metric (mean over seeds, band min..max)", fontsize=10)
    axes[1].set_title("mean drive length (mean over seeds, band min..max)", fontsize=10)
    fig.suptitle(f"DQN on {ENV_ID}", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "drive", help="the driving experiment (fig 7) on highway-fast-v0: none, uniform or asrn (needs asrn[deep])"
    )
    p.add_argument("--variant", choices=VARIANTS, nargs="+", default=["asrn"], help="variant(s) to run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds to run (default 0)")
    p.add_argument("--steps", type=int, default=None, help=f"training steps per run (default {DriveConfig.steps})")
    p.add_argument("--duration", type=int, default=None, help="episode time limit, seconds (default 100)")
    p.add_argument("--noise-timing", choices=("replay", "store"), default="replay", help="ASRN noise timing")
    p.add_argument("--out", required=True, help="experiment directory (runs resume from checkpoints in it)")
    p.add_argument("--smoke", action="store_true", help="a tiny run (seconds), for tests")
    p.add_argument("--report-only", action="store_true", help="only redraw episodes.csv, summary.json, drive.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args) -> int:
    base = SMOKE if args.smoke else DriveConfig()
    overrides: dict[str, Any] = {"noise_timing": args.noise_timing}
    if args.steps is not None:
        overrides["steps"] = args.steps
    if args.duration is not None:
        overrides["duration"] = args.duration
    config = DriveConfig(**{**asdict(base), **overrides})
    if not args.report_only:
        for variant in args.variant:
            for seed in args.seeds:
                try:
                    res = run_seed(variant, seed, out_dir=args.out, config=config, progress=not args.no_progress)
                except RunLocked as err:
                    print(f"{variant} seed {seed}: skipped, {err}")
                    continue
                print(
                    f"{variant} seed {seed}: {res['episodes']} episodes in {res['steps']} steps, "
                    f"final metric {res['final_metric']:.2f} s, crashes {res['crash_fraction']:.2f} "
                    f"({res['seconds']:.0f} s)"
                )
    summary = write_report(args.out)
    for variant, entry in summary["variants"].items():
        est = entry.get("final_metric")
        if est is None:
            print(f"{variant}: no finished run with enough episodes for the metric")
        else:
            tail = entry["tail_mean_seconds"]
            crash = entry["tail_crash_fraction"]
            print(
                f"{variant}: final metric {est['value']:.2f} s [{est['low']:.2f}, {est['high']:.2f}]; last {TAIL} "
                f"episodes: mean drive {tail['value']:.1f} s [{tail['low']:.1f}, {tail['high']:.1f}], crashes "
                f"{crash['value']:.2f} [{crash['low']:.2f}, {crash['high']:.2f}] ({entry['n_seeds']} finished seed(s), "
                "95% bootstrap)"
            )
    print(f"wrote {os.fspath(Path(args.out) / 'summary.json')} and drive.png")
    return 0
