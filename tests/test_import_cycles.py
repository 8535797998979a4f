"""The package's modules import one another without a circle.

Every ``import`` statement counts, at the top of a module or inside a function (a deferred import
still ties the two modules together): the graph of ``asrn`` modules they form must have no cycle.
A package's ``__init__`` is a module of its own; importing ``a.b.c`` counts as importing ``a.b.c``
(and not its parents, which Python runs first but which are not what the code uses).
"""

from __future__ import annotations

import ast
from pathlib import Path

import asrn

SRC = Path(asrn.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    if level == 0:
        return name or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def import_graph() -> dict[str, set[str]]:
    """``asrn`` module -> the ``asrn`` modules it imports."""
    files = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_package, node.level, node.module)
                # ``from pkg import mod`` imports the module ``pkg.mod`` when there is one.
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for target in targets:
                if target in files and target != module:
                    graph[module].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_graph_sees_deferred_and_relative_imports():
    graph = import_graph()
    assert "asrn._io" in graph["asrn.cli"]
    # A function-level import is an edge too.
    assert any("asrn.experiments.registry" in targets for targets in graph.values())


KNOWN: list[list[str]] = []
"""Cycles that arrived with code still being written and are to be broken there; each entry must
still be a cycle (remove it once it is broken), and no other cycle may appear."""


def test_no_import_cycle_in_asrn():
    found = cycles(import_graph())
    new = [c for c in found if c not in KNOWN]
    assert new == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in new)
    gone = [c for c in KNOWN if c not in found]
    assert gone == [], f"no longer a cycle, remove it from KNOWN: {gone}"


def test_cycles_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


# --------------------------------------------------------------------------------------------
# Layers: every import points down
# --------------------------------------------------------------------------------------------

LOWER = (
    "asrn._io",
    "asrn._moved",
    "asrn._scheme_kernels",
    "asrn._validate",
    "asrn.envs",
    "asrn.jax",
    "asrn.learners",
    "asrn.reporting",
    "asrn.scheme",
    "asrn.stats",
    "asrn.wrappers",
)
"""The library: none of it imports the sweep, the experiments or the command line. (A module that
names a higher one as a string, imported only when an old name is used, is no import: the
aliases :mod:`asrn._moved` makes, the registry's lazy entries.)"""
SWEEP = "asrn.sweep"
EXPERIMENTS = "asrn.experiments"
REGISTRY = "asrn.experiments.registry"
"""The one module of the experiments the sweep imports: experiments are found by name through it,
and it names their modules as strings, imported when an experiment is first looked up."""
SWEEP_CLIENTS: dict[str, set[str]] = {
    # runs its seeds as sweeps (run_sweep), reads their manifests and results, and refuses more
    # seeds than one sweep takes (MAX_UNITS)
    "asrn.experiments.consultant.experiment": {"asrn.sweep", "asrn.sweep.spec"},
    # computes its chunks on the sweep's backends (a pool, Ray), a chunk to a unit
    "asrn.experiments.suite.run": {"asrn.sweep.backends", "asrn.sweep.spec"},
    # refuses bad --workers / --backend / --address for those backends before anything runs
    "asrn.experiments.suite.cli": {"asrn.sweep.runner"},
}
"""The experiments that are sweep clients, and the modules of the sweep each may import."""


