"""Resources: a few lines of input cannot exhaust memory or produce names no file system takes.

Sweep sizes are counted from the spec's numbers before anything is built; runs whose size the user
sets are estimated before they allocate; seeds are bounded to [0, 2**63).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import asrn._validate as validate
from asrn._validate import available_memory, check_memory, check_seed, format_bytes
from asrn.sweep import parse_spec
from hardening_support import cli, error_line


def _spec(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text('experiment = "probe"\n' + text)
    return path


def _dry(tmp_path, text, *extra):
    return cli(["sweep", str(_spec(tmp_path, text)), "--out", str(tmp_path / "out"), "--dry-run", *extra])


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("seeds = { start = 0, count = 1000000000 }", "seeds.count (1000000000) = 1000000000 units"),
        ("seeds = { count = 1000000000000000000000000 }", "seeds.count (1000000000000000000000000)"),
        (
            "seeds = [0]\n[grid]\nloc = { start = 0, stop = 1, num = 1000 }\n"
            "scale = { start = 1, stop = 2, num = 1000 }\ndraws = { start = 1, stop = 1000, num = 1000 }",
            "grid.loc.num (1000) x grid.scale.num (1000) x grid.draws.num (1000) = 1000000000 units",
        ),
        ("seeds = { count = 1000 }\n[grid]\nloc = [" + ", ".join(map(str, range(200))) + "]", "x grid.loc (200)"),
    ],
)
def test_huge_sweeps_are_refused_at_once_naming_the_fields(tmp_path, text, names):
    start = time.perf_counter()
    code, _, err = _dry(tmp_path, text)
    assert code == 2 and names in error_line(err) and "raise it with --max-units" in err
    assert time.perf_counter() - start < 5  # counted, not built
    assert not (tmp_path / "out").exists()


def test_the_unit_limit_is_a_flag(tmp_path):
    text = "seeds = { count = 4 }\n[grid]\nloc = [0.0, 1.0, 2.0]"
    code, _, err = _dry(tmp_path, text, "--max-units", "11")
    assert code == 2 and "= 12 units, more than the limit of 11" in error_line(err)
    code, out, _ = _dry(tmp_path, text, "--max-units", "12")
    assert code == 0 and "3 cell(s) x 4 seed(s) = 12 units" in out
    assert _dry(tmp_path, text, "--max-units", "0")[0] == 2


@pytest.mark.parametrize(
    "seeds",
    ["[" + "1" * 251 + "]", "[9223372036854775808]", "{ start = 9223372036854775807, count = 2 }", "[-1]", "[1.5]"],
)
def test_seeds_outside_0_to_2_63_are_refused(tmp_path, seeds):
    code, _, err = _dry(tmp_path, f"seeds = {seeds}")
    assert code == 2 and "seeds" in error_line(err) and len(error_line(err)) < 300


def test_the_largest_seed_runs_and_names_its_file(tmp_path):
    spec = parse_spec({"experiment": "probe", "seeds": [2**63 - 1]})
    (unit,) = spec.units()
    assert unit.uid == f"c0-s{2**63 - 1}"


def test_check_seed():
    assert check_seed(0) == 0 and check_seed(np.int64(2**62)) == 2**62
    for bad in (-1, 2**63, 10**250, 1.0, True, "3", None):
        with pytest.raises(ValueError, match=r"seed must be an integer in \[0, 2\*\*63\)"):
            check_seed(bad)


def test_int_parameters_are_64_bit(tmp_path):
    code, _, err = _dry(tmp_path, "seeds = [0]\n[params]\ndraws = 100000000000000000000000")
    assert code == 2 and "params.draws: must be a 64-bit integer" in error_line(err)


def test_memory_estimate_says_what_is_needed_and_what_there_is(monkeypatch):
    monkeypatch.setattr(validate, "available_memory", lambda: 8 * 2**30)
    check_memory(1e9, "a run")
    with pytest.raises(ValueError, match=r"a run needs about 14.6 TiB of memory, but 8.0 GiB is available"):
        check_memory(16e12, "a run")
    monkeypatch.setattr(validate, "available_memory", lambda: None)
    check_memory(1e30, "a run")  # nothing can tell: no refusal


def test_small_estimates_pass_without_reading_the_system(monkeypatch):
    def unreadable():
        raise AssertionError("read for an estimate under ALWAYS_AVAILABLE")

    monkeypatch.setattr(validate, "available_memory", unreadable)
    check_memory(validate.ALWAYS_AVAILABLE - 1, "a small run")
    monkeypatch.setattr(validate, "available_memory", lambda: validate.ALWAYS_AVAILABLE // 2)
    with pytest.raises(ValueError, match="a run needs about 64.0 MiB"):
        check_memory(validate.ALWAYS_AVAILABLE, "a run")


def test_available_memory_reads_meminfo_and_falls_back(monkeypatch):
    first = available_memory()
    assert first is None or first > 0

    def no_meminfo(*args, **kwargs):
        raise OSError("no /proc here")

    monkeypatch.setattr(validate, "open", no_meminfo, raising=False)
    fallback = available_memory()
    assert fallback is None or fallback > 0
    assert format_bytes(512) == "512 B" and format_bytes(3 * 2**30) == "3.0 GiB"


def test_big_and_nested_spec_files_are_refused_by_name(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text('experiment = "probe"\nseeds = [0]\ndescription = "' + "x" * (5 * 2**20) + '"\n')
    code, _, err = cli(["sweep", str(big), "--out", str(tmp_path / "o"), "--dry-run"])
    assert code == 2 and "big.toml' is larger than 4 MiB" in error_line(err)
    nested = tmp_path / "nested.toml"
    nested.write_text("a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    code, _, err = cli(["sweep", str(nested), "--out", str(tmp_path / "o"), "--dry-run"])
    assert code == 2 and "nested.toml'" in error_line(err)


def test_report_resamples_are_bounded(tmp_path):
    code, _, err = cli(["report", str(tmp_path), "--resamples", "1000000000"])
    assert code == 2 and "--resamples must be in [1, 1000000]" in error_line(err)


def test_the_bandit_simulator_refuses_a_run_that_cannot_fit_before_allocating():
    from asrn.envs.bandit import BanditArms
    from asrn.learners.fast import simulate
    from asrn.learners.tabular import TabularConfig

    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"a run of 1000000000000 agents .* needs about 21.8 TiB of memory, but"):
        simulate(TabularConfig(), BanditArms(0.0, 0.0, 1.0, 10.0), 10**12, 10_000, seed=0)
    with pytest.raises(ValueError, match="record='trace'.* needs about"):
        simulate(TabularConfig(), BanditArms(0.0, 0.0, 1.0, 10.0), 10**6, 10**6, seed=0, record="trace")
    assert time.perf_counter() - start < 2


def test_reproduce_with_too_many_agents_is_one_line(tmp_path):
    code, _, err = cli(["reproduce", "fig2", "--agents", "1000000000000", "--out", str(tmp_path / "o")])
    assert code == 2 and "needs about 21.8 TiB of memory" in error_line(err)


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "fig2", "--seed", str(2**63)],
        ["reproduce", "fig2", "--seed", "-1"],
        ["reproduce", "fig2", "--seed", "1" * 251],
        ["demo", "--seed", str(2**63)],
        pytest.param(["drive", "--smoke", "--seed-start", str(2**63 - 1), "--seeds", "2"], marks=pytest.mark.deep),
        pytest.param(["consultant", "--smoke", "--seed-start", str(2**63 - 1), "--seeds", "2"], marks=pytest.mark.deep),
    ],
)
def test_every_command_bounds_its_seeds_before_running(tmp_path, argv):
    if argv[0] in ("drive", "consultant"):
        pytest.importorskip("stable_baselines3")
    extra = [] if argv[0] == "demo" else ["--out", str(tmp_path / "o")]
    code, _, err = cli([*argv, *extra])
    assert code == 2 and "[0, 2**63)" in error_line(err)
    assert not (tmp_path / "o").exists()


def test_a_pool_of_more_workers_than_memory_holds_is_refused_before_anything_is_written(tmp_path):
    spec = _spec(tmp_path, "seeds = { count = 100000 }")
    for extra in ([], ["--dry-run"]):
        code, _, err = cli(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "100000", *extra])
        assert code == 2 and "a pool of 100000 worker processes (--workers 100000) needs about" in error_line(err)
        assert not (tmp_path / "out").exists()


def test_a_fig5_grid_that_cannot_fit_is_refused_before_allocating(tmp_path):
    code, _, err = cli(["reproduce", "fig5", "--grid", "100000", "--no-progress", "--out", str(tmp_path / "o")])
    assert code == 2 and "fig 5's grid of 100000 x 100000 cells needs about 298.0 GiB of memory" in error_line(err)
