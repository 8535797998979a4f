"""Without the deep extra, a deep learner's import says, in one line, what to install."""

from __future__ import annotations

import subprocess
import sys

import pytest

_BLOCK = "import sys\nfor m in {blocked!r}:\n    sys.modules[m] = None  # as if not installed\n"


def _import(blocked: tuple[str, ...], statement: str) -> subprocess.CompletedProcess:
    code = _BLOCK.format(blocked=blocked) + statement
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    ("blocked", "name", "missing"),
    [
        (("torch",), "ASRNDQN", "torch"),
        (("torch",), "ASRNPPO", "torch"),
        (("stable_baselines3",), "ASRNSAC", "stable_baselines3"),
        (("sb3_contrib",), "ASRNQRDQN", "sb3_contrib"),
        (("torch",), "asrn_off_policy", "torch"),
    ],
)
def test_a_deep_learner_without_the_extra_names_the_install(blocked, name, missing):
    statement = (
        f"try:\n    from asrn.learners import {name}\n"
        "except ModuleNotFoundError as err:\n    print(type(err).__name__, err.name, err, sep='|')\n"
    )
    result = _import(blocked, statement)
    assert result.returncode == 0, result.stderr
    kind, module, message = result.stdout.strip().split("|")
    assert kind == "ModuleNotFoundError" and module == missing
    assert (
        message == f"asrn.learners.{name} needs the deep extra ({missing} is not installed): pip install 'asrn[deep]'"
    )


def test_the_message_is_the_whole_traceback_tail_and_light_names_still_import():
    result = _import(
        ("torch",), "import asrn.learners as L\nL.TabularQAgent, L.calibration_for, L.EarlyFitWarning\nL.ASRNDQN\n"
    )
    assert result.returncode == 1
    last = result.stderr.strip().splitlines()[-1]
    assert last == (
        "ModuleNotFoundError: asrn.learners.ASRNDQN needs the deep extra (torch is not installed): "
        "pip install 'asrn[deep]'"
    )
    assert "During handling" not in result.stderr  # the original error is not chained in


def test_an_unrelated_missing_module_is_not_blamed_on_the_extra():
    result = _import(("asrn.learners._sb3",), "from asrn.learners import ASRNDQN\n")
    assert result.returncode == 1 and "asrn[deep]" not in result.stderr and "asrn.learners._sb3" in result.stderr
