"""The consultant on the JAX engine moved to :mod:`asrn.experiments.consultant_jax`; its names stay
importable from here, each warning once (:mod:`asrn._moved`). The engine itself imports nothing of
the experiments: a name resolves to its new module only when it is used."""

from __future__ import annotations

from asrn._moved import moved_names

_NEW = "asrn.experiments.consultant_jax"
_MOVED = {
    **dict.fromkeys(
        (
            "ALGOS",
            "VARIANTS",
            "REFUSED",
            "MATCHED",
            "SEED_LIMIT",
            "JAX_DIR",
            "MATCHED_FILE",
            "OUTPUTS",
            "ROW_COLUMNS",
            "Condition",
            "JaxConsultantConfig",
            "check_variants",
        ),
        f"{_NEW}.config",
    ),  # fmt: skip
    **dict.fromkeys(("Engine", "JaxEngine", "PPO_SLICE", "Program", "require_jax"), f"{_NEW}.engine"),
    **dict.fromkeys(("Study", "run_chunks"), f"{_NEW}.chunks"),
    **dict.fromkeys(("run_consultant_jax", "write_report"), f"{_NEW}.experiment"),
    **dict.fromkeys(("JaxConsultantParams", "run_consultant_jax_unit"), f"{_NEW}.sweep"),
    **dict.fromkeys(("config_from_args",), f"{_NEW}.cli"),
}
"""Name -> the module it lives in now."""

_warned: set[str] = set()
__getattr__ = moved_names(__name__, _MOVED)


def __dir__() -> list[str]:
    return sorted(_MOVED)
