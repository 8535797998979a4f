"""One driving run: train DQN on ``highway-fast-v0`` with checkpoints and greedy evaluations.

An episode ends with a crash or at the time limit ``duration`` (seconds; highway-fast takes one
decision per second, so seconds = steps / policy_frequency). Every ``eval_every`` steps
``eval_episodes`` episodes are driven with exploration off on fixed evaluation seeds, derived from
the run's seed only, so the variants of one seed drive the same evaluation roads.

A run lives in ``DIR/runs/<variant>_s<seed>/`` (``episodes.csv``, ``evaluations.csv``,
``checkpoint/``, and ``done.json`` once it has finished). An interrupted run resumes from its last
checkpoint (the partial episode at the checkpoint is dropped, the environment reseeded from the
seed and the step count); a finished run is not trained again. Both hold the settings they were
trained with: a run asked for with other settings (:func:`~asrn.experiments.drive.config.run_settings`)
is refused (:class:`RunSettingsChanged`), or with ``force`` discarded and trained afresh, so a
result always describes the settings asked for. One process at a time trains a run (:class:`RunLocked`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import DirBusyError, DirLock, UsageError, read_json, write_csv_atomic, write_json_atomic
from asrn._validate import check_seed
from asrn.experiments.deep import check_variant, make_model, make_vec_env, noise_record, wrap_env
from asrn.experiments.drive.checkpoint import load_checkpoint, read_state, save_checkpoint
from asrn.experiments.drive.config import (
    DRIVE_VARIANTS,
    ENV_ID,
    EPISODE_FIELDS,
    EVAL_FIELDS,
    DriveConfig,
    settings_changes,
)
from asrn.experiments.drive.measures import eval_mean_seconds, final_metric

_EVAL_STREAM = 0xE7A1
DONE = "done.json"
_RUN_FILES = (DONE, "episodes.csv", "evaluations.csv", "lock")
"""What a run folder holds besides its ``checkpoint/`` folder and its lock (``lock``: the pid file
of the lock asrn 0.1.0 took)."""


class RunLocked(DirBusyError, RuntimeError):
    """Another live process is training this run (it holds the run folder's
    :class:`~asrn._io.DirLock`)."""


@contextlib.contextmanager
def _run_lock(run_dir: Path, variant: str, seed: int) -> Iterator[None]:
    """Hold the run folder's lock (:class:`asrn._io.DirLock`) while the run trains."""
    lock = DirLock(run_dir, command=f"asrn drive {variant} seed {seed}")
    try:
        lock.acquire()
    except DirBusyError as err:
        raise RunLocked(f"run {os.fspath(run_dir)!r} is being trained: {err}", err.holder) from None
    try:
        yield
    finally:
        lock.release()


class RunSettingsChanged(UsageError, ValueError):
    """A run folder holds a run (finished, or a checkpoint) of other settings than those asked for."""


# --------------------------------------------------------------------------------------------
# Environments
# --------------------------------------------------------------------------------------------


