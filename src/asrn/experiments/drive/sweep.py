"""The sweep entry ``drive``: one (variant, seed) per unit, its run kept inside the sweep's directory.

A unit's run lives in ``<sweep>/<out_dir>/runs/<variant>_s<seed>/`` (``out_dir`` a folder inside the
sweep's directory, by default the directory itself), on the machine that runs the unit, where it
checkpoints and resumes like any drive run: so the sweep's directory is also a drive directory,
and ``asrn drive --report-only --out <sweep>`` reports its runs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np

from asrn.experiments.deep import check_variant, config_part, require_deep, user_seed
from asrn.experiments.drive.config import DEEP_MODULES, DRIVE_VARIANTS, DriveConfig
from asrn.experiments.registry import Experiment, register_experiment


@dataclass(frozen=True)
class DriveParams(DriveConfig):
    """One driving run in a sweep: :class:`~asrn.experiments.drive.config.DriveConfig`'s fields, the
    variant, and ``out_dir``, the folder inside the sweep's directory that holds the runs."""

    variant: str = "asrn"
    out_dir: str = ""
    """A relative folder inside the sweep's directory ("": the directory itself)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_variant(self.variant, self, DRIVE_VARIANTS)
        _check_inside(self.out_dir)
        require_deep("the drive", DEEP_MODULES)

    def config(self) -> DriveConfig:
        return config_part(self, DriveConfig)


def _check_inside(out_dir: str) -> None:
    parts = PurePosixPath(out_dir.replace("\\", "/")).parts
    if (
        PurePosixPath(out_dir).is_absolute()
        or PureWindowsPath(out_dir).is_absolute()
        or PureWindowsPath(out_dir).drive
        or out_dir.startswith("~")
        or ".." in parts
    ):
        raise ValueError(
            f"out_dir must be a relative folder inside the sweep's directory (a sweep writes only there), "
            f"got {out_dir!r}"
        )


_NOT_RESULTS = {"variant", "seed", "seconds", "config", "steps", "finished"}
"""What the table has as columns already, or must not hold (wall time differs between machines)."""


def run_drive(
    params: DriveParams, seed: int | np.random.SeedSequence, workdir: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """One run of :func:`~asrn.experiments.drive.run.run_seed` in ``workdir/out_dir`` (resuming from
    its own checkpoint): its scalar results, ``trained_steps`` (the environment steps it trained)
    included, without wall-clock time (which differs between machines).

    ``workdir`` is the sweep's directory; a sweep passes it (on the machine that runs the unit).
    """
    from asrn.experiments.drive.run import run_seed

    if workdir is None:
        raise ValueError(
            "run_drive keeps its run inside a sweep's directory: the sweep passes it as workdir "
            "(to run one by hand, call asrn.experiments.drive.run_seed with out_dir)"
        )
    out_dir = Path(workdir) / params.out_dir if params.out_dir else Path(workdir)
    result = run_seed(params.variant, user_seed(seed), out_dir=out_dir, config=params.config(), progress=False)
    out = {k: v for k, v in result.items() if k not in _NOT_RESULTS}
    out["trained_steps"] = result["steps"]
    return out


register_experiment(
    Experiment(
        name="drive",
        params_class=DriveParams,
        run=run_drive,
        description="DQN driving on highway-fast-v0 (fig 7): none, uniform, uniform-matched, normalized, asrn",
        workdir=True,
    )
)

__all__ = ["DriveParams", "run_drive"]
