"""Checks of the scheme's inputs and saved states: the wrong type of config named as such, a saved
state whose generator words or noise contradict themselves refused with a ValueError naming the
field, and range messages that read sensibly when a bound is infinite."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from asrn._validate import check_real
from asrn.scheme import ASRN, ASRNBatch, ASRNConfig, UniformNoise


def _calibrated(config: ASRNConfig | None = None) -> ASRN:
    config = config or ASRNConfig(calibration=20, n_bins=2)
    scheme = ASRN(config, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(config.calibration + 5):
        scheme(v=float(rng.random()), r=float(rng.normal(0.0, 3.0)))
    assert scheme.calibrated
    return scheme


# -- the config's type ---------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [{"calibration": 20}, "frozen", 5])
def test_a_config_that_is_not_an_asrn_config_is_a_type_error(bad):
    with pytest.raises(TypeError, match=rf"config must be an ASRNConfig, got {type(bad).__name__}"):
        ASRN(bad)
    with pytest.raises(TypeError, match=rf"config must be an ASRNConfig, got {type(bad).__name__}"):
        ASRNBatch(3, bad, np.random.default_rng(0))


def test_the_default_config_still_applies():
    assert ASRN().config == ASRNConfig()


# -- saved states: the generator's words --------------------------------------------------------


@pytest.mark.parametrize(
    "where, value, match",
    [
        (("state", "state"), -1, r"rng\.state\.state: must be an integer >= 0, got -1"),
        (("state", "inc"), -5, r"rng\.state\.inc: must be an integer >= 0, got -5"),
        (("uinteger",), -5, r"rng\.uinteger: must be an integer >= 0, got -5"),
        (("state", "state"), 1.5, r"rng\.state\.state: must be an integer >= 0, got 1\.5"),
        (("state", "state"), True, r"rng\.state\.state: must be an integer >= 0, got True"),
        (("state", "state"), 2**130, r"rng: the state does not fit PCG64"),
        (("has_uint32",), 7, r"rng: the state does not fit PCG64|rng\.has_uint32"),
    ],
)
def test_a_saved_generator_state_out_of_range_is_a_value_error(tmp_path, where, value, match):
    state = _calibrated().state_dict()
    node = state["rng"]
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    with pytest.raises(ValueError, match=match):
        ASRN.from_state_dict(copy.deepcopy(state))
    path = tmp_path / "s.json"


    path.write_text(json.dumps(state))
    with pytest.raises(ValueError, match=match):
        ASRN.load(path)


def test_a_well_formed_state_still_round_trips(tmp_path):
    scheme = _calibrated()
    scheme.save(tmp_path / "s.json")
    back = ASRN.load(tmp_path / "s.json")
    assert back.state_dict() == scheme.state_dict()
    assert back(0.5, 1.0) == scheme(0.5, 1.0)


# -- saved states: N must follow from S -----------------------------------------------------------


def test_a_saved_noise_that_contradicts_its_stds_is_refused():
    state = _calibrated().state_dict()
    state["fit"]["N"] = [x + 1.0 for x in state["fit"]["N"]]
    with pytest.raises(ValueError, match=r"fit\.N: .*sqrt\(S_max\^2 - S_b\^2\)"):
        ASRN.from_state_dict(state)


def test_a_saved_noise_equal_to_its_stds_up_to_rounding_is_accepted():
    state = _calibrated().state_dict()
    S = np.array(state["fit"]["S"])
    N = np.sqrt(np.maximum(S.max() ** 2 - S**2, 0.0))
    state["fit"]["N"] = (N * (1 + 1e-13)).tolist()
    assert ASRN.from_state_dict(state).calibrated


def test_a_uniform_sigma_state_must_carry_the_uniform_sigma():
    config = ASRNConfig(calibration=20, n_bins=2, uniform_sigma=0.7)
    state = _calibrated(config).state_dict()
    assert ASRN.from_state_dict(copy.deepcopy(state)).N.tolist() == [0.7, 0.7]
    state["fit"]["N"] = [0.7, 0.9]
    with pytest.raises(ValueError, match=r"fit\.N: .*uniform_sigma = 0\.7"):
        ASRN.from_state_dict(state)


# -- range messages ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, value, message",
    [
        ({"low": 0.0}, math.inf, "x must be a finite real number >= 0, got inf"),
        ({"low": 0.0, "low_open": True}, -1.0, "x must be a finite real number > 0, got -1.0"),
        ({"high": 1.0}, math.nan, "x must be a finite real number <= 1, got nan"),
        ({"high": 1.0, "high_open": True}, 2.0, "x must be a finite real number < 1, got 2.0"),
        ({}, math.inf, "x must be a finite real number, got inf"),
        ({"low": 0.0, "high": 1.0, "high_open": True}, 1.0, r"x must be a real number in [0, 1), got 1.0"),
        ({"low": 0.0}, "a", "x must be a finite real number >= 0, got 'a'"),
    ],
)
def test_range_messages_read_sensibly(kwargs, value, message):
    with pytest.raises(ValueError) as err:
        check_real("x", value, **kwargs)
    assert str(err.value) == message
    assert "inf]" not in str(err.value) and "inf)" not in str(err.value)


def test_uniform_noise_message_has_no_infinite_bound():
    with pytest.raises(ValueError, match=r"^sigma must be a finite real number >= 0, got inf$"):
        UniformNoise(math.inf)


def test_uniform_noise_that_overflows_is_refused_not_returned():
    noise = UniformNoise(1e308, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="overflow the float range"):
        noise(None, np.zeros(1000))
