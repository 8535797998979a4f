"""Clean errors: a wrong call or a bad input is refused at once, by a message naming the field.

At the command line: one line, exit status 2 for bad input and 1 for a run that failed, never a
traceback.
"""

from __future__ import annotations

import numpy as np
import pytest

from asrn.scheme import ASRN, ASRNBatch, ASRNConfig, ASRNFit, bin_index, fit, noised_rewards

# --------------------------------------------------------------------------------------------
# The scheme's API: each wrong call a ValueError at the call that is wrong
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"calibration": 1e3}, "calibration must be an integer"),
        ({"n_bins": 10.0}, "n_bins must be an integer"),
        ({"wait": 2.0}, "wait must be an integer"),
        ({"window": 100}, "window applies to refit='window' only"),
        ({"refit_interval": 5}, "refit_interval applies to refit='window' only"),
        ({"refit": "window", "window": 100.0}, "window must be an integer"),
    ],
)
def test_config_refuses_floats_for_ints_and_settings_that_would_be_ignored(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ASRNConfig(**kwargs)


def _fit():
    return fit([0.0, 0.1, 0.2, 0.3], [0.0, 1.0, 0.0, 5.0], n_bins=2)


def test_noised_rewards_refuses_negative_v_and_a_missing_generator():
    f = _fit()
    with pytest.raises(ValueError, match=r"v \(update magnitudes\) must be >= 0"):
        noised_rewards([1.0], [-0.5], f, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        noised_rewards([1.0], [0.5], f, None)


@pytest.mark.parametrize("v", [np.nan, np.inf, [0.1, np.nan]])
def test_bin_index_refuses_nan_and_infinity(v):
    with pytest.raises(ValueError, match="must be finite"):
        bin_index(v, [0.0, 1.0])


def _calibrated_batch(n: int = 3) -> ASRNBatch:
    batch = ASRNBatch(n, ASRNConfig(calibration=4, n_bins=2), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    while not batch.calibrated:
        batch(np.abs(rng.standard_normal(n)), rng.standard_normal(n))
    return batch


@pytest.mark.parametrize(
    ("v", "r", "match"),
    [
        ([np.nan, 0.1, 0.1], [0.0, 0.0, 0.0], "v .* must be finite"),
        ([-1.0, 0.1, 0.1], [0.0, 0.0, 0.0], ">= 0"),
        ([0.1, 0.1, 0.1], [np.nan, 0.0, 0.0], "r .* must be finite"),
        ([0.1, 0.1], [0.0, 0.0], "must have shape"),
    ],
)
def test_batch_refuses_bad_steps_after_calibration(v, r, match):
    batch = _calibrated_batch()
    with pytest.raises(ValueError, match=match):
        batch(np.array(v), np.array(r))
    with pytest.raises(ValueError, match="rng must be"):
        ASRNBatch(3, ASRNConfig(calibration=4, n_bins=2), None)


def test_rewards_near_the_float_limit_raise_instead_of_noising_to_nan():
    # The fit: the variance of rewards near 1e308 overflows, which gave NaN noise levels.
    with pytest.raises(ValueError, match="too large to fit"):
        fit(np.linspace(0.0, 1.0, 10), [0.0, 1e308] * 5, n_bins=2)
    scheme = ASRN(ASRNConfig(calibration=10, n_bins=2), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="too large to fit"):
        scheme(np.linspace(0.0, 1.0, 11), np.array([0.0, 1e308] * 5 + [0.0]))
    # The noise: a fit of huge noise levels (restored from a file, say) on huge rewards.
    huge = ASRNFit(edges=np.array([0.0, 0.5]), S=np.zeros(2), N=np.full(2, 1e308))
    with pytest.raises(ValueError, match="overflow the float range"):
        noised_rewards(np.full(50, 1.7e308), np.zeros(50), huge, np.random.default_rng(0))


# --------------------------------------------------------------------------------------------
# The command line: bad input is exit 2 and one line, a failed run exit 1
# --------------------------------------------------------------------------------------------


def _spec_file(tmp_path, content: bytes, name: str = "spec.toml"):
    path = tmp_path / name
    path.write_bytes(content)
    return path


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (bytes(range(256)), "is not UTF-8 text (byte 128); is it a binary file?"),
        ('experiment = "probe"\nname = "caf\u00e9"\nseeds = [0]\n'.encode("latin-1"), "is not UTF-8 text"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is not UTF-8 text (byte 0)"),
        (b'experiment = "probe"\x00\nseeds = [0]', "is not valid TOML"),
        (b"experiment = [[[", "is not valid TOML"),
        (b"", "experiment: missing"),
        (b'experiment = "probe"\nseeds = [0]\ngrid = 3', "grid: must be a table"),
        (b'experiment = "probe"\nseeds = [0]\n[params]\nlabel = 3', "params.label: must be of type str"),
        (b'experiment = "probe"\nseeds = [0]\n[params]\nloc = nan', "params.loc: must be finite"),
        (b'experiment = "probe"\nseeds = [0]\n[grid]\nloc = { start = 0, stop = inf, num = 3 }', "must be finite"),
        (b'experiment = "probe"\nseeds = [0]\nname = 1979-05-27T07:32:00Z', "name: must be a string"),
        (b'experiment = "probe"\nseeds = [1979-05-27]', "seeds: every seed must be a non-negative integer"),
        (b'experiment = "probe"\nseeds = [0]\n[params]\nloc = 07:32:00', "params.loc: must be of type float"),
        (b'experiment = "probe"\nseeds = [0]\n[grid]\nlabel = [[1], [2]]', "grid.label: must be of type str"),
        (b'experiment = "probe"\nseeds = [0]\n[grid]\nloc = [{ a = 1 }]', "grid.loc: must be of type float"),
    ],
)
def test_bad_spec_files_are_named_in_one_line(tmp_path, content, match):
    from hardening_support import cli, error_line

    path = _spec_file(tmp_path, content)
    code, _, err = cli(["sweep", str(path), "--out", str(tmp_path / "out"), "--dry-run"])
    assert code == 2 and match in error_line(err), err
    if b'experiment = "probe"\nseeds' not in content:
        assert "spec.toml" in error_line(err) or "experiment" in error_line(err)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["sweep"], "give a spec and --out DIR"),
        (["sweep", "{spec}", "--out", "{tmp}/o", "--workers", "0"], "workers must be an integer >= 1"),
        (["sweep", "{spec}", "--out", "{tmp}/o", "--address", "auto"], "--address is for --backend ray"),
        (["sweep", "{tmp}", "--out", "{tmp}/o"], "is not a regular file"),
        (["sweep", "{tmp}/missing.toml", "--out", "{tmp}/o"], "cannot read spec"),
        (["sweep", "{spec}", "--out", "{tmp}/o", "--workers", "many"], "invalid int value"),
        (["report", "{tmp}/nowhere"], "is not a sweep directory"),
        (["report", "{spec}"], "is not a sweep directory"),
        (["nonsense"], "invalid choice"),
    ],
)
def test_bad_command_lines_are_exit_2_in_one_line(tmp_path, argv, match):
    from hardening_support import cli, error_line

    spec = _spec_file(tmp_path, b'experiment = "probe"\nseeds = [0]\n')
    argv = [a.format(spec=spec, tmp=tmp_path) for a in argv]
    code, _, err = cli(argv)
    assert code == 2 and match in error_line(err), err