def _highway(config: DriveConfig) -> Any:
    """highway-fast with the time limit ``duration``, Monitor-wrapped (raw returns)."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the environments)
    from stable_baselines3.common.monitor import Monitor

    return Monitor(gym.make(ENV_ID, config={"duration": config.duration}))


def make_env(variant: str, seed: int, config: DriveConfig):
    """highway-fast with the time limit ``duration``, Monitor-wrapped (raw returns), variant wrapper outside."""
    return wrap_env(_highway(config), variant, config, seed)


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
    force: bool = False,
) -> dict[str, Any]:
    """Train one run (resuming from its checkpoint), write its episodes; return its scalar results.

    Args:
        variant: one of :data:`~asrn.experiments.drive.config.DRIVE_VARIANTS`.
        seed: the run's seed, an integer in ``[0, 2^63)`` (model, environment, noise, evaluation).
        out_dir: the experiment directory (the run lives in ``out_dir/runs/<variant>_s<seed>``).
        config: the run's settings (default :class:`~asrn.experiments.drive.config.DriveConfig`).
        progress: show a tqdm bar.
        stop_after: stop (with a checkpoint) once this many steps are done, as an interruption would;
            for tests of resuming.
        force: a finished run or checkpoint of other settings is discarded and the run trained
            afresh (without it such a run is refused with :class:`RunSettingsChanged`).

    Returns:
        ``{"variant", "seed", "steps", "episodes", "final_metric", "eval_mean_seconds",
        "crash_fraction", "asrn_noised", "asrn_noise_var_sum", "asrn_noise_rms", "seconds",
        "finished", "config"}``.
    """
    config = config if config is not None else DriveConfig()
    check_variant(variant, config, DRIVE_VARIANTS)
    seed = check_seed(seed)
    run_dir = Path(out_dir) / "runs" / f"{variant}_s{seed}"
    done = _finished_run(run_dir, variant, config, force, discard=False)
    if done is not None:
        return done
    run_dir.mkdir(parents=True, exist_ok=True)
    with _run_lock(run_dir, variant, seed):
        done = _finished_run(run_dir, variant, config, force)  # finished by another process meanwhile?
        if done is not None:
            return done
        state = _checkpoint_state(run_dir, variant, config, force)
        trainer = _Trainer(variant, seed, config, run_dir)
        finished = trainer.train(progress=progress, stop_after=stop_after, state=state)
        result = trainer.result(finished)
        if finished:
            write_json_atomic(run_dir / DONE, result)
            shutil.rmtree(run_dir / "checkpoint", ignore_errors=True)
    return result


def check_run(out_dir: str | os.PathLike[str], variant: str, seed: int, config: DriveConfig) -> None:
    """Refuse (:class:`RunSettingsChanged`) a finished run or checkpoint of ``variant`` and ``seed``
    in ``out_dir`` of other settings than ``config``: what :func:`run_seed` refuses, checked before
    any run trains."""
    run_dir = Path(out_dir) / "runs" / f"{variant}_s{check_seed(seed)}"
    _finished_run(run_dir, variant, config, force=False)
    _checkpoint_state(run_dir, variant, config, force=False)


def _finished_run(
    run_dir: Path, variant: str, config: DriveConfig, force: bool, discard: bool = True
) -> dict[str, Any] | None:
    """The finished run's ``done.json`` when it has the settings asked for; ``None`` when there is
    none, or one of other settings and ``force`` (discarded with ``discard``: under the run's lock)."""
    done_file = run_dir / DONE
    if not done_file.exists():
        return None
    done = read_json(done_file, what="run summary")
    recorded = done.get("config") if isinstance(done, dict) else None
    changes = settings_changes(recorded, variant, config)
    if not changes:
        return done
    if not force:
        raise _changed(run_dir, "a finished run", changes)
    if discard:
        discard_run(run_dir)
    return None


def _checkpoint_state(run_dir: Path, variant: str, config: DriveConfig, force: bool) -> dict[str, Any] | None:
    """The checkpoint to resume from, checked against the settings asked for (a checkpoint from
    before checkpoints recorded their settings is taken as it is)."""
    state = read_state(run_dir / "checkpoint")
    if state is None or "config" not in state:
        return state
    changes = settings_changes(state["config"], variant, config)
    if not changes:
        return state
    if not force:
        raise _changed(run_dir, "a checkpoint", changes)
    discard_run(run_dir)
    return None


def _changed(run_dir: Path, what: str, changes: list[str]) -> RunSettingsChanged:
    return RunSettingsChanged(
        f"{os.fspath(run_dir)!r} holds {what} of other settings ({'; '.join(changes)}); "
        "pass --force (force=True) to discard it and train afresh, or choose another --out"
    )


def discard_run(run_dir: Path) -> None:
    """Remove what a run wrote in ``run_dir`` (its files and checkpoint), nothing else."""
    for name in _RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "checkpoint", ignore_errors=True)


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

    def _build(self, state: dict[str, Any] | None):
        import torch as th

        from asrn.learners.dqn import ASRNDQN

        th.set_num_threads(self.config.torch_threads)
        cfg = self.config
        venv = make_vec_env(lambda: _highway(cfg), self.variant, cfg, self.seed, cfg.gamma)
        self.policy_frequency = float(venv.envs[0].unwrapped.config["policy_frequency"])
        self.eval_env = make_env("none", self.seed, cfg)
        if state is not None:
            return self._restore(state, venv, ASRNDQN)
        return make_model(
            ASRNDQN, self.variant, venv, cfg, self.seed, noise_timing=cfg.noise_timing, **cfg.dqn_kwargs()
        )

    def _restore(self, state: dict[str, Any], venv: Any, algo: type):
        model = load_checkpoint(self.ckpt_dir, state, venv, algo)
        self.episodes = list(state["episodes"])
        self.evaluations = list(state.get("evaluations", []))
        self.previous_seconds = float(state["seconds"])
        # The episode in progress at the checkpoint is lost; start a fresh one, seeded from the step count.
        venv.seed(int(np.random.SeedSequence([self.seed, model.num_timesteps]).generate_state(1)[0]))
        return model

    def train(self, progress: bool, stop_after: int | None, state: dict[str, Any] | None = None) -> bool:
        """Train to ``config.steps`` (or ``stop_after``), from the checkpoint ``state`` if given."""
        from tqdm.auto import tqdm

        self._start = time.perf_counter()
        model = self.model = self._build(state)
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
        """Write model, buffer and state (:func:`~asrn.experiments.drive.checkpoint.save_checkpoint`)."""
        record = {
            "episodes": self.episodes,
            "evaluations": self.evaluations,
            "seconds": self.wall_seconds(),
            "config": asdict(self.config),
        }
        save_checkpoint(self.ckpt_dir, self.model, record)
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
            "final_metric": final_metric([e["seconds"] for e in episodes]),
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


__all__ = [
    "RunLocked",
    "RunSettingsChanged",
    "check_run",
    "discard_run",
    "evaluate",
    "evaluation_seeds",
    "make_env",
    "run_seed",
]
