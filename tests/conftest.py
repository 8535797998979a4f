"""Test-suite setup shared by every folder under tests/.

The helpers `hardening_support` and `sb3_support` live in tests/ and are imported by tests in
subfolders (tests/sweep/, tests/experiments/, ...), so tests/ goes on sys.path. pytest imports
test modules by basename (rootdir-relative "prepend" mode, no packages), so two test files with
the same basename in different folders would clash: that is refused here with a message naming
both, instead of pytest's "import file mismatch" later on.

Every test runs with matplotlib's settings as it found them: a library a test imports may set a
style at import time (bsuite's analyses set a ggplot-like one, with a figure size twice the
default), which would otherwise change every figure drawn by the tests that follow.
"""

import sys
from collections import defaultdict
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))


def _duplicate_basenames(root: Path) -> dict[str, list[Path]]:
    seen: dict[str, list[Path]] = defaultdict(list)
    for path in sorted(root.rglob("test_*.py")):
        seen[path.name].append(path.relative_to(root))
    return {name: paths for name, paths in seen.items() if len(paths) > 1}


def pytest_configure(config: pytest.Config) -> None:
    clashes = _duplicate_basenames(TESTS)
    if clashes:
        lines = [f"{name}: {', '.join(str(p) for p in paths)}" for name, paths in clashes.items()]
        raise pytest.UsageError("test file basenames must be unique under tests/: " + "; ".join(lines))


@pytest.fixture(autouse=True)
def _matplotlib_settings_restored():
    import matplotlib

    with matplotlib.rc_context():
        yield
