"""The ``asrn`` command line. Each subcommand lives beside the code it runs and registers itself
here through a ``register(subparsers)`` function; its handler returns the exit status.

Bad input ends with a one-line message and exit status 2, never a traceback. Bad input is what
asrn refuses itself: a :class:`asrn._io.UsageError`, or a ``ValueError`` raised by a ``raise`` in
asrn's own code (every check of a setting, a spec or a file raises one, naming what it refuses).
A ``ValueError`` raised anywhere else during a run (numpy, a library, an operation in asrn's code
that was not a check) is a crash: its traceback is printed and the exit status is 1. Memory that
runs out (numpy's ``MemoryError``, XLA's ``RESOURCE_EXHAUSTED``) is one line and exit status 1.
"""

from __future__ import annotations

import argparse
import importlib
import linecache
import sys
from pathlib import Path

from asrn import __version__
from asrn._io import UsageError, clean_terminal, os_error_message, settling_outputs

COMMAND_MODULES = [
    "asrn.experiments.demo",
    "asrn.experiments.reproduce",
    "asrn.experiments.studies.cli",
    "asrn.experiments.drive",
    "asrn.experiments.consultant",
    "asrn.experiments.suite.cli",
    "asrn.sweep.cli",
    "asrn.sweep.report",
]
"""Modules that add a subcommand. Their top level imports only light dependencies."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The help of every command: a description and an epilog of examples keep their line breaks,
    and an option that takes a value ends its help with its default, unless the help already says
    what the default is."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or action.nargs == 0 or action.required or "default" in text.lower():
            return text
        if action.default is None or action.default is argparse.SUPPRESS:
            return text
        shown = " ".join(map(str, action.default)) if isinstance(action.default, list | tuple) else action.default
        return f"{text} (default {shown if str(shown) else 'none'})".replace("%", "%%")


class _Parser(argparse.ArgumentParser):
    """argparse echoes the offending argument: strip control characters from it first (the
    subcommands' parsers are of this class too, and share :class:`HelpFormatter`)."""

    def __init__(self, *args, formatter_class: type[argparse.HelpFormatter] = HelpFormatter, **kwargs):
        super().__init__(*args, formatter_class=formatter_class, **kwargs)

    def error(self, message: str):
        super().error(clean_terminal(message))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="asrn",
        description="Adaptive Symmetric Reward Noising: the scheme, the paper's experiments and sweeps.",
        epilog=(
            "examples:\n"
            "  asrn demo                                  # the trap and its cure, about 5 s\n"
            "  asrn reproduce all                         # every bandit figure of the paper into results/\n"
            "  asrn study all                             # the studies beyond the paper into results/studies/\n"
            "  asrn consultant --smoke --out /tmp/consultant-smoke   # the deep experiment (asrn[deep])\n"
            "  asrn sweep --example fig5-small            # a sweep spec shipped with asrn, to save and run\n"
            "  asrn COMMAND --help                        # each command's options and examples\n"
            "\n"
            "Commands whose results are fixed by the command (reproduce, study) write under results/ unless\n"
            "--out says otherwise; those that train runs you configure (consultant, drive, sweep) need --out."
        ),
    )
    parser.add_argument("--version", action="version", version=f"asrn {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


_PACKAGE = Path(__file__).resolve().parent


def is_refusal(err: BaseException) -> bool:
    """Whether ``err`` was raised by a ``raise`` statement in asrn's own code: a refusal whose
    message was written for the user, not an error a library (or an operation) raised inside a run."""
    tb = err.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    path = Path(tb.tb_frame.f_code.co_filename)
    try:
        path.resolve().relative_to(_PACKAGE)
    except (ValueError, OSError):
        return False
    return linecache.getline(str(path), tb.tb_lineno).lstrip().startswith("raise")


_XLA_ERRORS = ("JaxRuntimeError", "XlaRuntimeError")
_OUT_OF_MEMORY = ("RESOURCE_EXHAUSTED", "Out of memory")


def is_out_of_memory(err: BaseException) -> bool:
    """Whether ``err`` is XLA failing to allocate (jax's runtime error, ``RESOURCE_EXHAUSTED``): a
    run too large for the machine, told in one line as numpy's ``MemoryError`` is."""
    return type(err).__name__ in _XLA_ERRORS and any(m in str(err) for m in _OUT_OF_MEMORY)


def xla_message(err: BaseException) -> str:
    """The line of XLA's message that says what it could not allocate."""
    text = str(err)
    start = min(i for i in (text.find(m) for m in _OUT_OF_MEMORY) if i >= 0)
    line = text[start:].splitlines()[0].strip().rstrip(".")
    return f"XLA: {line[:200]} (fewer runs at once, a smaller --chunk, needs less)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        with settling_outputs():  # every claimed path that holds no file leaves the written list
            return int(args.func(args) or 0)
    except UsageError as err:
        print(clean_terminal(f"asrn {args.command}: error: {err}"), file=sys.stderr)
        return 2
    except ValueError as err:
        if not is_refusal(err):
            raise  # a crash, not bad input: the traceback, exit status 1
        print(clean_terminal(f"asrn {args.command}: error: {err}"), file=sys.stderr)
        return 2
    except OSError as err:  # a full disk, a read-only folder: one line, never a traceback
        message, status = os_error_message(err)
        print(f"asrn {args.command}: error: {message}", file=sys.stderr)
        return status
    except MemoryError as err:  # numpy says how much it could not allocate
        print(clean_terminal(f"asrn {args.command}: error: out of memory: {err}".rstrip(": ")), file=sys.stderr)
        return 1
    except RuntimeError as err:
        if not is_out_of_memory(err):
            raise
        print(clean_terminal(f"asrn {args.command}: error: out of memory: {xla_message(err)}"), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"asrn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
