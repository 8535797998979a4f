"""A MkDocs hook: the pages' maths rendered to MathML when the site is built.

``pymdownx.arithmatex`` (generic mode) leaves ``$...$`` and ``$$...$$`` as
``<span class="arithmatex">\\(...\\)</span>`` and ``<div class="arithmatex">\\[...\\]</div>``;
this hook turns each into MathML with ``latex2mathml``, which every current browser draws with
no script and no font or file fetched at view time: the site shows its maths offline.
"""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

_INLINE = re.compile(r'<span class="arithmatex">\\\((.+?)\\\)</span>', re.S)
_BLOCK = re.compile(r'<div class="arithmatex">\\\[(.+?)\\\]</div>', re.S)


def to_mathml(latex: str, display: str) -> str:
    """MathML for one LaTeX formula (``display`` is ``"inline"`` or ``"block"``)."""
    return convert(html.unescape(latex).strip(), display=display)


def render(content: str) -> str:
    """Every arithmatex span and div of a page's HTML replaced by its MathML."""
    content = _BLOCK.sub(lambda m: f'<div class="math-block">{to_mathml(m.group(1), "block")}</div>', content)
    return _INLINE.sub(lambda m: to_mathml(m.group(1), "inline"), content)


def on_page_content(html_text: str, **kwargs) -> str:
    return render(html_text)
