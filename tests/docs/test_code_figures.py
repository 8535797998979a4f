"""Figures the install and troubleshooting pages state about the code are the code's, and a figure
quoted on several pages (a measured time, the test environment's size) is the same on each."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def text(relative: str) -> str:
    return " ".join((ROOT / relative).read_text(encoding="utf-8").split())


def test_the_compile_notice_quoted_is_the_one_printed():
    from asrn.learners.fast import COMPILE_SECONDS

    page = text("docs/guide/troubleshooting.md")
    assert f"`compiling the simulator once (~{COMPILE_SECONDS['first']} s)`" in page
    assert f"`(~{COMPILE_SECONDS['more']} s)` for each further one" in page


def test_the_drive_figures_quoted_are_its_settings():
    from asrn.experiments.drive.config import BOX, LAST_EPISODES, DriveConfig

    page = text("docs/guide/troubleshooting.md")
    assert f"made every {DriveConfig().eval_every} steps" in page
    assert f"the paper's metric needs {LAST_EPISODES + BOX - 1} training episodes" in page


def test_the_demo_smoke_size_quoted_is_its_size():
    from asrn.experiments.demo import SMOKE

    for page in ("docs/guide/install.md", "docs/guide/troubleshooting.md"):
        assert f"{SMOKE['agents']} agents" in text(page) and f"{SMOKE['pulls']} pulls" in text(page), page


def test_the_torch_version_and_the_environment_size_agree_with_the_makefile():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    version = re.search(r"^TORCH_VERSION \?= (\S+)$", makefile, flags=re.M).group(1)
    size = re.search(r"a ([\d.]+ GB) environment", makefile).group(1)
    for page in ("docs/guide/install.md", "docs/guide/troubleshooting.md"):
        assert f"`torch=={version}`" in text(page), page
    assert f"`.venv/` is then {size}" in text("docs/guide/install.md")
    assert f"It installs a {size} environment" in text("README.md")


def test_a_measured_time_is_quoted_alike_on_every_page():
    quotes = {
        "`bash .ci/run` took 9 min 51 s": ("README.md", "docs/guide/install.md"),
        "955 tests in 7 min 32 s": ("README.md", "docs/guide/install.md"),
        "`asrn reproduce all --out DIR` took 22 s": ("README.md", "docs/guide/install.md"),
        "`asrn reproduce all --smoke` took 79 s": (
            "README.md",
            "docs/guide/install.md",
            "docs/reference/conventions.md",
        ),
    }
    for quote, pages in quotes.items():
        for page in pages:
            assert quote in text(page), f"{page}: {quote!r}"
    # the reproduce guide states the same first smoke run in its own words
    assert "79 s for `asrn reproduce all --smoke` with an empty cache" in text("docs/guide/reproduce.md")
