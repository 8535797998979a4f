"""The documentation site's build hooks: maths to MathML, the command-line reference from the
parsers, and nothing fetched from the network when a page is viewed."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import itertools
import re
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
        assert f"| [`asrn {name}`](#asrn-{name}) |" in text  # the top-level table links each command
    page = ref.on_page_markdown(f"# CLI\n\n{ref.MARKER}\n")
    assert ref.MARKER not in page and "usage: asrn demo" in page


def test_cli_reference_gives_each_command_its_options_as_a_table():
    ref = _hook("cli_reference")
    from asrn.cli import build_parser

    text = ref.reference()
    study = text[text.index("## asrn study\n") : text.index("\n## asrn", text.index("## asrn study\n") + 1)]
    assert "| argument | what it does |\n|---|---|\n" in study
    assert "| `--out DIR` | output folder (default: results/studies; results-smoke/studies with --smoke) |" in study
    assert "| `{many-boring,long-games,changing,rebooted,all}` | which study, or all |" in study
    assert "**examples**\n\n```text\n  asrn study all" in study
    # every option of every command is a row, its help (which states its default) in the row
    for name, sub in ref.subcommands(build_parser()).items():
        block = text.split(f"## asrn {name}\n", 1)[1].split("\n## asrn ", 1)[0]
        for action in sub._actions:
            for option in action.option_strings:
                assert f"`{option}" in block, f"asrn {name} {option}: no row"
    # a table row stays one row: pipes and Markdown in a help text are escaped
    assert ref.cell("a | b, 2**63, [x]") == "a \\| b, 2\\*\\*63, \\[x\\]"


def _rendered(pkg) -> set[str]:
    """The paths the API pages render: each ``::: path``, and the public members of a module or class
    shown with its members (the build's filters: no ``_`` names, no imported names but those a
    module exports in ``__all__``)."""
    shown: set[str] = set()
    for page in sorted((ROOT / "docs" / "api").glob("*.md")):
        lines = page.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            match = re.match(r"^::: ([\w.]+)\s*$", line)
            if not match:
                continue
            options = list(itertools.takewhile(lambda s: s.startswith(" ") or not s.strip(), lines[i + 1 :]))
            path = match.group(1)
            shown.add(path)
            if any(re.match(r"\s+members:\s*false", o) for o in options):
                continue
            obj = pkg[path.partition(".")[2]] if "." in path else pkg
            exported = set(obj.exports or ()) if obj.is_module else set()
            shown |= {
                f"{path}.{n}"
                for n, m in obj.members.items()
                if not n.startswith("_") and (not m.is_alias or n in exported)
            }
    return shown


LIBRARY = ("asrn", "asrn.scheme", "asrn.wrappers", "asrn.envs", "asrn.learners", "asrn.stats", "asrn.reporting")
"""The library's modules; with their public submodules and those of asrn.sweep (the experiments and
the JAX engine have their own pages)."""


def _library_modules() -> list[str]:
    import pkgutil

    import asrn
    import asrn.envs
    import asrn.learners
    import asrn.sweep

    names = set(LIBRARY) | {"asrn.sweep"}
    for package in (asrn.envs, asrn.learners, asrn.sweep):
        names |= {m.name for m in pkgutil.iter_modules(package.__path__, package.__name__ + ".")}
    return sorted(n for n in names if not any(part.startswith("_") for part in n.split(".")))


def test_every_public_name_of_the_library_has_an_entry_in_the_reference():
    griffe = pytest.importorskip("griffe")
    pytest.importorskip("stable_baselines3")  # the deep learners are imported to find where they live
    pkg = griffe.load("asrn", search_paths=[str(ROOT / "src")], resolve_aliases=False)
    shown = _rendered(pkg)
    missing = []
    for module_name in _library_modules():
        module = importlib.import_module(module_name)
        if not hasattr(module, "__all__"):
            continue
        if module_name not in shown:
            missing.append(f"{module_name} (module)")
        for name in module.__all__:
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue  # data: shown where its docstring is, not required here
            home = f"{obj.__module__}.{obj.__qualname__}"
            documented = pkg[home.partition(".")[2]].docstring is not None  # what the build reads: the source
            if not ({home, f"{module_name}.{name}"} & shown) or not documented:
                missing.append(f"{module_name}.{name} ({home}{'' if documented else ', no docstring in the source'})")
    assert not missing, "no entry in docs/api/*.md:\n" + "\n".join(missing)


def test_defaults_named_after_a_constant_show_their_values():
    griffe = pytest.importorskip("griffe")
    defaults = _hook("literal_defaults")
    extensions = griffe.load_extensions(defaults.LiteralDefaults())
    pkg = griffe.load("asrn", search_paths=[str(ROOT / "src")], extensions=extensions)
    config = pkg["learners.tabular.TabularConfig"]
    assert config["alpha"].value == "0.1" and config["epsilon_decay"].value == "0.999"
    init = {p.name: p.default for p in config["__init__"].parameters}
    assert init["alpha"] == "0.1" and init["gamma"] == "0.9"
    demo = {p.name: p.default for p in pkg["experiments.demo.run_demo"].parameters}
    assert demo["pulls"] == "10000"
    plain = griffe.load("asrn", search_paths=[str(ROOT / "src")])  # without the extension: the expression
    assert str(plain["learners.tabular.TabularConfig"]["alpha"].value) == "FIG2.alpha"
    assert defaults.literal("FIG2.calibration(10)", config) is None  # a call keeps its expression
    assert defaults.literal("NOT_A_NAME.x", config) is None


def test_the_reference_build_uses_the_defaults_extension():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "- docs/_hooks/literal_defaults.py" in config


def test_code_lines_wrap_in_the_column_and_tables_scroll_in_theirs():
    css = (ROOT / "docs" / "assets" / "extra.css").read_text(encoding="utf-8")
    assert re.search(r"\.md-typeset pre > code \{[^}]*white-space: pre-wrap", css)
    assert re.search(r"\.md-typeset table:not\(\[class\]\) \{[^}]*overflow-x: auto", css)


def test_site_fetches_nothing_at_view_time():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "font: false" in config  # Material would load its fonts from a font service
    assert "extra_javascript" not in config  # no script from elsewhere (maths is MathML)
    assert "http" not in config.split("nav:")[0]


def test_the_sb3_adapters_signatures_show_the_asrn_arguments_with_their_defaults():
    # the reference reads the sources: the mixins' own signatures carry asrn= and record_td=
    griffe = pytest.importorskip("griffe")
    pkg = griffe.load("asrn", search_paths=[str(ROOT / "src")])
    for path in ("learners.onpolicy.OnPolicyASRN", "learners._sb3.OffPolicyASRN"):
        params = {p.name: str(p.default) for p in pkg[path]["__init__"].parameters}
        assert params["asrn"] == "None" and params["record_td"] == "False", path
    assert {p.name: str(p.default) for p in pkg["learners._sb3.OffPolicyASRN"]["__init__"].parameters}[
        "noise_timing"
    ] == "'replay'"


def test_the_guide_says_how_to_get_the_sites_search():
    # Material's search index cannot be read by a page opened from file://: the guide says to serve it
    install = " ".join((ROOT / "docs" / "guide" / "install.md").read_text(encoding="utf-8").split())
    assert "`python -m http.server -d site 8000`" in install and "file://" in install
