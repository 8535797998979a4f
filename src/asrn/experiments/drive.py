"""The driving experiment (paper fig 7) on highway-env's ``highway-fast-v0``.

The paper trained the AutonomousDrivingCookbook's DQN in AirSim; neither runs here (SPEC section 4),
so the car drives in highway-env instead, with the DQN settings its documentation gives for
``highway-fast-v0``: net_arch [256, 256], learning rate 5e-4, buffer 15000, learning starts 200,
batch 32, gamma 0.8, train_freq 1, gradient_steps 1, target update every 50 steps (other settings:
SB3's defaults). Variants (:mod:`asrn.experiments.deep`): ``none``, ``uniform`` (the paper's sigma
0.1), ``asrn``, and the controls ``uniform-matched`` and ``normalized``.

An episode ends with a crash or at the time limit ``duration`` (seconds; highway-fast takes one
decision per second, so seconds = steps / policy_frequency).

Two measures:

- the paper's, on training episodes: for each episode index the longest drive (seconds) among the
  last 20 episodes, box-filtered over 30 episodes ('valid' mode); its final value per run is
  ``final_metric``;
- greedy evaluation (the primary score, SPEC 7): every ``eval_every`` steps, ``eval_episodes``
  episodes with exploration off on fixed evaluation seeds (derived from the run's seed only, so the
  variants of one seed drive the same evaluation roads); a run's ``eval_mean_seconds`` is the mean
  drive length over its last three evaluations.

Per variant ``summary.json`` holds the interquartile mean over seeds of both with a bootstrap
interval and, for ``asrn``, the probability of improvement over each other variant (rliable's
definitions, :mod:`asrn.stats`).

Layout of ``--out DIR``::

    DIR/runs/<variant>_s<seed>/episodes.csv      one run's training episodes
    DIR/runs/<variant>_s<seed>/evaluations.csv   its greedy evaluations
    DIR/runs/<variant>_s<seed>/checkpoint/       model (SB3 zip, with the ASRN state as JSON inside),
                                                 replay buffer (npz), state.json (RNG states, logs)
    DIR/runs/<variant>_s<seed>/done.json         written when the run has finished
    DIR/episodes.csv, DIR/evaluations.csv        every run in DIR
    DIR/drive.png, DIR/drive-seeds.png, DIR/summary.json   redrawn from the CSV files alone

A run that is interrupted resumes from its last checkpoint (the partial episode at the checkpoint is
dropped, the environment is reseeded from the seed and the step count); a finished run is skipped.
The model zip is SB3's own format, which (like ``torch.load``) must only be loaded from a trusted
directory; everything else in a checkpoint is JSON or npz, read without unpickling, and every file
name a checkpoint names must lie inside its own folder.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import OutputDir, read_json, write_csv_atomic, write_json_atomic
from asrn._validate import check_int, check_real, check_seed
from asrn.experiments.deep import (
    DeepConfig,
    check_variant,
    make_model,
    noise_record,
    require_deep,
    set_vec_normalize_state,
    vec_normalize_state,
    wrap_env,
    wrap_vec_env,
)

ENV_ID = "highway-fast-v0"
DRIVE_VARIANTS = ("none", "uniform", "uniform-matched", "normalized", "asrn")
_DEEP_MODULES = ("torch", "stable_baselines3", "highway_env")
"""What the drive needs of the deep extra."""
EPISODE_FIELDS = ("variant", "seed", "episode", "steps", "seconds", "crashed", "return")
EVAL_FIELDS = ("variant", "seed", "step", "episode", "seconds", "crashed", "return")
LAST_EPISODES = 20
"""The metric's window: the longest drive among the last 20 episodes (paper fig 7)."""
BOX = 30
"""The metric's box filter, in episodes (paper fig 7)."""
LAST_EVALUATIONS = 3
"""``eval_mean_seconds`` averages the episodes of a run's last three evaluations."""
TAIL = 100
"""Episodes at the end of a run over which the secondary statistics are taken."""
_EVAL_STREAM = 0xE7A1


