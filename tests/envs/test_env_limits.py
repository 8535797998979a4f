"""Settings an environment cannot honour are refused at construction, with a message that names
the field and what it accepts: arms whose draws overflow the float range (inf rewards), and
malformed switches of the k-armed bandit."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import asrn  # noqa: F401  (registers the ids)
from asrn.envs.bandit import BanditArms, TwoArmedBanditEnv
from asrn.envs.deep_bandit import DeepBanditEnv
from asrn.envs.karmed import DRAW_BOUND, KArms, Switch

FLOAT_MAX = sys.float_info.max


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"sigma_right": 1e308}, "sigma_right"),
        ({"sigma_left": 1e307}, "sigma_left"),
        ({"mu_right": 1.7e308, "sigma_right": 1e307}, "sigma_right"),
    ],
)
def test_two_armed_arms_whose_draws_overflow_are_refused_with_the_bound(kwargs, field):
    with pytest.raises(ValueError, match=rf"{field} must be .*<= [0-9.e+]+ .*so that no draw overflows") as err:
        BanditArms(**kwargs)
    assert "got" in str(err.value) and "inf]" not in str(err.value)
    with pytest.raises(ValueError, match=field):
        TwoArmedBanditEnv(**kwargs)


def test_the_largest_accepted_sigma_draws_finite_rewards():
    sigma = FLOAT_MAX / DRAW_BOUND
    arms = BanditArms(0.0, 0.0, 0.0, sigma)  # the bound itself is accepted
    env = TwoArmedBanditEnv(arms.mu_left, arms.sigma_left, arms.mu_right, arms.sigma_right)
    env.reset(seed=0)
    rewards = [env.step(1)[1] for _ in range(2000)]
    assert np.isfinite(rewards).all()
    with pytest.raises(ValueError, match="sigma_right"):
        BanditArms(0.0, 0.0, 0.0, sigma * 1.01)


def test_k_armed_arms_and_switches_whose_draws_overflow_are_refused():
    with pytest.raises(ValueError, match=r"sigma\[1\] must be .*so that no draw overflows"):
        KArms((0.0, 1.0), (0.0, 1e308))
    with pytest.raises(ValueError, match=r"switch sigma\[0\] must be .*so that no draw overflows"):
        KArms((0.0, 1.0), (0.0, 1.0), switches=[(10, (0.0, 1.0), (1e308, 1.0))])
    with pytest.raises(ValueError, match=r"sigma\[1\]"):
        gym.make("asrn/KArmedBandit-v0", mu=[0.0, 1.0], sigma=[0.0, 1e308])


def test_deep_bandit_refuses_overflowing_arms():
    with pytest.raises(ValueError, match="sigma_interesting must be .*so that no draw overflows"):
        DeepBanditEnv(sigma_interesting=1e308)


@pytest.mark.parametrize(
    "switch, match",
    [
        ((10, (0.0, 1.0)), r"switches\[0\] must be a Switch, a mapping .*\(pull, mu, sigma\) triple, got a tuple of 2"),
        (5, r"switches\[0\] must be a Switch, a mapping .*got int"),
        ("abc", r"switches\[0\] must be .*got str"),
        ({"pull": 10, "mu": (0.0, 1.0)}, r"switches\[0\]: missing 'sigma'"),
        ({"pull": 10, "mu": (0.0, 1.0), "sigma": (0, 1), "x": 1}, r"switches\[0\]: unknown key 'x'"),
    ],
)
def test_a_malformed_switch_names_the_field_and_the_expected_shape(switch, match):
    with pytest.raises(ValueError, match=match):
        gym.make("asrn/KArmedBandit-v0", mu=[0.0, 1.0], sigma=[0.0, 1.0], switches=[switch])
    with pytest.raises(ValueError, match=match):
        KArms((0.0, 1.0), (0.0, 1.0), switches=(switch,))


def test_switches_must_be_a_sequence():
    with pytest.raises(ValueError, match=r"switches must be a sequence of switches, got int"):
        KArms((0.0, 1.0), (0.0, 1.0), switches=3)
    good = KArms((0.0, 1.0), (0.0, 1.0), switches=[{"pull": 4, "mu": (1.0, 0.0), "sigma": (0.0, 1.0)}])
    assert good.switches == (Switch(4, (1.0, 0.0), (0.0, 1.0)),)
