"""A MkDocs hook: the command-line reference, generated from ``asrn.cli.build_parser()`` when
the site is built, so that it can never drift from the parsers.

A page that holds the line ``<!-- asrn-cli-reference -->`` gets, in its place, one section per
command: its description and its full ``--help`` text, defaults and examples included.
"""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- asrn-cli-reference -->"
WIDTH = "100"


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers of ``parser``, in the order ``asrn --help`` lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def reference() -> str:
    """The reference as Markdown: ``asrn --help``, then a section per command."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH  # argparse wraps help to the terminal's width: fix it
    try:
        from asrn.cli import build_parser

        parser = build_parser()
        parts = ["## asrn", "", "```text", parser.format_help().rstrip(), "```", ""]
        for name, sub in subcommands(parser).items():
            parts += [f"## asrn {name}", ""]
            if sub.description:
                parts += [sub.description.strip().split("\n\n")[0], ""]
            parts += ["```text", sub.format_help().rstrip(), "```", ""]
        return "\n".join(parts)
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def on_page_markdown(markdown: str, **kwargs) -> str:
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, reference())