@dataclass(frozen=True)
class DriveConfig(DeepConfig):
    """One driving run's settings. DQN settings: highway-env's documented ``highway-fast-v0`` ones."""

    duration: int = 100
    """Episode time limit in seconds (highway-env ``duration``)."""
    checkpoint_every: int = 2000
    """Steps between checkpoints."""
    eval_every: int = 5000
    """Steps between greedy evaluations (0: none)."""
    eval_episodes: int = 5
    """Episodes per greedy evaluation."""
    net_width: int = 256
    learning_rate: float = 5e-4
    buffer_size: int = 15000
    learning_starts: int = 200
    batch_size: int = 32
    gamma: float = 0.8
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 50

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("duration", self.duration, minimum=1, strict=True)
        check_int("checkpoint_every", self.checkpoint_every, minimum=1, strict=True)
        check_int("eval_every", self.eval_every, minimum=0, strict=True)
        check_int("eval_episodes", self.eval_episodes, minimum=1, strict=True)
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps", "target_update_interval"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        check_int("learning_starts", self.learning_starts, minimum=0, strict=True)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        if self.net_depth < 1:
            raise ValueError(f"net_depth must be an integer >= 1, got {self.net_depth}")

    def learned_transitions(self) -> int:
        """Replayed samples over the run: ``batch_size`` per gradient step."""
        updates = max(self.steps - self.learning_starts, 0) * self.gradient_steps // self.train_freq
        return updates * self.batch_size

    def dqn_kwargs(self) -> dict[str, Any]:
        """SB3 DQN's own hyper-parameters."""
        names = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma", "train_freq")
        kwargs = {n: getattr(self, n) for n in names}
        kwargs.update(gradient_steps=self.gradient_steps, target_update_interval=self.target_update_interval)
        return kwargs


SMOKE = DriveConfig(
    steps=80,
    duration=20,
    learning_starts=20,
    buffer_size=500,
    batch_size=8,
    checkpoint_every=40,
    eval_every=40,
    eval_episodes=1,
    net_width=16,
    net_depth=1,
)
"""A seconds-long run of the same code path (``--smoke``)."""


# --------------------------------------------------------------------------------------------
# Environments
# --------------------------------------------------------------------------------------------


def make_env(variant: str, seed: int, config: DriveConfig):
    """highway-fast with the time limit ``duration``, Monitor-wrapped (raw returns), variant wrapper outside."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the environments)
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(ENV_ID, config={"duration": config.duration})
    return wrap_env(Monitor(env), variant, config, seed)


def evaluation_seeds(seed: int, episodes: int) -> list[int]:
    """The fixed evaluation seeds of a run: they depend on the run's seed only, not its variant."""
    return [int(s) for s in np.random.SeedSequence([check_seed(seed), _EVAL_STREAM]).generate_state(episodes)]


def evaluate(model: Any, env: Any, seeds: list[int], policy_frequency: float) -> list[dict[str, Any]]:
    """One greedy evaluation: an episode per seed, exploration off; seconds, crash and raw return."""
    out = []
    for k, s in enumerate(seeds):
        obs, _ = env.reset(seed=s)
        steps, ret, done, crashed = 0, 0.0, False, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(int(action))
            steps, ret, done = steps + 1, ret + float(reward), terminated or truncated
            crashed = bool(info.get("crashed", False)) and not truncated
        out.append({"episode": k, "seconds": steps / policy_frequency, "crashed": int(crashed), "return": ret})
    return out


# --------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------


