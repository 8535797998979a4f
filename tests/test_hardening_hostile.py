"""Hostile content: files and fields written to mislead asrn, refused or rendered harmless.

A state file holding what no run could reach, spec names and labels carrying Markdown, HTML,
spreadsheet formulas or terminal escape sequences.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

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
