"""The documentation site's build hooks: maths to MathML, the command-line reference from the
parsers, and nothing fetched from the network when a page is viewed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _hook(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_hook_{name}", ROOT / "docs" / "_hooks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_maths_becomes_mathml():
    pytest.importorskip("latex2mathml")
    math = _hook("math")
    page = (
        '<p>noise <span class="arithmatex">\\(N_b &lt; S_{\\max}\\)</span> and</p>'
        '<div class="arithmatex">\\[N_b = \\sqrt{S_{\\max}^2 - S_b^2}\\]</div>'
    )
    out = math.render(page)
    assert "arithmatex" not in out and "\\(" not in out and "\\[" not in out
    assert out.count("<math") == 2 and 'display="block"' in out and "<msqrt>" in out
    assert "&#x0003C;" in out or "&lt;" in out  # the escaped "<" came through as an operator


def test_cli_reference_has_every_command_with_its_help():
    ref = _hook("cli_reference")
    from asrn.cli import build_parser

    names = list(ref.subcommands(build_parser()))
    assert {"demo", "reproduce", "sweep", "report"} <= set(names)
    text = ref.reference()
    for name in names:
        assert f"## asrn {name}\n" in text
        assert f"usage: asrn {name}" in text
    page = ref.on_page_markdown(f"# CLI\n\n{ref.MARKER}\n")
    assert ref.MARKER not in page and "usage: asrn demo" in page


def test_site_fetches_nothing_at_view_time():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "font: false" in config  # Material would load its fonts from a font service
    assert "extra_javascript" not in config  # no script from elsewhere (maths is MathML)
    assert "http" not in config.split("nav:")[0]
