"""A MkDocs hook: the command-line reference, generated from ``asrn.cli.build_parser()`` when
the site is built, so that it can never drift from the parsers.

A page that holds the line ``<!-- asrn-cli-reference -->`` gets, in its place, the top-level
command with a table of the commands, then one section per command: its one-line summary, its
description, its usage line, a table of its arguments per group (each with its help, which states
its default) and its examples.
"""

from __future__ import annotations

import argparse
import html
import os
import re

MARKER = "<!-- asrn-cli-reference -->"
WIDTH = "80"  # the usage lines fit the page's code blocks without a scroll bar
_MARKDOWN = re.compile(r"([\\`*_\[\]|])")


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


def cell(text: str) -> str:
    """``text`` as the content of a Markdown table cell: one line, HTML and Markdown escaped."""
    text = " ".join(html.escape(text, quote=False).split())
    return _MARKDOWN.sub(r"\\\1", text)


def sentence(text: str) -> str:
    text = text.strip()
    return text[0].upper() + text[1:] + ("" if text.endswith(".") else ".") if text else text


def argument_name(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """How the argument is written, as in ``--help``: ``--out DIR``, ``-h, --help``, ``FIGURE ...``."""
    formatter = parser._get_formatter()
    if not action.option_strings:
        metavar = formatter._get_default_metavar_for_positional(action)
        return f"`{formatter._format_args(action, metavar)}`"
    if action.nargs == 0:
        return ", ".join(f"`{s}`" for s in action.option_strings)
    value = formatter._format_args(action, formatter._get_default_metavar_for_optional(action))
    return ", ".join(f"`{s} {value}`" for s in action.option_strings)


def argument_tables(parser: argparse.ArgumentParser) -> list[str]:
    """One table per group of ``parser``'s arguments (positional, options, any named group)."""
    formatter = parser._get_formatter()
    lines: list[str] = []
    for group in parser._action_groups:
        actions = [
            a
            for a in group._group_actions
            if a.help is not argparse.SUPPRESS and not isinstance(a, argparse._SubParsersAction)
        ]
        if not actions:
            continue
        lines += [f"**{cell(group.title or 'arguments')}**", "", "| argument | what it does |", "|---|---|"]
        for action in actions:
            shown = formatter._expand_help(action) if action.help else ""
            lines.append(f"| {argument_name(parser, action)} | {cell(shown)} |")
        lines.append("")
    return lines


def examples(parser: argparse.ArgumentParser) -> list[str]:
    """The epilog (its examples and any note after them), as ``--help`` prints it."""
    text = (parser.epilog or "").strip("\n")
    if not text:
        return []
    body = text.split("\n", 1)[1] if text.lower().startswith("examples:") else text
    return ["**examples**", "", "```text", body.rstrip(), "```", ""]


def usage(parser: argparse.ArgumentParser) -> list[str]:
    return ["```text", parser.format_usage().rstrip(), "```", ""]


def command_table(parser: argparse.ArgumentParser) -> list[str]:
    lines = ["| command | what it does |", "|---|---|"]
    for name, text in summaries(parser).items():
        lines.append(f"| [`asrn {name}`](#asrn-{name}) | {cell(text)} |")
    return [*lines, ""]


def section(name: str, parser: argparse.ArgumentParser, summary: str) -> list[str]:
    parts = [f"## asrn {name}", ""]
    if summary:
        parts += [cell(sentence(summary)), ""]
    if parser.description:
        parts += [cell(parser.description), ""]
    return parts + usage(parser) + argument_tables(parser) + examples(parser)


def reference() -> str:
    """The reference as Markdown: ``asrn`` with its commands, then a section per command."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH  # argparse wraps usage to the terminal's width: fix it
    try:
        from asrn.cli import build_parser

        parser = build_parser()
        parts = ["## asrn", ""]
        if parser.description:
            parts += [cell(parser.description), ""]
        parts += usage(parser) + command_table(parser) + argument_tables(parser) + examples(parser)
        summary = summaries(parser)
        for name, sub in subcommands(parser).items():
            parts += section(name, sub, summary.get(name, ""))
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
