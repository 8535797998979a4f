"""The two build steps pyproject.toml cannot state; everything else about the package is there.

- The package description is README.md with its relative links rewritten, since on a package
  index a relative link leads nowhere: to absolute ones under the ``Repository`` URL of
  ``[project.urls]`` when pyproject.toml names one, else to text naming the file (the sdist has
  it). Images are rewritten the same way (without a repository URL, to their alt text).
- The example sweep specs ``examples/sweeps/*.toml`` are copied into the built package as
  ``asrn/sweep/examples/``, so that ``asrn sweep --example`` finds them in a wheel (a source
  checkout, an editable install included, reads them from ``examples/sweeps``).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parent
_LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)")


def _version() -> str:
    text = (ROOT / "src" / "asrn" / "__init__.py").read_text(encoding="utf-8")
    return re.search(r'^__version__ = "([^"]+)"', text, flags=re.M).group(1)


def repository_url(pyproject: str) -> str | None:
    """The ``Repository`` entry of ``[project.urls]`` in the text of pyproject.toml, if any."""
    section = re.search(r"^\[project\.urls\]\n(.*?)(?=^\[|\Z)", pyproject, flags=re.M | re.S)
    if section is None:
        return None
    found = re.search(r'^Repository\s*=\s*"([^"]+)"', section.group(1), flags=re.M)
    return found.group(1).rstrip("/") if found else None


def readme_for_index(text: str, repository: str | None, version: str) -> str:
    """README.md with every relative link and image made absolute under ``repository`` (at the tag
    ``v<version>``), or, without a repository, made text: ``label (`path`)``, an image its alt text."""

    def rewrite(match: re.Match) -> str:
        bang, label, target = match.groups()
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            return match.group(0)  # absolute (https:, mailto:) or an anchor of the page itself
        path = target.removeprefix("./")
        if repository is not None:
            kind = "raw" if bang else "blob"
            return f"{bang}[{label}]({repository}/{kind}/v{version}/{path})"
        if bang:
            alt = " ".join(label.split())
            return f"*[Figure: {alt} (`{path}` in the source distribution)]*"
        return f"{label} (`{path}`)"

    return _LINK.sub(rewrite, text)


def _long_description() -> str:
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    return readme_for_index(readme, repository_url(pyproject), _version())


def _build_py():
    from setuptools.command.build_py import build_py

    class BuildPy(build_py):
        """setuptools' build_py, then the example sweep specs copied into the package."""

        def run(self) -> None:
            super().run()
            if getattr(self, "editable_mode", False):
                return  # an editable install reads them from the source tree
            target = Path(self.build_lib) / "asrn" / "sweep" / "examples"
            target.mkdir(parents=True, exist_ok=True)
            for spec in sorted((ROOT / "examples" / "sweeps").glob("*.toml")):
                shutil.copyfile(spec, target / spec.name)

    return BuildPy


if __name__ == "__main__":
    from setuptools import setup

    setup(
        long_description=_long_description(),
        long_description_content_type="text/markdown",
        cmdclass={"build_py": _build_py()},
    )