def test_a_failed_unit_is_exit_1_with_the_others_done(tmp_path, monkeypatch):
    from hardening_support import cli, run_in_process

    run_in_process(monkeypatch)
    spec = _spec_file(tmp_path, b'experiment = "probe"\nseeds = [0, 1, 2]\n[params]\nfail_seed = 1\n')
    code, stdout, err = cli(["sweep", str(spec), "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 1 and "3 units: 0 already finished, 3 run" in stdout and "1 failed" in stdout
    assert "unit c0-s1 failed: RuntimeError: probe asked to fail on seed 1" in err


def test_os_errors_map_to_one_line_and_the_right_status():
    import errno

    from asrn._io import os_error_message

    assert os_error_message(OSError(errno.ENOSPC, "No space left on device", "/x/y")) == (
        "no space left on the device ('/x/y')",
        1,
    )
    for code in (errno.EACCES, errno.EROFS, errno.EPERM):
        assert os_error_message(OSError(code, "denied", "/ro"))[1] == 2
    assert os_error_message(OSError(errno.EIO, "Input/output error"))[1] == 1


NO_DEEP = """
import sys
for name in ("torch", "stable_baselines3", "highway_env", "sb3_contrib"):
    sys.modules[name] = None  # as if the deep extra were not installed
from asrn.cli import main
codes = [main(argv) for argv in ({argvs})]
print("codes", codes)
"""


def test_deep_commands_without_the_deep_extra_say_what_to_install(tmp_path):
    import subprocess
    import sys

    argvs = [
        ["drive", "--smoke", "--out", str(tmp_path / "d")],
        ["consultant", "--smoke", "--out", str(tmp_path / "c")],
        ["reproduce", "consultant", "--out", str(tmp_path / "r")],
    ]
    script = NO_DEEP.format(argvs=", ".join(map(repr, argvs)))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert "codes [2, 2, 2]" in done.stdout, done.stderr
    lines = [ln for ln in done.stderr.split("\n") if ln.strip()]
    assert len(lines) == 3 and all("pip install 'asrn[deep]'" in ln for ln in lines), done.stderr
    assert "Traceback" not in done.stderr
    assert not any((tmp_path / d).exists() for d in "dcr")  # refused before writing anything


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_a_spec_or_state_that_is_not_a_regular_file_is_refused_instead_of_read(tmp_path, kind):
    import os

    from hardening_support import cli, error_line

    path = tmp_path / "spec.toml"
    if kind == "fifo":
        os.mkfifo(path)  # reading it would block for ever
    elif kind == "device":
        path = "/dev/zero"  # reading it would never end
    else:
        path.mkdir()
    code, _, err = cli(["sweep", str(path), "--out", str(tmp_path / "out"), "--dry-run"])
    assert code == 2 and ("is not a regular file" in error_line(err) or "cannot read spec" in error_line(err))
    with pytest.raises(ValueError, match="not a regular file|cannot read"):
        ASRN.load(path)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"not a png", "Fig5.png is not a heat map like the paper's fig 5"),
        (b"\x89PNG\r\n\x1a\n" + b"\x00" * 64, "Fig5.png is not a heat map like the paper's fig 5"),
        (None, "holds no Fig5.png"),
    ],
)
def test_a_bad_published_figure_is_refused_before_the_run(tmp_path, content, match):
    from hardening_support import cli, error_line

    pub = tmp_path / "pub"
    pub.mkdir()
    if content is not None:
        (pub / "Fig5.png").write_bytes(content)
    code, _, err = cli(["reproduce", "fig5", "--published", str(pub), "--out", str(tmp_path / "out")])
    assert code == 2 and match in error_line(err)
    assert not (tmp_path / "out").exists()  # refused before anything ran or was written


def test_a_plain_image_that_is_not_a_heat_map_is_refused(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hardening_support import cli, error_line

    pub = tmp_path / "pub"
    pub.mkdir()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0], color="red")
    fig.savefig(pub / "Fig5.png")
    plt.close(fig)
    code, _, err = cli(["reproduce", "fig5", "--published", str(pub), "--out", str(tmp_path / "out")])
    assert code == 2 and "no viridis heat map found" in error_line(err)


@pytest.mark.parametrize("argv", [["reproduce", "fig2", "--out", ""], ["reproduce", "consultant", "--out", " "]])
def test_reproduce_refuses_an_empty_out(tmp_path, monkeypatch, argv):
    from hardening_support import cli, error_line

    monkeypatch.chdir(tmp_path)
    code, _, err = cli(argv)
    assert code == 2 and "--out: empty path" in error_line(err)
    assert list(tmp_path.iterdir()) == []  # neither the current folder nor a default one was written
