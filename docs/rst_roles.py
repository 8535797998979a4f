"""A Griffe extension for the API reference: the docstrings' reST roles as links.

The package's docstrings cite other objects the way Sphinx does (``:class:`~asrn.ASRN```,
``:func:`fit```). mkdocstrings renders Markdown, so this extension rewrites each role into an
optional mkdocs-autorefs reference: a link where the target is documented, plain code where it is
not (a private helper, numpy). Names are resolved in the scope of the object whose docstring
holds them, as Sphinx does.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|obj|exc|const):`(~?)([\w.]+)`")


def _resolve(obj: griffe.Object, name: str) -> str:
    if name.startswith("asrn"):
        return name
    scope: Any = obj
    while scope is not None:
        try:
            return scope.resolve(name)
        except (griffe.NameResolutionError, AttributeError, KeyError, ValueError):
            scope = scope.parent
    return name


class RstRoles(griffe.Extension):
    """Rewrite ``:role:`target``` in every docstring into an optional cross-reference."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.is_alias or obj.docstring is None:
            return

        def link(match: re.Match[str]) -> str:
            short, name = match.group(1), match.group(2)
            shown = name.rsplit(".", 1)[-1] if short else name
            target = html.escape(_resolve(obj, name), quote=True)
            return f'<autoref identifier="{target}" optional><code>{html.escape(shown)}</code></autoref>'

        obj.docstring.value = ROLE.sub(link, obj.docstring.value)
