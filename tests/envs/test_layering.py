"""The lower layers never import the experiments: no arrow back up the house.

The environments, the learners and the scheme are what the experiments are built from; an
import the other way (an env taking its defaults from a figure's module, say) ties a library
layer to an application of it. Every ``import`` counts, at the top of a module or inside a
function, absolute or relative.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import asrn

SRC = Path(asrn.__file__).resolve().parent
LOWER = ("asrn.envs", "asrn.learners", "asrn.scheme", "asrn._scheme_kernels", "asrn._validate")
UPPER = "asrn.experiments"


def _module(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    package = parts[-1] == "__init__"
    if package:
        parts.pop()
    return ".".join(parts), package


def _imported(tree: ast.AST, module: str, package: bool) -> list[tuple[int, str]]:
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


def upward_imports() -> list[str]:
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        module, package = _module(path)
        if not any(_within(module, low) for low in LOWER):
            continue
        for line, target in _imported(ast.parse(path.read_text(encoding="utf-8")), module, package):
            if _within(target, UPPER):
                bad.append(f"{module}:{line} imports {target}")
    return sorted(set(bad))


def test_no_lower_layer_imports_the_experiments():
    bad = upward_imports()
    assert bad == [], "imports back up the house: " + "; ".join(bad)


def test_the_check_sees_relative_and_deferred_imports(tmp_path):
    code = "def f():\n    from ..experiments import demo\nimport asrn.experiments.bandit\n"
    found = [t for _, t in _imported(ast.parse(code), "asrn.learners.tabular", False)]
    assert "asrn.experiments" in found and "asrn.experiments.bandit" in found
    assert [t for _, t in _imported(ast.parse("from . import karmed"), "asrn.envs", True)] == [
        "asrn.envs",
        "asrn.envs.karmed",
    ]


def test_the_bandit_settings_live_with_the_env_and_the_old_names_warn_once():
    import importlib
    import warnings

    from asrn.envs.bandit import FIG2, BanditArms, Fig2Parameters
    from asrn.learners.tabular import TabularConfig

    assert BanditArms() == BanditArms(FIG2.mu_left, FIG2.sigma_left, FIG2.mu_right, FIG2.sigma_right)
    assert TabularConfig().alpha == FIG2.alpha and TabularConfig().epsilon_decay == FIG2.epsilon_decay
    old = importlib.import_module("asrn.experiments.bandit.fig2")
    old._warned.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert old.FIG2 is FIG2 and old.Fig2Parameters is Fig2Parameters
        assert old.FIG2 is FIG2  # a second use: no second warning
    moved = [w for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(moved) == 2 and "asrn.envs.bandit.FIG2" in str(moved[0].message)
    assert {"FIG2", "Fig2Parameters"} <= set(dir(old))
    with pytest.raises(AttributeError):
        old.NOT_THERE  # noqa: B018