def run_seed(
    variant: str,
    seed: int,
    out_dir: str | os.PathLike[str] = "runs/drive",
    config: DriveConfig | None = None,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict[str, Any]:
    """Train one run (resuming from its checkpoint), write its episodes; return its scalar results.

    Args:
        variant: one of :data:`DRIVE_VARIANTS`.
        seed: the run's seed, an integer in ``[0, 2^63)`` (model, environment, noise, evaluation).
        out_dir: the experiment directory (the run lives in ``out_dir/runs/<variant>_s<seed>``).
        config: the run's settings (default :class:`DriveConfig`).
        progress: show a tqdm bar.
        stop_after: stop (with a checkpoint) once this many steps are done, as an interruption would;
            for tests of resuming.

    Returns:
        ``{"variant", "seed", "steps", "episodes", "final_metric", "eval_mean_seconds",
        "crash_fraction", "asrn_noised", "asrn_noise_var_sum", "asrn_noise_rms", "seconds",
        "finished", "config"}``.
    """
    config = config if config is not None else DriveConfig()
    check_variant(variant, config, DRIVE_VARIANTS)
    seed = check_seed(seed)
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
        result = trainer.result(finished)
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


_CHECKPOINT_NAME = re.compile(r"(model|replay)-\d{9}\.(zip|npz)")


def _checkpoint_file(ckpt_dir: Path, name: Any, kind: str) -> Path:
    """A file named by ``state.json``: a plain name of the expected form, inside ``ckpt_dir``."""
    suffix = {"model": "zip", "replay": "npz"}[kind]
    if not isinstance(name, str) or not _CHECKPOINT_NAME.fullmatch(name) or not name.startswith(kind):
        raise ValueError(f"checkpoint state names an unexpected {kind} file {name!r} (expected {kind}-<step>.{suffix})")
    path = ckpt_dir / name
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"checkpoint {kind} file {os.fspath(path)!r} is missing or not a plain file")
    return path


