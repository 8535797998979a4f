"""One convention for every command (the guide's "Command-line conventions" page): each
has a description and an epilog of examples that parse, every option that takes a value states
its default, and the same things have the same names."""

from __future__ import annotations

import argparse
import shlex

import pytest

from asrn.cli import build_parser

PARSER = build_parser()
COMMANDS = {
    name: sub
    for action in PARSER._actions
    if isinstance(action, argparse._SubParsersAction)
    for name, sub in action.choices.items()
}
EXPERIMENTS = ("demo", "reproduce", "study", "drive", "consultant")
"""The commands that run an experiment: each has a --smoke run."""


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


def _examples(parser: argparse.ArgumentParser) -> list[str]:
    lines = (parser.epilog or "").splitlines()
    return [ln.strip().split("  #")[0].strip() for ln in lines if ln.strip().startswith("asrn ")]


def test_every_command_is_walked():
    assert set(EXPERIMENTS) | {"sweep", "report"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_command_has_description_and_examples_that_parse(name):
    sub = COMMANDS[name]
    assert sub.description and len(sub.description) > 20, f"asrn {name} has no description"
    assert sub.epilog and "examples:" in sub.epilog.lower(), f"asrn {name} has no examples epilog"
    examples = _examples(sub)
    assert examples, f"asrn {name}'s epilog shows no `asrn {name} ...` line"
    for line in examples:
        argv = shlex.split(line)
        assert argv[:2] == ["asrn", name], line
        try:
            build_parser().parse_args(argv[1:])
        except SystemExit:
            pytest.fail(f"example `{line}` of asrn {name} does not parse")


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_with_a_value_states_its_default(name):
    sub = COMMANDS[name]
    formatter = sub._get_formatter()
    for action in sub._actions:
        if not action.option_strings or action.nargs == 0 or action.required:
            continue
        if isinstance(action, argparse._HelpAction | argparse._VersionAction):
            continue
        shown = formatter._get_help_string(action).lower()
        # an option needed in some uses (sweep --out, unless --list) says so instead
        where = f"asrn {name} {action.option_strings[0]}"
        assert "default" in shown or "required" in shown, f"{where}: no default in {shown!r}"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_same_names_for_same_things(name):
    opts = _options(COMMANDS[name])
    if "--seeds" in opts:  # a count of seeds, shifted by --seed-start
        assert "--seed-start" in opts and opts["--seeds"].type is int
    if name in EXPERIMENTS:
        assert "--smoke" in opts, f"asrn {name} has no --smoke"
    if "--out" in opts:
        assert opts["--out"].metavar == "DIR", f"asrn {name} --out shows {opts['--out'].metavar!r}, not DIR"
    for wrong in ("--output", "--outdir", "--overwrite", "--quiet-progress", "--n-seeds", "--seed-count"):
        assert wrong not in opts


def test_the_conventions_page_names_only_options_that_exist():
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "reference" / "conventions.md").read_text()
    named = set(re.findall(r"^\| `(--[a-z-]+)`", page, flags=re.M))
    existing = {opt for sub in COMMANDS.values() for opt in _options(sub)}
    assert named and named <= existing, f"named on the page but taken by no command: {sorted(named - existing)}"


@pytest.mark.parametrize("name", ["reproduce", "study"])
def test_the_smoke_run_of_a_compiled_command_says_the_first_run_compiles(name):
    # seconds once numba's cache holds the simulator, a minute or two the first time after an install
    shown = _options(COMMANDS[name])["--smoke"].help
    assert "seconds once the simulator is compiled" in shown and "first run after an install compiles" in shown
    smoke_examples = [line for line in COMMANDS[name].epilog.splitlines() if "--smoke" in line]
    assert smoke_examples and all("seconds once compiled" in line for line in smoke_examples)
