"""Helpers shared by the tests of the Stable-Baselines3 learners (imported by test modules, not collected)."""

from __future__ import annotations

import numpy as np
import pytest

th = pytest.importorskip("torch")


def linear_model_kwargs() -> dict:
    """Constructor settings of the tiny linear models whose updates the tests work out by hand
    (a fresh dict each time: SB3 adds its own keys to ``policy_kwargs``)."""
    return dict(record_td=True, batch_size=4, learning_starts=0, policy_kwargs=dict(net_arch=[]), seed=0, device="cpu")


def weights(model) -> list:
    """Every tensor of the model's policy (networks and their targets), cloned."""
    return [p.detach().clone() for p in model.policy.state_dict().values()]


def same(a: list, b: list) -> bool:
    """Whether two :func:`weights` lists are equal bit for bit."""
    return len(a) == len(b) and all(th.equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Tiny networks: one torch thread is much faster on a busy machine, and results do not depend on it."""
    before = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(before)


def replay_fixed_batch(model, obs, actions, rewards, next_obs, dones) -> None:
    """Make ``model`` learn from this one batch at every gradient step, with a silent logger."""
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    column = (-1, 1)
    actions = np.asarray(actions)
    action_dtype = th.float32 if actions.dtype.kind == "f" else th.long
    batch = ReplayBufferSamples(
        observations=th.tensor(obs, dtype=th.float32),
        actions=th.tensor(actions, dtype=action_dtype).reshape(len(actions), -1),
        next_observations=th.tensor(next_obs, dtype=th.float32),
        dones=th.tensor(dones, dtype=th.float32).reshape(column),
        rewards=th.tensor(rewards, dtype=th.float32).reshape(column),
    )
    model.replay_buffer.sample = lambda batch_size, env=None: batch
    model.set_logger(configure(folder=None, format_strings=[]))