class _Trainer:
    """Builds or restores the model of one run and trains it with checkpoints and evaluations."""

    def __init__(self, variant: str, seed: int, config: DriveConfig, run_dir: Path):
        self.variant, self.seed, self.config, self.run_dir = variant, seed, config, run_dir
        self.ckpt_dir = run_dir / "checkpoint"
        self.episodes: list[dict[str, Any]] = []
        self.evaluations: list[dict[str, Any]] = []
        self.previous_seconds = 0.0
        """Wall time spent by earlier processes on this run (from the checkpoint)."""
        self.num_timesteps = 0
        self.model: Any = None
        self._start = time.perf_counter()

    def wall_seconds(self) -> float:
        return self.previous_seconds + (time.perf_counter() - self._start)

    def _build(self):
        import torch as th
        from stable_baselines3.common.vec_env import DummyVecEnv

        from asrn.learners.dqn import ASRNDQN

        th.set_num_threads(self.config.torch_threads)
        cfg = self.config
        venv = wrap_vec_env(DummyVecEnv([lambda: make_env(self.variant, self.seed, cfg)]), self.variant, cfg.gamma)
        self.policy_frequency = float(venv.envs[0].unwrapped.config["policy_frequency"])
        self.eval_env = make_env("none", self.seed, cfg)
        state_file = self.ckpt_dir / "state.json"
        if state_file.exists():
            return self._restore(read_json(state_file, what="checkpoint state"), venv, ASRNDQN)
        return make_model(
            ASRNDQN, self.variant, venv, cfg, self.seed, noise_timing=cfg.noise_timing, **cfg.dqn_kwargs()
        )

    def _restore(self, state: dict[str, Any], venv: Any, algo: type):
        if not isinstance(state, dict):
            raise ValueError(f"checkpoint state in {os.fspath(self.ckpt_dir)!r} is not an object")
        model = algo.load(_checkpoint_file(self.ckpt_dir, state.get("model"), "model"), env=venv, device="cpu")
        load_replay_npz(model.replay_buffer, _checkpoint_file(self.ckpt_dir, state.get("replay"), "replay"))
        set_vec_normalize_state(model.get_vec_normalize_env(), state.get("vec_normalize"))
        self.episodes = list(state["episodes"])
        self.evaluations = list(state.get("evaluations", []))
        self.previous_seconds = float(state["seconds"])
        _set_global_rng_state(state["rng"])
        # The episode in progress at the checkpoint is lost; start a fresh one, seeded from the step count.
        venv.seed(int(np.random.SeedSequence([self.seed, model.num_timesteps]).generate_state(1)[0]))
        return model

    def train(self, progress: bool, stop_after: int | None) -> bool:
        from tqdm.auto import tqdm

        self._start = time.perf_counter()
        model = self.model = self._build()
        self.target = self.config.steps if stop_after is None else min(stop_after, self.config.steps)
        remaining = self.target - model.num_timesteps
        self.num_timesteps = model.num_timesteps
        if remaining <= 0:
            return model.num_timesteps >= self.config.steps
        self.bar = tqdm(
            total=self.config.steps,
            initial=model.num_timesteps,
            desc=f"drive {self.variant} seed {self.seed}",
            disable=not progress,
            mininterval=5.0,
            unit="step",
        )
        # learn() counts the steps already done toward its schedules, so a resumed run keeps the
        # exploration schedule of an uninterrupted one.
        model.learn(remaining, callback=_drive_callback(self), reset_num_timesteps=model.num_timesteps == 0)
        self.bar.close()
        self.num_timesteps = model.num_timesteps
        finished = model.num_timesteps >= self.config.steps
        if not finished:
            self.checkpoint()
        return finished

    def on_step(self, dones: Any, infos: Any, num_timesteps: int, n_envs: int) -> None:
        """After every environment step: record finished episodes, evaluate, checkpoint."""
        for done, info in zip(dones, infos, strict=True):
            if done and "episode" in info:
                self._record(info)
        self.bar.update(n_envs)
        every = self.config.eval_every
        if every and num_timesteps % every == 0:
            self._evaluate(num_timesteps)
        if num_timesteps % self.config.checkpoint_every == 0 and num_timesteps < self.target:
            self.checkpoint()

    def _evaluate(self, step: int) -> None:
        seeds = evaluation_seeds(self.seed, self.config.eval_episodes)
        for row in evaluate(self.model, self.eval_env, seeds, self.policy_frequency):
            self.evaluations.append({"variant": self.variant, "seed": self.seed, "step": step, **row})
        write_csv_atomic(self.run_dir / "evaluations.csv", self.evaluations, EVAL_FIELDS)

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

    def checkpoint(self) -> None:
        """Write model, buffer and state; ``state.json`` is written last, so it always names a whole set."""
        model = self.model
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        tag = f"{model.num_timesteps:09d}"
        model.save(self.ckpt_dir / f"model-{tag}.zip")
        save_replay_npz(model.replay_buffer, self.ckpt_dir / f"replay-{tag}.npz")
        state = {
            "model": f"model-{tag}.zip",
            "replay": f"replay-{tag}.npz",
            "num_timesteps": model.num_timesteps,
            "episodes": self.episodes,
            "evaluations": self.evaluations,
            "seconds": self.wall_seconds(),
            "rng": _global_rng_state(),
            "vec_normalize": vec_normalize_state(model.get_vec_normalize_env()),
        }
        write_json_atomic(self.ckpt_dir / "state.json", state)
        for old in self.ckpt_dir.iterdir():
            if old.name not in (state["model"], state["replay"], "state.json"):
                old.unlink()
        self._write_csvs()

    def _write_csvs(self) -> None:
        write_csv_atomic(self.run_dir / "episodes.csv", self.episodes, EPISODE_FIELDS)
        write_csv_atomic(self.run_dir / "evaluations.csv", self.evaluations, EVAL_FIELDS)

    def result(self, finished: bool) -> dict[str, Any]:
        """The run's scalar results (also written as ``done.json`` when it has finished)."""
        self._write_csvs()
        episodes = self.episodes
        return {
            "variant": self.variant,
            "seed": self.seed,
            "steps": self.num_timesteps,
            "episodes": len(episodes),
            "final_metric": _final_metric([e["seconds"] for e in episodes]),
            "eval_mean_seconds": eval_mean_seconds(self.evaluations),
            "crash_fraction": float(np.mean([e["crashed"] for e in episodes])) if episodes else float("nan"),
            **noise_record(self.model),
            "seconds": self.wall_seconds(),
            "finished": finished,
            "config": asdict(self.config),
        }


