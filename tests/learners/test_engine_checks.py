"""The two bandit engines (the compiled simulator and the numpy learner) apply the same checks:
a run whose numbers overflow the float range fails on both, never reports NaN as a result; sizes
that cannot fit in memory are refused before anything is allocated, on both; malformed pull
windows are refused."""

from __future__ import annotations

import numpy as np
import pytest

from asrn import _validate
from asrn.envs.bandit import BanditArms
from asrn.experiments.bandit.sweep import BanditParams, run_bandit
from asrn.learners.fast import simulate
from asrn.learners.tabular import TabularConfig, run_tabular
from asrn.scheme import ASRNConfig

ENGINES = ("fast", "numpy")
OVERFLOW = r"overflow"


def _run(engine, arms, agents, pulls, asrn=None, **kwargs):
    config = TabularConfig()
    if engine == "fast":
        return simulate(config, arms, agents, pulls, seed=0, asrn=asrn, **kwargs)
    return run_tabular(config, arms, agents, pulls, seed=0, asrn=asrn, **kwargs)


@pytest.mark.parametrize("engine", ENGINES)
def test_asrn_on_rewards_whose_variance_overflows_fails_on_both_engines(engine):
    # sigma 1e160: the draws are finite, but their squares (the ASRN fit's variance) are not.
    params = BanditParams(sigma_right=1e160, asrn=True, engine=engine, agents=4, pulls=300)
    with pytest.raises(ValueError, match=OVERFLOW):
        run_bandit(params, 0)
    with pytest.raises(ValueError, match=OVERFLOW):
        _run(engine, BanditArms(0.0, 0.0, 1.0, 1e160), 4, 300, asrn=ASRNConfig(calibration=30))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("engine", ENGINES)
def test_q_values_that_overflow_fail_on_both_engines(engine):
    # mu 1e308: the optimal initial Q is mu / (1 - gamma), beyond the float range.
    with pytest.raises(ValueError, match=r"non-finite Q.*overflow"):
        _run(engine, BanditArms(0.0, 0.0, 1e308, 0.0), 3, 50)


@pytest.mark.parametrize("engine", ENGINES)
def test_finite_runs_near_the_limits_still_pass(engine):
    # Without ASRN, rewards of 1e160 are learned from (nothing squares them).
    params = BanditParams(sigma_right=1e160, engine=engine, agents=4, pulls=300)
    out = run_bandit(params, 0)
    assert np.isfinite(out["q_right_mean"]) and np.isfinite(out["q_left_mean"])


def test_a_sweep_fails_the_overflowing_units_on_both_engines(tmp_path):
    from asrn.sweep import read_results, run_sweep

    spec = {
        "experiment": "bandit",
        "seeds": [0],
        "params": {"agents": 4, "pulls": 300, "sigma_right": 1e160, "asrn": True},
        "grid": {"engine": list(ENGINES)},
    }
    run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    rows, _ = read_results(tmp_path / "s")
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("overflow" in r["error"] for r in rows)


# -- memory: every entry point estimates before it allocates ------------------------------------
# The machine is made to look small (70 MiB available), so that the runs refused stay small too:
# should a check go missing, the run that follows allocates a few hundred MB at most.

SMALL = 70 * 2**20


@pytest.fixture
def small_machine(monkeypatch):
    monkeypatch.setattr(_validate, "available_memory", lambda: SMALL)


@pytest.mark.parametrize("engine", ENGINES)
def test_runs_that_cannot_fit_in_memory_are_refused_before_allocating(engine, small_machine):
    # 200000 agents x 50 pulls of 8-byte records: 80 MB, more than 90% of 70 MiB.
    record = "trace" if engine == "fast" else ("reward",)
    with pytest.raises(ValueError, match=r"needs about .* of memory, but 70\.0 MiB is available"):
        _run(engine, BanditArms(), 200_000, 50, record=record)
    # Even with nothing recorded, the agents' own state must fit.
    record = "final" if engine == "fast" else ()
    with pytest.raises(ValueError, match=r"needs about .* of memory"):
        _run(engine, BanditArms(), 10**15, 10, record=record)


def test_run_tabular_with_asrn_counts_the_calibration_buffers(small_machine):
    # 100000 agents: their state (~18 MB) fits, their 100 calibration pairs each (160 MB) do not.
    with pytest.raises(ValueError, match=r"needs about .* of memory"):
        run_tabular(TabularConfig(), BanditArms(), 100_000, 5, asrn=ASRNConfig(calibration=100), record=())
    assert run_tabular(TabularConfig(), BanditArms(), 100_000, 5, record=()).q_final.shape == (100_000, 2)


def test_demo_with_a_huge_agent_count_fails_with_one_line(capsys):
    from asrn.cli import main

    assert main(["demo", "--agents", "99999999999999999999"]) == 2
    err = capsys.readouterr().err
    assert "needs about" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# -- pull windows ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "windows, match",
    [
        ([(60, 30)], r"windows\[0\] must be a pull range \(start, stop\) with start <= stop, got \(60, 30\)"),
        ([(0, 10), (5,)], r"windows\[1\] must be a pull range \(start, stop\)"),
        ([(0, -1)], r"windows\[0\] stop must be an integer >= 0"),
        ([(-5, 10)], r"windows\[0\] start must be an integer >= 0"),
        (5, r"windows must be a sequence of \(start, stop\) pull ranges, got int"),
    ],
)
def test_reversed_or_malformed_windows_are_refused(windows, match):
    with pytest.raises(ValueError, match=match):
        simulate(TabularConfig(), BanditArms(), 4, 100, windows=windows)


def test_well_formed_windows_still_run():
    run = simulate(TabularConfig(), BanditArms(), 4, 100, windows=[(0, 50), (50, 100), (10, 10)])
    assert run.window_stats.shape == (4, 3, 4)
    assert run.window_stats[:, 2].sum() == 0.0


def test_the_vectorised_scheme_and_bandit_estimate_their_memory(small_machine):
    from asrn.envs.karmed import VectorKArmedBandit
    from asrn.scheme import ASRNBatch

    # 100000 agents x 100 calibration pairs x 2 buffers x 8 bytes: 160 MB.
    with pytest.raises(ValueError, match=r"ASRNBatch of 100000 .* needs about .* of memory"):
        ASRNBatch(100_000, ASRNConfig(calibration=100), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"VectorKArmedBandit of 10000000 .* needs about .* of memory"):
        VectorKArmedBandit(10_000_000, BanditArms(), np.random.default_rng(0))
    assert ASRNBatch(1000, ASRNConfig(calibration=100), np.random.default_rng(0)).n == 1000
