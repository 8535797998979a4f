"""Helpers shared by the tests of the Stable-Baselines3 learners (imported by test modules, not collected)."""

from __future__ import annotations

import pytest

th = pytest.importorskip("torch")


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
