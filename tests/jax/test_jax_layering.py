"""The JAX engine is a library: nothing in ``asrn.jax`` imports the experiments (nor the sweep, which
imports them, nor the command line), so a user's own training code imports the engine alone.

Every ``import`` counts, at the top of a module or inside a function, absolute or relative; the
modules that moved out keep their old names as aliases that name their new place as a string and
import it only when an old name is used.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import asrn

SRC = Path(asrn.__file__).resolve().parent
ENGINE = "asrn.jax"
UPPER = ("asrn.experiments", "asrn.sweep", "asrn.cli")


def _module(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    package = parts[-1] == "__init__"
    if package:
        parts.pop()
    return ".".join(parts), package


def imported(tree: ast.AST, module: str, package: bool) -> list[tuple[int, str]]:
    """``(line, module)`` for every import in ``tree``, relative ones resolved."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found += [(node.lineno, target)] + [(node.lineno, f"{target}.{a.name}") for a in node.names]
    return found


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def engine_modules() -> list[tuple[str, Path, bool]]:
    out = []
    for path in sorted((SRC / "jax").rglob("*.py")):
        module, package = _module(path)
        out.append((module, path, package))
    return out


def upward_imports() -> list[str]:
    bad = []
    for module, path, package in engine_modules():
        for line, target in imported(ast.parse(path.read_text(encoding="utf-8")), module, package):
            if any(_within(target, up) for up in UPPER):
                bad.append(f"{module}:{line} imports {target}")
    return sorted(set(bad))


def test_no_module_of_the_engine_imports_the_experiments_the_sweep_or_the_command_line():
    bad = upward_imports()
    assert bad == [], "the engine imports what is built on it: " + "; ".join(bad)


def test_the_check_sees_deferred_and_relative_imports():
    code = "def f():\n    from ..experiments import registry\nimport asrn.sweep.backends\n"
    found = [t for _, t in imported(ast.parse(code), "asrn.jax.runner", False)]
    assert "asrn.experiments" in found and "asrn.sweep.backends" in found


def test_importing_every_module_of_the_engine_loads_no_experiment():
    pytest.importorskip("jax")
    names = [m for m, _, _ in engine_modules()]
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        "print(sorted(m for m in sys.modules if m.startswith(('asrn.experiments', 'asrn.sweep', 'asrn.cli'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("blocked", ["flax", "optax", "gymnax"])
def test_without_a_module_of_the_extra_the_engine_names_it_in_one_line(blocked):
    code = f"import sys; sys.modules[{blocked!r}] = None\nimport asrn.jax"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("ModuleNotFoundError: asrn.jax needs " + blocked) and "pip install 'asrn[jax]'" in last
