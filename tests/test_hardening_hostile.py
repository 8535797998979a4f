"""Hostile content: files and fields written to mislead asrn, refused or rendered harmless.

A state file holding what no run could reach, spec names and labels carrying Markdown, HTML,
spreadsheet formulas or terminal escape sequences.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asrn.scheme import ASRN, ASRNConfig, ASRNFit

# --------------------------------------------------------------------------------------------
# The scheme: a state file can only hold what a run of the scheme could reach
# --------------------------------------------------------------------------------------------


def _fitted_state(refit: str = "frozen") -> dict:
    cfg = ASRNConfig(calibration=20, n_bins=4) if refit == "frozen" else ASRNConfig(20, 4, refit="window", window=20)
    scheme = ASRN(cfg, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    scheme(np.abs(rng.standard_normal(30)), rng.standard_normal(30))
    return json.loads(json.dumps(scheme.state_dict()))


def _calibrating_state() -> dict:
    scheme = ASRN(ASRNConfig(calibration=20, n_bins=4, wait=2), rng=np.random.default_rng(0))
    scheme(np.full(10, 0.5), np.ones(10))
    return json.loads(json.dumps(scheme.state_dict()))


def _set(path: str, value):
    def edit(state):
        *keys, last = path.split(".")
        target = state
        for k in keys:
            target = target[k]
        target[last] = value

    return edit


def _buffers(n: int, v: float = 0.5, r: float = 1.0):
    def edit(state):
        state["buffer_v"], state["buffer_r"] = [v] * n, [r] * n

    return edit


HOSTILE_STATES = [
    (_fitted_state, _set("fit.edges", [0.0, float("nan"), 1.0, 2.0]), "fit.edges must be finite"),
    (_fitted_state, _set("fit.S", [0.0, float("inf"), 1.0, 2.0]), "fit.S must be finite"),
    (_fitted_state, _set("fit.N", [-1.0, 0.0, 1.0, 2.0]), "fit.N: standard deviations must be >= 0"),
    (_fitted_state, _set("fit.S", [-1.0, 0.0, 1.0, 2.0]), "fit.S: standard deviations must be >= 0"),
    (_fitted_state, _set("fit.edges", [3.0, 2.0, 1.0, 0.0]), "fit.edges: must be ascending"),
    (_fitted_state, _set("fit", {"edges": [0.0, 1.0], "S": [1.0, 1.0], "N": [0.0, 0.0]}), "fit: has 2 bins"),
    (_fitted_state, _set("fit", {"edges": [[0.0, 1.0]] * 2, "S": [[1.0, 1.0]] * 2, "N": [[0.0, 0.0]] * 2}), "1 axis"),
    (_fitted_state, _set("fit", {"edges": [0.0], "S": [1.0]}), "fit.N: missing"),
    (_fitted_state, _set("fit", [1, 2, 3]), "fit must be a mapping"),
    (_fitted_state, _set("fit.edges", "abc"), "fit.edges"),
    (_fitted_state, _buffers(5), "buffer_v: overfull"),
    (_fitted_state, _set("seen", 5), "seen: 5 rewards is not past calibration"),
    (_fitted_state, _set("noised", 10**6), "noised"),
    (_calibrating_state, _buffers(8, v=float("nan")), "buffer_v must be finite"),
    (_calibrating_state, _buffers(8, r=float("inf")), "buffer_r must be finite"),
    (_calibrating_state, _buffers(8, v=-1.0), "buffer_v: update magnitudes must be >= 0"),
    (_calibrating_state, _buffers(30), "buffer_v: holds 30 pairs"),
    (_calibrating_state, _set("seen", 500), "seen: 500 rewards is past calibration"),
    (_calibrating_state, _set("seen", -3), "seen must be an integer"),
    (_calibrating_state, _set("config.calibration", 20.5), "calibration must be an integer"),
    (lambda: _fitted_state("window"), _set("since_fit", 10**6), "since_fit"),
    (lambda: _fitted_state("window"), _buffers(100), "buffer_v: overfull"),
]


@pytest.mark.parametrize(("make", "edit", "match"), HOSTILE_STATES)
def test_asrn_load_refuses_a_state_no_run_could_reach(tmp_path, make, edit, match):
    state = make()
    ASRN.from_state_dict(json.loads(json.dumps(state)))  # the untouched state loads
    edit(state)
    path = tmp_path / "asrn.json"
    path.write_text(json.dumps(state))
    with pytest.raises(ValueError, match=re.escape(match)):
        ASRN.load(path)


def test_fit_from_dict_refuses_bad_fits_and_keeps_good_ones():
    good = {"edges": [0.0, 0.5, 0.5, 2.0], "S": [0.0, 1.0, 2.0, 2.0], "N": [2.0, 1.7, 0.0, 0.0]}
    assert ASRNFit.from_dict(good).n_bins == 4
    batched = {k: [v, v] for k, v in good.items()}
    assert ASRNFit.from_dict(batched, ndim=None).edges.shape == (2, 4)
    with pytest.raises(ValueError, match="1 axis"):
        ASRNFit.from_dict(batched)
    with pytest.raises(ValueError, match="same non-empty shape"):
        ASRNFit.from_dict({"edges": [], "S": [], "N": []})


# --------------------------------------------------------------------------------------------
# Spec text in reports, tables and terminals
# --------------------------------------------------------------------------------------------

LABELS = [
    '=HYPERLINK("http://example.invalid","x")',
    "+1+1",
    "@SUM(A1:A9)",
    "-2+3",
    "'=already quoted",
    "<img src=x onerror=alert(1)>",
    "$\\\\frac{a}{b}$ `tick` | pipe",
    "plain",
]
HOSTILE_SPEC = """
experiment = "probe"
name = "<script>alert(1)</script> [link](javascript:alert(1)) \\u001b]0;pwned\\u0007 \\u001b[31mred"
description = "*bold* <b>html</b> \\u001b[2J cleared"
seeds = [0, 1]
[params]
draws = 3
loc = -5.0
[grid]
label = [{labels}]
""".format(labels=", ".join(json.dumps(label) for label in LABELS))


@pytest.fixture
def hostile_sweep(tmp_path, monkeypatch):
    from hardening_support import cli, run_in_process

    run_in_process(monkeypatch)
    spec = tmp_path / "hostile.toml"
    spec.write_text(HOSTILE_SPEC)
    out = tmp_path / "out"
    code, stdout, err = cli(["sweep", str(spec), "--out", str(out)])  # with the progress bar
    assert code == 0, err
    code, stdout2, err2 = cli(["report", str(out)])
    assert code == 0, err2
    return out, stdout + err + stdout2 + err2


def test_terminal_output_carries_no_escape_sequences(hostile_sweep):
    _, echoed = hostile_sweep
    assert "\x1b" not in echoed and "\x07" not in echoed
    assert "sweep <script>alert(1)</script>" in echoed  # the name is shown, harmless


def test_csv_cells_cannot_run_as_formulas_and_read_back_exactly(hostile_sweep):
    import csv

    from asrn.sweep import read_results

    out, _ = hostile_sweep
    for name in ("results.csv", "report/summary.csv"):
        with open(out / name, newline="") as fh:
            for row in csv.DictReader(fh):
                for column, cell in row.items():
                    if cell[:1] in ("=", "+", "@", "-"):
                        float(cell)  # only numbers may start so
                        assert column not in ("label", "unit", "error", "metric", "method")
    rows, types = read_results(out)
    assert sorted({r["label"] for r in rows}) == sorted(LABELS)
    assert types["mean"] == "float" and all(isinstance(r["mean"], float) for r in rows)
    raw = (out / "results.csv").read_text()
    assert "'=HYPERLINK" in raw and "''=already quoted" in raw and ",-5." in raw or ",-4." in raw


def _outside_code(markdown: str) -> str:
    return re.sub(r"`[^`\n]*`", "", markdown)


def test_report_shows_spec_text_literally(hostile_sweep):
    out, _ = hostile_sweep
    md = (out / "report" / "report.md").read_text()
    bare = _outside_code(md)
    for raw in ("<script", "<img", "<b>", "javascript:", "*bold*", "\x1b"):
        assert raw not in bare, raw
    assert "`<script>alert(1)</script> [link](javascript:alert(1))" in md
    html = (out / "report" / "report.html").read_text()
    assert "<script>" not in html and "<img src=x" not in html and "<b>html" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert (out / "report" / "mean.png").stat().st_size > 0  # labels with $...$ drew as text


def test_clean_terminal_removes_escapes_and_controls():
    from asrn._io import clean_terminal

    assert clean_terminal("a\x1b[31mb\x1b[0m") == "ab"
    assert clean_terminal("t\x1b]0;title\x07x\x1b]8;;http://e\x1b\\link\x1b]8;;\x1b\\") == "txlink"
    assert clean_terminal("c1\x9b31m controls\x00\x08\x7f") == "c131m controls"
    assert clean_terminal("bidi \u202eevil\u202c") == "bidi evil"
    assert clean_terminal("two\nlines\ttab") == "two lines\ttab"
    assert clean_terminal("two\nlines", keep_newlines=True) == "two\nlines"


@given(st.text())
@settings(max_examples=300, deadline=None)
def test_csv_text_is_reversible_and_never_a_formula(text):
    from asrn._io import csv_text, csv_untext

    safe = csv_text(text)
    assert csv_untext(safe) == text
    if safe[:1] in ("=", "+", "-", "@", "\t", "\r", "\n", "|", "%"):
        float(safe)


def test_file_names_in_errors_are_cleaned(tmp_path):
    from hardening_support import cli

    name = tmp_path / "evil\x1b]0;pwned\x07.toml"
    code, _, err = cli(["sweep", str(name), "--out", str(tmp_path / "o")])
    assert code == 2 and "\x1b" not in err and "\x07" not in err and "cannot read spec" in err


# --------------------------------------------------------------------------------------------
# The driving experiment's checkpoints: nothing unpickled, nothing outside the run
# --------------------------------------------------------------------------------------------


@pytest.mark.deep
def test_a_replay_file_carrying_a_pickle_is_refused(tmp_path):
    pytest.importorskip("stable_baselines3")
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    from asrn.experiments.drive import load_replay_npz, save_replay_npz

    obs, act = spaces.Box(-1, 1, (3,)), spaces.Discrete(2)
    buf = ReplayBuffer(8, obs, act)
    save_replay_npz(buf, tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["observations"] = np.array([{"payload": "code"}] * 8, dtype=object)  # loading would unpickle
    np.savez(tmp_path / "evil.npz", **arrays)
    with pytest.raises(ValueError, match="allow_pickle"):
        load_replay_npz(ReplayBuffer(8, obs, act), tmp_path / "evil.npz")
    arrays["pos"] = np.array(99)
    arrays["observations"] = buf.observations
    np.savez(tmp_path / "past.npz", **arrays)
    with pytest.raises(ValueError, match="pos"):
        load_replay_npz(ReplayBuffer(8, obs, act), tmp_path / "past.npz")


@pytest.mark.deep
@pytest.mark.parametrize(
    "name", ["/etc/passwd", "../model-000000001.zip", "model-000000001.zip/../../x", "replay-000000001.npz", 7, None]
)
def test_checkpoint_names_from_state_must_be_plain_names_inside_the_run(tmp_path, name):
    pytest.importorskip("stable_baselines3")
    from asrn.experiments.drive.checkpoint import checkpoint_file as _checkpoint_file

    with pytest.raises(ValueError, match="unexpected model file"):
        _checkpoint_file(tmp_path, name, "model")


@pytest.mark.deep
def test_a_linked_checkpoint_file_is_refused(tmp_path):
    pytest.importorskip("stable_baselines3")
    from asrn.experiments.drive.checkpoint import checkpoint_file as _checkpoint_file

    (tmp_path / "elsewhere.zip").write_bytes(b"PK")
    (tmp_path / "model-000000001.zip").symlink_to(tmp_path / "elsewhere.zip")
    with pytest.raises(ValueError, match="missing or not a plain file"):
        _checkpoint_file(tmp_path, "model-000000001.zip", "model")
    (tmp_path / "model-000000002.zip").write_bytes(b"PK")
    assert _checkpoint_file(tmp_path, "model-000000002.zip", "model").name == "model-000000002.zip"


def test_a_folder_name_with_escapes_is_echoed_clean(tmp_path, monkeypatch):
    from hardening_support import cli, run_in_process

    run_in_process(monkeypatch)
    spec = tmp_path / "s.toml"
    spec.write_text('experiment = "probe"\nseeds = [0]\n')
    out = tmp_path / "out\x1b]0;pwned\x07\x1b[31m"
    for argv in (["sweep", str(spec), "--out", str(out), "--no-progress"], ["report", str(out)]):
        code, stdout, err = cli(argv)
        assert code == 0, err
        assert "\x1b" not in stdout + err and "\x07" not in stdout + err
