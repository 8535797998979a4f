"""Every code block of the README and the guide runs, and every `asrn ...` line they show parses.

- A ```python block runs on its own, as a reader would paste it, in a fresh interpreter in an
  empty folder. A block that includes a file (`--8<-- "examples/x.py"`, the site's snippets)
  runs that file; every script in examples/ is included by some page. A block whose first line
  is a comment containing the word "fragment" is shown, not run. Blocks that import torch or
  Stable-Baselines3 need the deep extra and are marked so; blocks that import JAX need the jax
  extra (skipped without it).
- An `asrn ...` command in a ```console block (after `$ `) or a bare ``` block is parsed by the
  real parser (asrn.cli.build_parser()): a renamed or removed option fails here.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from asrn.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```\s*$", re.S | re.M)
JAX_IMPORTS = re.compile(r"^\s*(import|from)\s+(jax|flax|optax|gymnax|asrn\.jax)\b", re.M)
DEEP_IMPORTS = re.compile(
    r"^\s*(import|from)\s+(torch|stable_baselines3|sb3_contrib|highway_env)\b|asrn\.learners import ASRN", re.M
)


def markdown_files() -> list[Path]:
    """README.md and every page of the site (the committed results' own notes excepted)."""
    docs = sorted(p for p in (ROOT / "docs").rglob("*.md") if "results" not in p.relative_to(ROOT / "docs").parts)
    return [ROOT / "README.md", *docs]


def blocks(path: Path) -> list[tuple[str, str, int]]:
    """``(language, body, line)`` of every fenced block of a Markdown file."""
    text = path.read_text(encoding="utf-8")
    return [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1) for m in FENCE.finditer(text)]


SNIPPET = re.compile(r'^--8<-- "([^"]+)"\s*$', re.M)


def resolve_snippets(body: str) -> str:
    """A block's text with each ``--8<-- "path"`` line replaced by the file (as the site shows it)."""
    return SNIPPET.sub(lambda m: (ROOT / m.group(1)).read_text(encoding="utf-8"), body)


def is_fragment(body: str) -> bool:
    first = body.lstrip("\n").split("\n", 1)[0].strip()
    return first.startswith("#") and "fragment" in first.lower()


def python_blocks() -> list:
    params = []
    for path in markdown_files():
        for lang, body, line in blocks(path):
            body = resolve_snippets(body)
            if lang != "python" or is_fragment(body):
                continue
            marks = [pytest.mark.deep] if DEEP_IMPORTS.search(body) else []
            marks += [pytest.mark.slow] if JAX_IMPORTS.search(body) else []
            name = f"{path.relative_to(ROOT)}:{line}"
            params.append(pytest.param(body, marks=marks, id=name))
    return params


def command_lines() -> list:
    params = []
    for path in markdown_files():
        for lang, body, line in blocks(path):
            for i, text in enumerate(body.split("\n")):
                text = text.strip()
                if lang in ("console", "bash", "sh", "shell") and text.startswith("$ asrn "):
                    command = text[2:]
                elif lang == "" and text.startswith("asrn "):
                    command = text
                else:
                    continue
                params.append(pytest.param(command, id=f"{path.relative_to(ROOT)}:{line + 1 + i}"))
    return params


PYTHON_BLOCKS = python_blocks()
COMMANDS = command_lines()


def test_the_pages_have_blocks_to_run():
    # A broken fence pattern would make every test below vanish without failing.
    assert len(PYTHON_BLOCKS) >= 8 and len(COMMANDS) >= 15
    readme = [p for p in PYTHON_BLOCKS if p.id.startswith("README.md:")]
    assert len(readme) >= 2


def test_a_fragment_is_recognised():
    assert is_fragment("# fragment: inside a learner\nq += 1\n")
    assert is_fragment("\n#   a FRAGMENT of a loop\n")
    assert not is_fragment("import numpy as np  # fragment\n")
    assert not is_fragment("import numpy as np\n")


def test_every_example_is_shown_in_a_page():
    included = set()
    for path in markdown_files():
        included |= set(SNIPPET.findall(path.read_text(encoding="utf-8")))
    examples = {p.relative_to(ROOT).as_posix() for p in (ROOT / "examples").glob("*.py")}
    assert examples and examples <= included, f"not in any page (so never run): {sorted(examples - included)}"


@pytest.mark.parametrize("body", PYTHON_BLOCKS)
def test_python_block_runs(body: str, tmp_path: Path):
    if DEEP_IMPORTS.search(body):
        pytest.importorskip("torch")
        pytest.importorskip("stable_baselines3")
    if JAX_IMPORTS.search(body):
        pytest.importorskip("jax")
    script = tmp_path / "block.py"
    script.write_text(body, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "default"}
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"the block failed:\n{body}\n--- stderr ---\n{done.stderr[-4000:]}"


@pytest.mark.parametrize("command", COMMANDS)
def test_command_line_parses(command: str):
    argv = shlex.split(command, comments=True)
    assert argv[0] == "asrn"
    try:
        build_parser().parse_args(argv[1:])
    except SystemExit as exc:
        pytest.fail(f"`{command}` does not parse (exit {exc.code})")
