"""A drive run's checkpoint: plain arrays and JSON, never unpickled (but SB3's own model zip).

``DIR/runs/<variant>_s<seed>/checkpoint/`` holds

- ``model-<step>.zip``: the model in SB3's own format, the ASRN state as JSON inside it; like
  ``torch.load`` it must only be loaded from a trusted directory;
- ``replay-<step>.npz``: the replay buffer as plain arrays (:func:`save_replay_npz`);
- ``state.json``: written last, so that it always names a whole set: the two file names, the step,
  the episodes and evaluations so far, the wall time, the global RNG states SB3 draws from, the
  ``VecNormalize`` statistics and the run's settings (``config``, checked on resume).

Every file name ``state.json`` names must be a plain name of the expected form inside the folder
(:func:`checkpoint_file`).
"""

from __future__ import annotations

import os
import random
import re
from pathlib import Path
from typing import Any

import numpy as np

from asrn._io import atomic_write, read_json, write_json_atomic
from asrn._validate import check_int
from asrn.experiments.deep import set_vec_normalize_state, vec_normalize_state

STATE = "state.json"
_CHECKPOINT_NAME = re.compile(r"(model|replay)-\d{9}\.(zip|npz)")


def checkpoint_file(ckpt_dir: Path, name: Any, kind: str) -> Path:
    """A file named by ``state.json``: a plain name of the expected form, inside ``ckpt_dir``."""
    suffix = {"model": "zip", "replay": "npz"}[kind]
    if not isinstance(name, str) or not _CHECKPOINT_NAME.fullmatch(name) or not name.startswith(kind):
        raise ValueError(f"checkpoint state names an unexpected {kind} file {name!r} (expected {kind}-<step>.{suffix})")
    path = ckpt_dir / name
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"checkpoint {kind} file {os.fspath(path)!r} is missing or not a plain file")
    return path


def read_state(ckpt_dir: Path) -> dict[str, Any] | None:
    """The checkpoint's ``state.json`` (``None`` when there is none)."""
    path = ckpt_dir / STATE
    if not path.exists():
        return None
    state = read_json(path, what="checkpoint state")
    if not isinstance(state, dict):
        raise ValueError(f"checkpoint state in {os.fspath(ckpt_dir)!r} is not an object")
    return state


def save_checkpoint(ckpt_dir: Path, model: Any, record: dict[str, Any]) -> None:
    """Write ``model``, its replay buffer and ``state.json`` (with ``record``: the run's own fields),
    then remove the files of the previous checkpoint."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    tag = f"{model.num_timesteps:09d}"
    model.save(ckpt_dir / f"model-{tag}.zip")
    save_replay_npz(model.replay_buffer, ckpt_dir / f"replay-{tag}.npz")
    state = {
        "model": f"model-{tag}.zip",
        "replay": f"replay-{tag}.npz",
        "num_timesteps": model.num_timesteps,
        **record,
        "rng": global_rng_state(),
        "vec_normalize": vec_normalize_state(model.get_vec_normalize_env()),
    }
    write_json_atomic(ckpt_dir / STATE, state)
    for old in ckpt_dir.iterdir():
        if old.name not in (state["model"], state["replay"], STATE):
            old.unlink()


def load_checkpoint(ckpt_dir: Path, state: dict[str, Any], venv: Any, algo: type) -> Any:
    """The model ``state`` names, with its replay buffer, ``VecNormalize`` statistics and the global
    RNG states restored."""
    model = algo.load(checkpoint_file(ckpt_dir, state.get("model"), "model"), env=venv, device="cpu")
    load_replay_npz(model.replay_buffer, checkpoint_file(ckpt_dir, state.get("replay"), "replay"))
    set_vec_normalize_state(model.get_vec_normalize_env(), state.get("vec_normalize"))
    set_global_rng_state(state["rng"])
    return model


_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_npz(buffer: Any, path: Path) -> None:
    """An SB3 ``ReplayBuffer`` as plain arrays (npz), written atomically."""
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


def global_rng_state() -> dict[str, Any]:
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


def set_global_rng_state(state: dict[str, Any]) -> None:
    import torch as th

    name, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, gauss))  # noqa: NPY002
    version, py_state, py_gauss = state["python"]
    random.setstate((version, tuple(py_state), py_gauss))
    th.set_rng_state(th.tensor(state["torch"], dtype=th.uint8))


__all__ = [
    "checkpoint_file",
    "global_rng_state",
    "load_checkpoint",
    "load_replay_npz",
    "read_state",
    "save_checkpoint",
    "save_replay_npz",
    "set_global_rng_state",
]
