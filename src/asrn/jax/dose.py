"""The dose-response study moved to :mod:`asrn.experiments.dose_response`; its names stay importable
from here, each warning once (:mod:`asrn._moved`). The engine itself imports nothing of the
experiments: a name resolves to its new module only when it is used."""

from __future__ import annotations

from asrn._moved import moved_names

_NEW = "asrn.experiments.dose_response"
_MOVED = {
    **dict.fromkeys(
        (
            "AMOUNTS",
            "CONDITIONS",
            "COLUMNS",
            "OUTPUTS",
            "CROSS_OUTPUTS",
            "CROSS_VARIANTS",
            "SUCCESS",
            "N_RESAMPLES",
            "POI_RESAMPLES",
            "dose_phases",
            "dose_rows",
        ),
        f"{_NEW}.config",
    ),  # fmt: skip
    **dict.fromkeys(("paired_difference", "read_table", "summarise", "summary_markdown"), f"{_NEW}.report"),
    **dict.fromkeys(("plot_dose",), f"{_NEW}.plot"),
    **dict.fromkeys(("cross_check", "cross_markdown", "newcombe_difference"), f"{_NEW}.crosscheck"),
    **dict.fromkeys(("run_dose_response",), f"{_NEW}.run"),
    **dict.fromkeys(("main",), f"{_NEW}.cli"),
}
"""Name -> the module it lives in now."""

_warned: set[str] = set()
__getattr__ = moved_names(__name__, _MOVED)


def __dir__() -> list[str]:
    return sorted(_MOVED)