def _drive_callback(trainer: _Trainer):
    from stable_baselines3.common.callbacks import BaseCallback

    class DriveCallback(BaseCallback):
        """Hands every step to the trainer (episodes, evaluations, checkpoints)."""

        def _on_step(self) -> bool:
            trainer.on_step(self.locals["dones"], self.locals["infos"], self.model.num_timesteps, self.model.n_envs)
            return True

    return DriveCallback()


# --------------------------------------------------------------------------------------------
# Checkpoint data: plain arrays and JSON, never unpickled
# --------------------------------------------------------------------------------------------

_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_npz(buffer: Any, path: Path) -> None:
    """An SB3 ``ReplayBuffer`` as plain arrays (npz), written atomically."""
    from asrn._io import atomic_write

    arrays = {k: getattr(buffer, k) for k in _BUFFER_ARRAYS if getattr(buffer, k, None) is not None}
    arrays["pos"] = np.array(buffer.pos, dtype=np.int64)
    arrays["full"] = np.array(buffer.full, dtype=np.bool_)
    with atomic_write(path, "wb") as fh:
        np.savez(fh, **arrays)


def load_replay_npz(buffer: Any, path: Path) -> None:
    """Fill ``buffer`` from :func:`save_replay_npz`'s file, checking every array's shape and dtype."""
    with np.load(path, allow_pickle=False) as data:
        for k in _BUFFER_ARRAYS:
            mine = getattr(buffer, k, None)
            if mine is None:
                continue
            if k not in data.files:
                raise ValueError(f"replay buffer file {os.fspath(path)!r} lacks {k!r}")
            arr = data[k]
            if arr.shape != mine.shape or arr.dtype != mine.dtype:
                raise ValueError(
                    f"replay buffer file {os.fspath(path)!r}: {k} has shape {arr.shape} {arr.dtype}, "
                    f"expected {mine.shape} {mine.dtype}"
                )
            setattr(buffer, k, arr.copy())
        buffer.pos = check_int("pos", int(data["pos"]), minimum=0)
        if buffer.pos >= buffer.buffer_size:
            raise ValueError(f"replay buffer file {os.fspath(path)!r}: pos {buffer.pos} out of range")
        buffer.full = bool(data["full"])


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


# --------------------------------------------------------------------------------------------
# Measures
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


def mean_curve(seconds: Any) -> np.ndarray:
    """Episode length (seconds) box-filtered over 30 episodes: a companion of :func:`metric_curve`
    that, unlike the longest drive, does not sit at the time limit once a single episode reaches it."""
    x = np.asarray(seconds, dtype=np.float64)
    if x.size < BOX:
        return np.empty(0)
    return np.convolve(x, np.ones(BOX) / BOX, mode="valid")


