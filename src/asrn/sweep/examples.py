"""The example sweep specs (``examples/sweeps/*.toml`` in the source tree), reachable from a wheel.

The build copies them into the package (``asrn/sweep/examples/``, see ``setup.py``); in a source
checkout, an editable install included, they are read from ``examples/sweeps/``. ``asrn sweep
--example`` lists them and ``asrn sweep --example NAME`` prints one, to save and run::

    asrn sweep --example fig5-small > fig5-small.toml
    asrn sweep fig5-small.toml --out runs/fig5-small
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent


def example_dir() -> Path | None:
    """The folder holding the example specs: the package's copy, else the source tree's; ``None`` if neither."""
    for folder in (_HERE / "examples", _HERE.parents[2] / "examples" / "sweeps"):
        if folder.is_dir() and any(folder.glob("*.toml")):
            return folder
    return None


def example_names() -> list[str]:
    """The names of the example specs (file stems), sorted."""
    folder = example_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder else []


def example_text(name: str) -> str:
    """The spec ``name`` as written (its comments included); ``ValueError`` naming the choices."""
    names = example_names()
    if name not in names:
        choices = ", ".join(names) if names else "none are installed"
        raise ValueError(f"no example sweep spec {name!r}; choose from {choices}")
    folder = example_dir()
    assert folder is not None
    return (folder / f"{name}.toml").read_text(encoding="utf-8")


def example_summary(name: str) -> str:
    """The first sentence of the spec's opening comment: what it runs."""
    words = []
    for line in example_text(name).splitlines():
        if not line.startswith("#"):
            break
        words.append(line.lstrip("#").strip())
    text = " ".join(words)
    end = next((i + 1 for i, c in enumerate(text) if c == "." and text[i + 1 : i + 2] in (" ", "")), len(text))
    return text[:end]


__all__ = ["example_dir", "example_names", "example_summary", "example_text"]
