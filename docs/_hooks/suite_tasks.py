"""A MkDocs hook: the suite's task table, rendered from ``asrn.experiments.suite.tasks`` when the
site is built, so that the guide prints the one table the suite runs.

A page that holds the line ``<!-- asrn-suite-tasks -->`` gets the table in its place.
"""

from __future__ import annotations

MARKER = "<!-- asrn-suite-tasks -->"


def on_page_markdown(markdown: str, **kwargs) -> str:
    if MARKER not in markdown:
        return markdown
    from asrn.experiments.suite.tasks import markdown_table

    return markdown.replace(MARKER, markdown_table())
