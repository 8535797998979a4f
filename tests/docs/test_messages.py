"""Messages a user can trust: a warning when ASRN's fit adds no noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from asrn import ASRN, ASRNBatch, ASRNConfig
from asrn.scheme import NoNoiseWarning


def _feed(scheme, rewards, n=25):
    for i in range(n):
        scheme(0.1 * i, rewards(i))


def test_no_noise_warns_once_at_the_fit_pointing_at_the_caller():
    scheme = ASRN(ASRNConfig(calibration=20, n_bins=2), rng=0)
    with pytest.warns(NoNoiseWarning, match=r"ASRN adds no noise.*S_max = 0") as record:
        _feed(scheme, lambda i: 1.0)  # a constant reward: every S_b = 0
    assert len(record) == 1 and record[0].filename == __file__
    assert np.all(scheme.N == 0)


def test_noise_added_or_uniform_control_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoNoiseWarning)
        _feed(ASRN(ASRNConfig(calibration=20, n_bins=2), rng=0), lambda i: float(i % 3) * (i > 9))
        _feed(ASRN(ASRNConfig(calibration=20, n_bins=2, uniform_sigma=0.5), rng=0), lambda i: 1.0)


def test_batch_warns_only_when_no_agent_gets_noise():
    config = ASRNConfig(calibration=20, n_bins=2)
    with pytest.warns(NoNoiseWarning):
        batch = ASRNBatch(3, config, np.random.default_rng(0))
        for i in range(25):
            batch(np.full(3, 0.1 * i), np.ones(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoNoiseWarning)
        batch = ASRNBatch(2, config, np.random.default_rng(0))
        for i in range(25):
            batch(np.full(2, 0.1 * i), np.array([1.0, float(i % 3) * (i > 9)]))  # the second agent's spread differs
