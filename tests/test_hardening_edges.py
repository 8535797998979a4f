"""Edges of the older surfaces: a demo too big for memory refused with the size that fits and a
long one showing progress; a study's --agents kept under --smoke; scheme calls that raise part-way
leaving the scheme as it was; a report of values near the float range's end; and bad input
(exit 2) told apart from a crash inside a run (a traceback, exit 1)."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

from asrn import _validate
from asrn.cli import build_parser, main
from asrn.experiments import demo
from asrn.scheme import ASRN, ASRNBatch, ASRNConfig
from hardening_support import cli, error_line

GIB = 2**30

# --------------------------------------------------------------------------------------------
# asrn demo: memory estimated up front, progress on long work
# --------------------------------------------------------------------------------------------


def test_a_demo_too_big_for_memory_is_refused_with_the_largest_size_that_fits(monkeypatch):
    monkeypatch.setattr(_validate, "available_memory", lambda: 4 * GIB)
    code, out, err = cli(["demo", "--agents", "100000000", "--pulls", "100"])
    assert code == 2 and out == ""
    line = error_line(err)
    assert "a run of 100000000 agents x 100 pulls needs about 90.9 GiB of memory, 4.0 GiB is available" in line
    most = int(re.search(r"at most --agents (\d+) fits at --pulls 100", line).group(1))
    budget = 0.9 * 4 * GIB
    assert demo.memory_needed(most, 100) <= budget < demo.memory_needed(most + 1, 100)
    # Too long for even one agent: the longest run one agent can make.
    code, _, err = cli(["demo", "--agents", "5", "--pulls", "10000000000"])
    assert code == 2 and "not one agent of 10000000000 pulls fits; at most --pulls" in error_line(err)


def test_a_long_demo_shows_its_progress_and_a_large_one_its_memory(monkeypatch, capsys):
    monkeypatch.setattr(demo, "PROGRESS_WORK", 1000)  # this small run counts as long
    assert main(["demo", "--agents", "20", "--pulls", "300"]) == 0
    captured = capsys.readouterr()
    assert "demo, without ASRN" in captured.err and "demo, with ASRN" in captured.err and "pull" in captured.err
    assert "of memory" not in captured.out  # a run under 1 GiB does not mention it
    monkeypatch.setattr(demo, "PROGRESS_WORK", 10**12)
    assert main(["demo", "--agents", "20", "--pulls", "300"]) == 0
    assert "demo," not in capsys.readouterr().err
    monkeypatch.setattr(_validate, "available_memory", lambda: 64 * GIB)
    assert demo.check_demo_memory(10**6, 10**3) == demo.memory_needed(10**6, 10**3) > GIB


# --------------------------------------------------------------------------------------------
# asrn study: --agents kept under --smoke
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "agents"),
    [
        (["study", "rebooted", "--smoke", "--agents", "1000"], 1000),
        (["study", "rebooted", "--smoke"], 50),
        (["study", "rebooted"], 1000),
        (["study", "many-boring", "--smoke", "--agents", "1000"], 1000),
        (["study", "all", "--agents", "7"], 7),
    ],
)
def test_a_study_keeps_the_agents_given(argv, agents):
    from asrn.experiments.studies.cli import _options

    assert _options(build_parser().parse_args([*argv, "--out", "unused"]))[0] == agents


# --------------------------------------------------------------------------------------------
# asrn.scheme: a call that raises part-way changes nothing
# --------------------------------------------------------------------------------------------


def _state(scheme: ASRN) -> str:
    return json.dumps(scheme.state_dict(), sort_keys=True)


def test_an_asrn_call_whose_fit_overflows_leaves_the_scheme_as_it_was():
    """A batch that straddles the calibration's end with rewards whose variance overflows: the
    fit refuses them, and the pairs recorded before it, the count and the generator are back."""
    cfg = ASRNConfig(calibration=6, n_bins=2, wait=2)
    scheme = ASRN(cfg, rng=np.random.default_rng(0))
    scheme(np.ones(3), np.zeros(3))  # the wait and one calibration reward
    before = _state(scheme)
    with pytest.raises(ValueError, match="too large to fit"):
        scheme(np.ones(10), np.tile([1e300, -1e300], 5))
    assert _state(scheme) == before
    # and it goes on exactly as one that never saw the refused call
    twin = ASRN(cfg, rng=np.random.default_rng(0))
    twin(np.ones(3), np.zeros(3))
    v, r = np.random.default_rng(1).exponential(size=20), np.random.default_rng(2).normal(size=20)
    np.testing.assert_array_equal(scheme(v, r), twin(v, r))


def test_an_asrn_call_whose_noised_rewards_overflow_leaves_the_scheme_as_it_was():
    cfg = ASRNConfig(calibration=4, n_bins=1, uniform_sigma=1e307)
    scheme = ASRN(cfg, rng=np.random.default_rng(0))
    scheme(np.ones(3), np.zeros(3))
    before = _state(scheme)
    with pytest.raises(ValueError, match="overflow the float range"):
        # calibration's end, the fit, then noise beyond the range
        scheme(np.ones(12), np.r_[0.0, 0.0, np.full(10, 1.79e308)])
    assert _state(scheme) == before
    scheme(np.ones(3), np.zeros(3))  # it fits now
    before = _state(scheme)
    with pytest.raises(ValueError, match="noised rewards"):
        scheme.apply_frozen(np.ones(40), np.full(40, 1.79e308))
    assert _state(scheme) == before


def test_an_asrn_batch_step_that_raises_leaves_the_batch_as_it_was():
    for refit in ("frozen", "window"):
        batch = ASRNBatch(
            6, ASRNConfig(calibration=4, n_bins=1, refit=refit, uniform_sigma=1e307), np.random.default_rng(0)
        )
        for _ in range(5):
            batch(np.ones(6), np.arange(6.0))
        before = (batch.seen, batch._count, batch._since_fit, batch._v.copy(), batch.rng.bit_generator.state)
        with pytest.raises(ValueError, match="overflow the float range"):
            batch(np.ones(6), np.full(6, 1.79e308))
        after = (batch.seen, batch._count, batch._since_fit, batch._v.copy(), batch.rng.bit_generator.state)
        assert after[:3] == before[:3] and np.array_equal(after[3], before[3]) and after[4] == before[4]


# --------------------------------------------------------------------------------------------
# asrn report: values near the float range's end
# --------------------------------------------------------------------------------------------


def test_a_report_of_values_near_the_float_range_end(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'experiment = "probe"\nseeds = { start = 0, count = 4 }\n[params]\nscale = 1e306\n'
        "[grid]\nloc = [1e308, -1.7e308]\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the probe's own mean of ten such draws overflows
        assert cli(["sweep", str(spec), "--out", str(tmp_path / "s"), "--no-progress"])[0] == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the report itself: not one numpy warning
        warnings.simplefilter("error", UserWarning)  # nor one of matplotlib's
        code, _, _ = cli(["report", str(tmp_path / "s")])
    assert code == 0
    text = (tmp_path / "s" / "report" / "report.md").read_text()
    section = text.split("## first")[1].split("## ")[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| 1e+308") or ln.startswith("| -1.7e+308")]
    assert len(rows) == 2
    for row in rows:
        cells = row.split("|")[3:6]  # mean, median, IQM
        assert all("n/a" not in c and len(c) < 50 and "e+30" in c for c in cells), row


# --------------------------------------------------------------------------------------------
# cli.main: bad input is exit 2, a crash inside a run is a traceback and exit 1
# --------------------------------------------------------------------------------------------


def test_a_value_error_inside_a_run_is_a_crash_not_bad_input(monkeypatch, capsys):
    from asrn.scheme import bin_index

    def broken(*args, **kwargs):  # numpy refuses an operation inside asrn's own code
        return bin_index(np.zeros(3), np.zeros((2, 4)))

    monkeypatch.setattr(demo, "run_demo", broken)
    with pytest.raises(ValueError, match="broadcast"):
        main(["demo", "--smoke"])
    capsys.readouterr()

    def library(*args, **kwargs):  # a library raises
        return json.loads("{")

    monkeypatch.setattr(demo, "run_demo", library)
    with pytest.raises(ValueError):
        main(["demo", "--smoke"])
    capsys.readouterr()
    # asrn's own refusals stay one line and exit 2, raised before the run or inside it.
    assert main(["demo", "--agents", "0"]) == 2
    assert "agents must be an integer >= 1" in capsys.readouterr().err

    def refuses(*args, **kwargs):
        return ASRN(ASRNConfig(calibration=1, n_bins=1))(np.ones(1), np.full(1, np.nan))

    monkeypatch.setattr(demo, "run_demo", refuses)
    assert main(["demo", "--smoke"]) == 2
    assert "r (rewards) must be finite" in capsys.readouterr().err


def test_xla_running_out_of_memory_is_one_line_not_a_traceback(monkeypatch, capsys):
    """A JAX program larger than memory (asrn suite with a --chunk too large once ended in jax's
    traceback): one line naming what XLA could not allocate, exit status 1, as numpy's MemoryError."""
    jnp = pytest.importorskip("jax.numpy")

    def allocates(*args, **kwargs):
        return jnp.zeros((10**13,), jnp.float32).block_until_ready()  # 40 TB

    monkeypatch.setattr(demo, "run_demo", allocates)
    assert main(["demo", "--smoke"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("asrn demo: error: out of memory: XLA: ") and "40000000000000 bytes" in err

    from jax.errors import JaxRuntimeError

    def fails(*args, **kwargs):  # any other error of jax's runtime is still a crash
        raise JaxRuntimeError("INTERNAL: a kernel failed")

    monkeypatch.setattr(demo, "run_demo", fails)
    with pytest.raises(JaxRuntimeError):
        main(["demo", "--smoke"])


def test_only_xlas_allocation_failure_counts_as_out_of_memory():
    from asrn.cli import is_out_of_memory

    class JaxRuntimeError(RuntimeError):
        pass

    assert is_out_of_memory(JaxRuntimeError("INTERNAL: Error dispatching: Out of memory allocating 31621000000 bytes."))
    assert not is_out_of_memory(JaxRuntimeError("INTERNAL: something else"))
    assert not is_out_of_memory(RuntimeError("RESOURCE_EXHAUSTED"))  # not XLA's
