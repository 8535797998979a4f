"""A MkDocs hook: the command-line reference, generated from ``asrn.cli.build_parser()`` when
the site is built, so that it can never drift from the parsers.

A page that holds the line ``<!-- asrn-cli-reference -->`` gets, in its place, one section per
command: its one-line summary and its full ``--help`` text, defaults and examples included.
"""

from __future__ import annotations

import argparse
import html
import os

MARKER = "<!-- asrn-cli-reference -->"
WIDTH = "80"  # the help text fits the page's code blocks without a scroll bar


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers of ``parser``, in the order ``asrn --help`` lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def summaries(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each subcommand's one-line summary, as ``asrn --help`` lists it."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return {a.dest: a.help or "" for a in action._choices_actions}
    return {}


def reference() -> str:
    """The reference as Markdown: ``asrn --help``, then a section per command."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH  # argparse wraps help to the terminal's width: fix it
    try:
        from asrn.cli import build_parser

        parser = build_parser()
        parts = ["## asrn", "", "```text", parser.format_help().rstrip(), "```", ""]
        summary = summaries(parser)
        for name, sub in subcommands(parser).items():
            parts += [f"## asrn {name}", ""]
            if summary.get(name):
                text = html.escape(summary[name].strip(), quote=False)
                parts += [text[0].upper() + text[1:] + ("" if text.endswith(".") else "."), ""]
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
