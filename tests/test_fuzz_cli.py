"""Fuzzing the command line and sweep specs: whatever the input, ``asrn`` ends with exit status 0,
1 or 2 and never a traceback.

Random TOML specs go through ``asrn sweep SPEC --out DIR --dry-run`` (validation only) and
:func:`asrn.sweep.parse_spec`; random argument lists go through :func:`asrn.cli.main` in this
process: ``reproduce`` and ``study`` check their input for real and stop where the run would start,
``drive``, ``consultant`` and ``demo`` are replaced by a stub after parsing, and ``sweep`` always
runs in dry-run mode, so that every case takes milliseconds. A few real subprocess runs check the installed entry point.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import asrn.cli
from asrn.sweep import parse_spec
from hardening_support import cli

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------------------------
# Random specs
# --------------------------------------------------------------------------------------------

KEYS = ["experiment", "name", "description", "seeds", "seeding", "params", "grid", "bogus"]
PARAMS = ["loc", "scale", "draws", "sleep", "fail_seed", "crash_seed", "label", "agents", "unit", "x y"]
EXPERIMENTS = ["probe", "bandit", "nope", ""]

texts = st.text(max_size=12)
ints = st.one_of(st.integers(-3, 12), st.sampled_from([0, 2**63 - 1, 2**63, -(2**63), 10**30]))
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.5, 1e308, -0.0]))
scalars = st.one_of(ints, floats, st.booleans(), texts)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=8)
seeds = st.one_of(
    st.lists(ints, max_size=5),
    st.fixed_dictionaries({"count": ints}, optional={"start": ints, "stop": ints}),
    scalars,
)
ranges = st.fixed_dictionaries(
    {"start": st.one_of(ints, floats), "stop": st.one_of(ints, floats), "num": st.one_of(ints, floats)}
)
tables = st.dictionaries(st.sampled_from(PARAMS), st.one_of(values, ranges), max_size=4)
specs = st.fixed_dictionaries(
    {},
    optional={
        "experiment": st.one_of(st.sampled_from(EXPERIMENTS), ints),
        "name": st.one_of(texts, ints),
        "description": texts,
        "seeds": seeds,
        "seeding": st.sampled_from(["common", "independent", "random"]),
        "params": st.one_of(tables, ints),
        "grid": st.one_of(tables, texts),
        "bogus": ints,
    },
)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + " }"


def toml_text(spec: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in spec.items())


@FUZZ
@given(specs)
def test_random_specs_validate_or_are_refused_with_a_value_error(spec):
    try:
        parse_spec(spec)
    except ValueError:
        pass


@FUZZ
@given(st.one_of(specs.map(toml_text), st.text(max_size=200), st.binary(max_size=200).map(repr)))
def test_random_spec_files_end_in_exit_0_or_2_without_a_traceback(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass") if "\ud800" not in text else path.write_bytes(
            text.encode("utf-8", "replace")
        )
        code, _, _ = cli(["sweep", str(path), "--out", os.path.join(tmp, "out"), "--dry-run"])
        assert code in (0, 2)
        assert not os.path.exists(os.path.join(tmp, "out"))  # a dry run writes nothing


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_as_a_spec_end_in_exit_2(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.toml"
        path.write_bytes(data)
        code, _, _ = cli(["sweep", str(path), "--out", os.path.join(tmp, "out"), "--dry-run"])
        assert code in (0, 2)


# --------------------------------------------------------------------------------------------
# Random command lines
# --------------------------------------------------------------------------------------------

COMMANDS = ["sweep", "report", "reproduce", "study", "drive", "consultant", "demo", "bogus", "--version", "--help", ""]
OPTIONS = [
    "--out",
    "--force",
    "--resume",
    "--workers",
    "--backend",
    "--address",
    "--max-units",
    "--no-progress",
    "--resamples",
    "--seed",
    "--seeds",
    "--seed-start",
    "--agents",
    "--pulls",
    "--grid",
    "--preset",
    "--published",
    "--smoke",
    "--steps",
    "--variant",
    "--list",
    "-h",
    "--",
]
WORDS = [
    "",
    " ",
    "0",
    "-1",
    "1e3",
    "10" * 40,
    "ray",
    "local",
    "auto",
    "127.0.0.1:1",
    "fig2",
    "fig5",
    "all",
    "consultant",
]
WORDS += ["many-boring", "changing", "x\x1b[2J", "é", "paper", "reference", "TMP/plain.txt"]
STUBBED = ("drive", "consultant", "demo")
"""Commands replaced by a stub after parsing (each would train networks or simulate for seconds)."""
RUNNERS = [
    ("asrn.experiments.reproduce", "run_figures"),
    ("asrn.experiments.studies.run", "run_study"),
    ("asrn.experiments.consultant", "reproduce_consultant"),
]
"""What ``reproduce`` and ``study`` call once their input is checked: stubbed, so that their own
validation runs for real and the run itself never starts."""


def _would_run(*args, **kwargs):
    from asrn._io import UsageError

    raise UsageError("(fuzz) the run would start here")


def _stub_heavy(monkeypatch) -> None:
    import importlib

    real = asrn.cli.build_parser

    def build():
        parser = real()
        sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        for name in STUBBED:
            if name in sub.choices:
                sub.choices[name].set_defaults(func=lambda args: 0)
        return parser

    monkeypatch.setattr(asrn.cli, "build_parser", build)
    for module, name in RUNNERS:
        try:
            monkeypatch.setattr(importlib.import_module(module), name, _would_run)
        except (ImportError, AttributeError):
            pass


def _argv(tmp: str, command: str, words: list[str]) -> list[str]:
    argv = [command] if command else []
    argv += [w.replace("TMP", tmp) for w in words]
    if command == "sweep" and "--list" not in argv:
        argv.append("--dry-run")
    return argv


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.sampled_from(COMMANDS),
    st.lists(
        st.one_of(st.sampled_from(OPTIONS), st.sampled_from(WORDS), st.sampled_from(["TMP", "TMP/o"]), texts),
        max_size=6,
    ),
)
def test_random_command_lines_end_in_exit_0_1_or_2_without_a_traceback(monkeypatch, command, words):
    _stub_heavy(monkeypatch)
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "s.toml"
        spec.write_text('experiment = "probe"\nseeds = [0]\n')
        (Path(tmp) / "plain.txt").write_text("a user's file")
        argv = _argv(tmp, command, [str(spec) if w == "SPEC" else w for w in words])
        cwd = os.getcwd()
        os.chdir(tmp)  # a default --out lands in the temporary folder
        try:
            code, _, _ = cli(argv)
        finally:
            os.chdir(cwd)
        assert code in (0, 1, 2)
        assert (Path(tmp) / "plain.txt").read_text() == "a user's file"


# --------------------------------------------------------------------------------------------
# A few real processes: the installed entry point keeps the same contract
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "{tmp}/bin.toml", "--out", "{tmp}/o"],
        ["sweep", "{tmp}/bin.toml", "--out", ""],
        ["report", "{tmp}"],
        ["sweep", "--max-units", "x"],
    ],
)
def test_real_processes_exit_2_with_one_line(tmp_path, argv):
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
    argv = [a.format(tmp=tmp_path) for a in argv]
    done = subprocess.run([sys.executable, "-m", "asrn", *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert "error:" in done.stderr.strip().splitlines()[-1]
