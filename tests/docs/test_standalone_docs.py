"""The documentation stands on its own: nothing the site or the package shows points at a
document its readers do not have (an internal specification and its numbered sections).

What the site is built from is scanned for the word itself: its pages (the committed results'
own notes aside), the README and the changelog it includes, every module of the package (the API
reference renders their docstrings), the examples it shows, and the command-line reference as
generated. The tests, which ship in the sdist, are scanned for references to numbered sections.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WORD = re.compile(r"\b" + "SP" + r"EC\b")  # spelled apart so that this file does not match itself
SECTION = re.compile(r"\b" + "SP" + r"EC\b\s*(section\s*|§\s*)?\d")


def _site_sources() -> list[Path]:
    docs = [p for p in (ROOT / "docs").rglob("*") if p.suffix in (".md", ".py", ".css", ".yml")]
    docs = [p for p in docs if "results" not in p.relative_to(ROOT / "docs").parts]
    package = list((ROOT / "src" / "asrn").rglob("*.py"))
    examples = [p for p in (ROOT / "examples").rglob("*") if p.is_file() and p.suffix in (".py", ".toml", ".ipynb")]
    return [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "mkdocs.yml", *docs, *package, *examples]


def _hits(paths: list[Path], pattern: re.Pattern[str]) -> list[str]:
    hits = []
    for path in paths:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if pattern.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}")
    return hits


def test_what_the_site_is_built_from_names_no_internal_document():
    sources = _site_sources()
    assert len(sources) > 100  # the scan found the package and the pages
    hits = _hits(sources, WORD)
    assert not hits, "\n".join(hits)


def test_the_generated_command_line_reference_names_no_internal_document():
    hook = ROOT / "docs" / "_hooks" / "cli_reference.py"
    spec = importlib.util.spec_from_file_location("docs_hook_cli_reference", hook)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert not WORD.search(module.reference())


def test_the_tests_cite_no_numbered_section_of_an_internal_document():
    tests = [p for p in (ROOT / "tests").rglob("*.py") if p != Path(__file__).resolve()]
    hits = _hits(tests, SECTION)
    assert not hits, "\n".join(hits)
