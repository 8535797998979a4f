"""The sweep entry of the driving experiment (``drive``), imported on first lookup.

(``consultant`` registers itself in :mod:`asrn.experiments.consultant`.)

The parameters class mirrors :class:`asrn.experiments.drive.DriveConfig` field for field, with
every field a plain scalar a TOML spec can hold (the ``net_arch`` tuple becomes ``net_width`` x
``net_depth``; the optional ``calibration`` becomes ``0`` for "a tenth of the learned
transitions"), plus the ``variant`` (``none``, ``uniform``, ``asrn``) and ``out_dir``, where the
run keeps its checkpoints on the worker that runs it. The class builds a ``DriveConfig`` in
``__post_init__``, so a spec is checked by the same rules as a direct call.

Result columns are the scalars the run returns, without the ones that repeat a parameter
(variant, seed, steps) and without wall-clock time, which differs between machines and would
make the tables of two identical sweeps differ.
"""

from __future__ import annotations

import importlib.util
import typing
from dataclasses import MISSING, field, fields, make_dataclass
from typing import Any

import numpy as np

from asrn.experiments.registry import SCALAR_TYPES, Experiment, register_experiment

_NEEDS = ("torch", "stable_baselines3", "highway_env")
_missing = [m for m in _NEEDS if importlib.util.find_spec(m) is None]
if _missing:
    raise ImportError(f"{', '.join(_missing)} not installed")

from asrn.experiments import drive as _drive  # noqa: E402  (after the dependency check)
from asrn.experiments.variants import VARIANTS, int_seed  # noqa: E402

_NOT_RESULTS = {"variant", "seed", "seconds", "config", "steps"}


def _scalars(result: dict[str, Any]) -> dict[str, Any]:
    return {
        k: v
        for k, v in result.items()
        if k not in _NOT_RESULTS and not k.startswith("_") and isinstance(v, (*SCALAR_TYPES, np.generic))
    }


def _mirror(name: str, config_cls: type, skip: tuple[str, ...], extra: list[tuple[str, type, Any]], check) -> type:
    """A frozen dataclass with ``variant``, the scalar fields of ``config_cls`` and ``extra``."""
    hints = typing.get_type_hints(config_cls)
    spec: list[tuple[str, type, Any]] = [("variant", str, field(default="asrn"))]
    for f in fields(config_cls):
        if f.name in skip:
            continue
        if hints[f.name] not in SCALAR_TYPES or f.default is MISSING:
            raise TypeError(f"{config_cls.__name__}.{f.name} is not a scalar field with a default")
        spec.append((f.name, hints[f.name], field(default=f.default)))
    spec += [(n, t, field(default=d)) for n, t, d in extra]

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {', '.join(map(repr, VARIANTS))}, got {self.variant!r}")
        check(self)

    return make_dataclass(name, spec, frozen=True, namespace={"__post_init__": __post_init__})


# --------------------------------------------------------------------------------------------
# drive
# --------------------------------------------------------------------------------------------


_DRIVE_SKIP = ("calibration", "net_arch")


def _drive_config(params: Any):
    values = {f.name: getattr(params, f.name) for f in fields(_drive.DriveConfig) if f.name not in _DRIVE_SKIP}
    return _drive.DriveConfig(
        **values,
        calibration=params.calibration or None,
        net_arch=(params.net_width,) * params.net_depth,
    )


def _check_drive(params: Any) -> None:
    if params.calibration < 0:
        raise ValueError(f"calibration must be 0 (auto) or >= n_bins, got {params.calibration}")
    _drive_config(params)


DriveParams = _mirror(
    "DriveParams",
    _drive.DriveConfig,
    skip=_DRIVE_SKIP,
    extra=[
        ("calibration", int, 0),
        ("net_width", int, 256),
        ("net_depth", int, 2),
        ("out_dir", str, "runs/drive"),
    ],
    check=_check_drive,
)
DriveParams.__doc__ = (
    "One driving run: the variant, DriveConfig's fields (net_arch as net_width x net_depth, "
    "calibration 0 for auto) and out_dir, where the run keeps its checkpoints on the worker."
)


def run_drive(params: Any, seed: int | np.random.SeedSequence) -> dict[str, Any]:
    """One run of :func:`asrn.experiments.drive.run_seed` (resuming from its own checkpoint)."""
    result = _drive.run_seed(
        params.variant, int_seed(seed), out_dir=params.out_dir, config=_drive_config(params), progress=False
    )
    return _scalars(result)


register_experiment(
    Experiment(
        name="drive",
        params_class=DriveParams,
        run=run_drive,
        description="DQN driving on highway-fast-v0 (fig 7), variants none/uniform/asrn",
    )
)