def eval_mean_seconds(evaluations: list[dict[str, Any]]) -> float:
    """Mean greedy drive length over the episodes of the last :data:`LAST_EVALUATIONS` evaluations."""
    steps = sorted({int(e["step"]) for e in evaluations})[-LAST_EVALUATIONS:]
    chosen = [float(e["seconds"]) for e in evaluations if int(e["step"]) in steps]
    return float(np.mean(chosen)) if chosen else float("nan")


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "drive", help="the driving experiment (fig 7) on highway-fast-v0, with its controls (needs asrn[deep])"
    )
    p.add_argument("--variant", choices=DRIVE_VARIANTS, nargs="+", default=["asrn"], help="variant(s) to run")
    p.add_argument("--seeds", type=int, default=1, help="how many seeds to run (default 1)")
    p.add_argument("--seed-start", type=int, default=0, help="the first seed (default 0): seeds S .. S+N-1")
    p.add_argument("--steps", type=int, default=None, help=f"training steps per run (default {DriveConfig.steps})")
    p.add_argument("--duration", type=int, default=None, help="episode time limit, seconds (default 100)")
    p.add_argument("--noise-timing", choices=("replay", "store"), default="replay", help="ASRN noise timing")
    p.add_argument("--matched-sigma", type=float, default=None, help="sigma of uniform-matched (from asrn runs)")
    p.add_argument("--out", required=True, help="experiment directory (runs resume from checkpoints in it)")
    p.add_argument("--smoke", action="store_true", help="a seconds-long run of the same code path")
    p.add_argument("--report-only", action="store_true", help="only redraw the CSVs, summary.json and figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _config_from_args(args) -> DriveConfig:
    base = SMOKE if args.smoke else DriveConfig()
    overrides: dict[str, Any] = {"noise_timing": args.noise_timing}
    for name in ("steps", "duration", "matched_sigma"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    return replace(base, **overrides)


def _main(args) -> int:
    from asrn.experiments.drive_report import REPORT_FILES, print_summary, write_report

    require_deep("the drive", _DEEP_MODULES)
    check_int("--seeds", args.seeds, minimum=1)
    seeds = [check_seed(args.seed_start + k, "--seed-start + k") for k in range(args.seeds)]
    config = _config_from_args(args)
    out = OutputDir(args.out, force=True)
    out.own_tree("runs")
    out.claim(*REPORT_FILES)  # a file of the user's there is refused now, not after hours of training
    if not args.report_only:
        for variant in args.variant:
            check_variant(variant, config, DRIVE_VARIANTS)
        for variant in args.variant:
            for seed in seeds:
                _run_and_print(variant, seed, out.path, config, progress=not args.no_progress)
    print_summary(write_report(out))
    return 0


def _run_and_print(variant: str, seed: int, out_dir: Path, config: DriveConfig, progress: bool) -> None:
    try:
        res = run_seed(variant, seed, out_dir=out_dir, config=config, progress=progress)
    except RunLocked as err:
        print(f"{variant} seed {seed}: skipped, {err}")
        return
    print(
        f"{variant} seed {seed}: {res['episodes']} episodes in {res['steps']} steps, final metric "
        f"{res['final_metric']:.2f} s, greedy evaluation {res['eval_mean_seconds']:.2f} s, "
        f"crashes {res['crash_fraction']:.2f} ({res['seconds']:.0f} s)"
    )


# --------------------------------------------------------------------------------------------
# Sweep entry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DriveParams(DriveConfig):
    """One driving run in a sweep: :class:`DriveConfig`'s fields, the variant, and ``out_dir``, the
    experiment directory where the run keeps its checkpoints (on the worker that runs it)."""

    variant: str = "asrn"
    out_dir: str = "runs/drive"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_variant(self.variant, self, DRIVE_VARIANTS)
        if not self.out_dir.strip():
            raise ValueError("out_dir must name a folder")
        require_deep("the drive", _DEEP_MODULES)

    def config(self) -> DriveConfig:
        values = {k: v for k, v in asdict(self).items() if k not in ("variant", "out_dir")}
        return DriveConfig(**values)


_NOT_RESULTS = {"variant", "seed", "seconds", "config", "steps", "finished"}


def run_drive(params: DriveParams, seed: int | np.random.SeedSequence) -> dict[str, Any]:
    """One run of :func:`run_seed` for a sweep (resuming from its own checkpoint): its scalar results,
    without those that repeat a parameter and without wall-clock time (which differs between machines)."""
    if isinstance(seed, np.random.SeedSequence):
        seed = int(seed.generate_state(1, np.uint64)[0] >> np.uint64(1))
    result = run_seed(params.variant, seed, out_dir=params.out_dir, config=params.config(), progress=False)
    return {k: v for k, v in result.items() if k not in _NOT_RESULTS}


def _register_sweep_entry() -> None:
    from asrn.experiments.registry import Experiment, register_experiment

    register_experiment(
        Experiment(
            name="drive",
            params_class=DriveParams,
            run=run_drive,
            description="DQN driving on highway-fast-v0 (fig 7): none, uniform, uniform-matched, normalized, asrn",
        )
    )


_register_sweep_entry()


__all__ = [
    "DRIVE_VARIANTS",
    "SMOKE",
    "DriveConfig",
    "DriveParams",
    "eval_mean_seconds",
    "evaluate",
    "evaluation_seeds",
    "load_replay_npz",
    "make_env",
    "metric_curve",
    "run_drive",
    "run_seed",
    "save_replay_npz",
]
