"""The release as a user gets it: the sdist and the wheel hold what they must, pass `twine check`,
and the package description has no relative link (a package index cannot follow one).

The built files are taken from ``$ASRN_DIST`` when it names a folder (``make install-test`` builds
them once), else built here."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import tarfile
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

import asrn

ROOT = Path(__file__).resolve().parents[1]


def _setup_module():
    spec = importlib.util.spec_from_file_location("asrn_setup", ROOT / "setup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # setup() runs only as __main__
    return module


def test_readme_links_become_absolute_under_a_repository_or_text_without_one():
    setup = _setup_module()
    text = (
        "See [the guide](docs/guide/sb3.md), [the paper](https://arxiv.org/abs/1905.10144) and [below](#install).\n"
        "![Fig 2 reproduced: the fraction\nof agents](docs/figures/fig2.png)\n[LICENSE](./LICENSE)"
    )
    repo = "https://example.org/asrn"
    absolute = setup.readme_for_index(text, repo, "0.2.0")
    assert "[the guide](https://example.org/asrn/blob/v0.2.0/docs/guide/sb3.md)" in absolute
    assert (
        "![Fig 2 reproduced: the fraction\nof agents](https://example.org/asrn/raw/v0.2.0/docs/figures/fig2.png)"
        in (absolute)
    )
    assert "[LICENSE](https://example.org/asrn/blob/v0.2.0/LICENSE)" in absolute
    assert "[the paper](https://arxiv.org/abs/1905.10144)" in absolute and "[below](#install)" in absolute
    plain = setup.readme_for_index(text, None, "0.2.0")
    assert plain.startswith("See the guide (`docs/guide/sb3.md`), [the paper](https://arxiv.org/abs/1905.10144)")
    assert (
        "*[Figure: Fig 2 reproduced: the fraction of agents (`docs/figures/fig2.png` in the source distribution)]*"
        in (plain)
    )
    assert "LICENSE (`LICENSE`)" in plain


def test_the_repository_url_is_read_from_project_urls_only():
    setup = _setup_module()
    assert setup.repository_url('[project.urls]\nPaper = "https://a"\nRepository = "https://r/x/"\n') == "https://r/x"
    assert setup.repository_url('[project.urls]\nPaper = "https://a"\n[tool.x]\nRepository = "https://r"\n') is None
    named = setup.repository_url((ROOT / "pyproject.toml").read_text())
    assert named is None or named.startswith("https://")


def test_version_classifiers_and_changelog_agree():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert asrn.__version__ == "0.2.0"
    versions = [c.rsplit(":: ", 1)[1] for c in project["classifiers"] if re.match(r".*Python :: 3\.\d+$", c)]
    assert versions == ["3.10", "3.11", "3.12", "3.13"]
    assert project["requires-python"] == ">=3.10"
    changelog = (ROOT / "CHANGELOG.md").read_text()
    released = re.search(r"^## \[0\.2\.0\] - (\d{4}-\d{2}-\d{2})$", changelog, flags=re.M)
    assert released, "no dated 0.2.0 section"
    section = changelog[released.end() : changelog.index("## [0.1.0]")]
    assert all(f"### {kind}" in section for kind in ("Added", "Changed", "Deprecated", "Fixed"))
    assert changelog.index("## [Unreleased]") < released.start()  # what comes next goes above it
    assert f"version: {asrn.__version__}\n" in (ROOT / "CITATION.cff").read_text()
    for extra in ("nbclient", "nbformat", "ipykernel"):
        assert any(d.startswith(extra) for d in project["optional-dependencies"]["dev"])


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    given = os.environ.get("ASRN_DIST")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return out


def _one(folder: Path, pattern: str) -> Path:
    (path,) = folder.glob(pattern)
    return path


@pytest.mark.slow
def test_the_sdist_holds_the_tests_examples_and_release_files(dist):
    sdist = _one(dist, f"asrn-{asrn.__version__}.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    wanted = {
        "tests/conftest.py", "tests/sb3_support.py", "tests/docs/test_docs.py", "tests/learners/test_dqn.py",
        "tests/envs/test_asrn_reward.py", "tests/sweep/test_sweep.py", "tests/jax/test_jax_scheme.py",
        "CHANGELOG.md", "CITATION.cff", "LICENSE", "README.md", "setup.py", "mkdocs.yml", "Makefile",
        "examples/gymnasium_asrn_wrapper.py", "examples/sweeps/fig5-small.toml", "docs/figures/fig2.png",
        "src/asrn/__init__.py", "src/asrn/py.typed",
    }  # fmt: skip
    assert wanted <= names, sorted(wanted - names)
    tracked_tests = {str(p.relative_to(ROOT)) for p in (ROOT / "tests").rglob("*.py")}
    assert tracked_tests <= names, sorted(tracked_tests - names)
    notebooks = {str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("*.ipynb")}
    assert notebooks <= names
    assert not [n for n in names if "__pycache__" in n or n.endswith((".pyc", ".asrn-lock"))]


@pytest.mark.slow
def test_the_wheel_ships_the_example_specs_and_a_description_without_relative_links(dist):
    wheel = _one(dist, f"asrn-{asrn.__version__}-py3-none-any.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        metadata = Parser().parsestr(zf.read(f"asrn-{asrn.__version__}.dist-info/METADATA").decode())
        shipped = {n.rsplit("/", 1)[1]: zf.read(n) for n in names if n.startswith("asrn/sweep/examples/")}
    assert "asrn/py.typed" in names and "asrn/learners/qrdqn.py" in names and "asrn/wrappers.py" in names
    assert not [n for n in names if n.startswith(("tests/", "examples/", "docs/"))]
    specs = {p.name: p.read_bytes() for p in (ROOT / "examples" / "sweeps").glob("*.toml")}
    assert shipped == specs
    description = metadata.get_payload()
    targets = re.findall(r"\]\(([^)\s]+)\)", description)
    assert targets and all(t.startswith(("https://", "#")) for t in targets), targets
    assert "docs/guide/sb3.md" in description  # named as text
    assert metadata["Version"] == asrn.__version__
    assert metadata.get_all("Classifier").count("Programming Language :: Python :: 3.13") == 1


@pytest.mark.slow
def test_twine_check_passes(dist):
    files = [str(p) for p in sorted(dist.glob("asrn-*"))]
    result = subprocess.run(
        [sys.executable, "-m", "twine", "check", "--strict", *files], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.count("PASSED") == 2