def _within(name: str, *prefixes: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _command_line(module: str) -> bool:
    """A module of the command line alone: ``asrn.cli``, ``asrn.__main__``, a ``cli`` module."""
    return module in ("asrn.cli", "asrn.__main__") or module.endswith(".cli")


def _adds_a_command(module: str) -> bool:
    """A module :mod:`asrn.cli` asks for a subcommand (``register``), which may import a ``cli``
    module: an experiment's package that re-exports its command's ``register``, say."""
    from asrn.cli import COMMAND_MODULES

    return _command_line(module) or module in COMMAND_MODULES


def layer(module: str) -> str:
    """``lower``, ``sweep``, ``experiments`` or ``command line`` (by name; ``asrn`` itself is lower)."""
    if module == "asrn" or _within(module, *LOWER):
        return "lower"
    if _command_line(module):
        return "command line"
    if _within(module, SWEEP):
        return "sweep"
    if _within(module, EXPERIMENTS):
        return "experiments"
    return "none"


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import that runs back up the layers."""
    bad = []
    for module, targets in sorted(graph.items()):
        here = layer(module)
        for target in sorted(targets):
            if _within(module, "asrn._io") and not _within(target, "asrn._io"):
                bad.append(f"{module} imports {target}: asrn._io is the leaf, it imports nothing else of asrn")
            elif here == "lower" and (_within(target, SWEEP, EXPERIMENTS) or _command_line(target)):
                bad.append(f"{module} imports {target}: the library imports nothing above it")
            elif _command_line(target) and not _adds_a_command(module):
                bad.append(f"{module} imports {target}: only the command line imports the command line")
            elif here == "sweep" and _within(target, EXPERIMENTS) and target != REGISTRY:
                bad.append(f"{module} imports {target}: the sweep finds experiments by name ({REGISTRY})")
            elif module == REGISTRY and _within(target, SWEEP, EXPERIMENTS):
                bad.append(f"{module} imports {target}: the registry names experiments' modules as strings")
            elif here == "experiments" and _within(target, SWEEP) and target not in SWEEP_CLIENTS.get(module, ()):
                bad.append(f"{module} imports {target}: only a sweep client imports the sweep (SWEEP_CLIENTS)")
    return bad


def test_every_module_has_a_layer():
    assert [m for m in import_graph() if layer(m) == "none"] == []


def test_every_import_points_down_the_layers():
    bad = layer_violations(import_graph())
    assert bad == [], "imports that run back up: " + "; ".join(bad)


def test_every_sweep_client_still_imports_the_sweep():
    graph = import_graph()
    stale = [m for m in SWEEP_CLIENTS if not any(_within(t, SWEEP) for t in graph[m])]
    assert stale == [], f"no longer a sweep client, remove it from SWEEP_CLIENTS: {stale}"


def test_the_layer_check_finds_each_import_that_runs_back_up():
    graph = import_graph()
    for module, target in [
        ("asrn._io.outdir", "asrn.scheme"),
        ("asrn.stats", "asrn.experiments.deep"),
        ("asrn.learners.tabular", "asrn.sweep.spec"),
        ("asrn.reporting", "asrn.cli"),
        ("asrn.sweep.spec", "asrn.experiments.bandit.sweep"),
        ("asrn.sweep.runner", "asrn.sweep.cli"),
        ("asrn.experiments.registry", "asrn.experiments.probe"),
        ("asrn.experiments.deep", "asrn.sweep.runner"),
        ("asrn.experiments.suite.run", "asrn.sweep.runner"),
        ("asrn.experiments.consultant.experiment", "asrn.experiments.consultant.cli"),
        ("asrn.experiments.drive.run", "asrn.cli"),
    ]:
        assert target in graph and target not in graph[module], (module, target)
        bad = layer_violations({**graph, module: graph[module] | {target}})
        assert [b for b in bad if b.startswith(f"{module} imports {target}:")], (module, target)


# --------------------------------------------------------------------------------------------
# Old names: aliases for users' code, never imported by asrn itself
# --------------------------------------------------------------------------------------------


def moved_aliases() -> dict[str, tuple[set[str], bool]]:
    """``asrn`` module -> (the names it keeps as aliases of their new place through
    :func:`asrn._moved.moved_names`, whether the module is nothing but those aliases). Read from
    the source, importing nothing (the JAX engine's aliases need no jax here)."""
    found = {}
    for path in SRC.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        if "moved_names(" not in text or path.name == "_moved.py":
            continue
        tree = ast.parse(text)
        namespace: dict = {}
        for node in tree.body:  # the module's plain assignments (its map of moved names among them)
            if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
                try:
                    exec(compile(ast.Module([node], []), str(path), "exec"), namespace)
                except Exception:  # an assignment from what the module imports: not the map
                    pass
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "moved_names" and len(node.args) == 2:
                names = set(eval(compile(ast.Expression(node.args[1]), str(path), "eval"), namespace))
                own = [n for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef) and n.name != "__dir__"]
                found[_module_name(path)] = (names, not own)
    return found


def alias_imports(graph_files: dict[str, Path], aliases: dict[str, tuple[set[str], bool]]) -> list[str]:
    """Every import in ``asrn`` of an old name (or of a module that is only old names)."""
    bad = []
    for module, path in sorted(graph_files.items()):
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                bad += [f"{module} imports {a.name}" for a in node.names if aliases.get(a.name, (set(), False))[1]]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_package, node.level, node.module)
                for a in node.names:
                    if aliases.get(f"{base}.{a.name}", (set(), False))[1]:
                        bad.append(f"{module} imports {base}.{a.name}")
                    elif a.name in aliases.get(base, (set(), False))[0]:
                        bad.append(f"{module} imports {base}.{a.name}")
    return bad


def _files() -> dict[str, Path]:
    return {_module_name(p): p for p in SRC.rglob("*.py")}


def test_asrn_imports_no_old_name_of_its_own():
    """The aliases (``asrn.jax.cli``, ``asrn.jax.experiment``, ``asrn.jax.dose``, moved names of a
    module) resolve to the experiments when used: an import of one from asrn would run back up."""
    aliases = moved_aliases()
    assert {"asrn.jax.cli", "asrn.jax.experiment", "asrn.jax.dose"} <= {m for m, (_, pure) in aliases.items() if pure}
    bad = alias_imports(_files(), aliases)
    assert bad == [], "imports of old names: " + "; ".join(bad)


def test_the_alias_check_finds_an_import_of_an_old_name(tmp_path):
    aliases = moved_aliases()
    for text in (
        "from asrn.jax.cli import main\n",
        "from asrn.jax import cli\n",
        "import asrn.jax.dose\n",
        "from asrn.experiments.consultant.experiment import load_runs\n",
    ):
        path = tmp_path / "m.py"
        path.write_text(text)
        assert alias_imports({"asrn.experiments.consultant.cli": path}, aliases), text
    path.write_text("from asrn.experiments.consultant_jax.cli import main\nimport asrn.jax.runner\n")
    assert alias_imports({"asrn.experiments.consultant.cli": path}, aliases) == []
