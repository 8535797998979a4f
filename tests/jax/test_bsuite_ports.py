"""gymnax's ports of bsuite's environments against bsuite's own (``bsuite.environments``) on fixed
action sequences: Catch, DeepSea (size 10 and 20, deterministic), UmbrellaChain, DiscountingChain
and SimpleBandit.

The two draw their randomness differently (numpy ``RandomState`` against jax keys), so each test
puts both into the same state. Mostly bsuite runs first, choosing its actions from fixed patterns,
a fixed-seed numpy generator or its own state (the paddle that tracks the ball, the treasure path),
and its internal state at each episode's start (the ball's column, the action mapping, the bonus
chain, the arms' rewards) is written into gymnax's state there; gymnax then takes the same actions
in one jitted ``lax.scan``. UmbrellaChain draws a random reward and distractor bits at every step,
so there gymnax runs first and bsuite is handed gymnax's draws in the order it asks for them.
The tests compare observations (gymnax drops bsuite's leading axis of 1 where bsuite has one),
rewards, termination and episode lengths; where the two differ by design, the difference is
asserted exactly, with the reason beside it.

Episode boundaries: bsuite's environments start a new episode on the ``step`` after a LAST time
step (that call's action is ignored) and its run loops reset at each episode's start; gymnax's
``step`` resets inside the terminal step and returns the finished episode's last observation as
``info["final_observation"]``. Both count the same transitions per episode; here bsuite is reset
explicitly, and its last observation is compared with gymnax's ``final_observation``.
"""

from __future__ import annotations

from collections import defaultdict
from functools import partial

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("gymnax")
pytest.importorskip("bsuite")
import jax.numpy as jnp  # noqa: E402
from bsuite.environments import bandit as b_bandit  # noqa: E402
from bsuite.environments import catch as b_catch  # noqa: E402
from bsuite.environments import deep_sea as b_deep_sea  # noqa: E402
from bsuite.environments import discounting_chain as b_chain  # noqa: E402
from bsuite.environments import umbrella_chain as b_umbrella  # noqa: E402
from gymnax.environments.bsuite import bandit as g_bandit  # noqa: E402
from gymnax.environments.bsuite import catch as g_catch  # noqa: E402
from gymnax.environments.bsuite import deep_sea as g_deep_sea  # noqa: E402
from gymnax.environments.bsuite import discounting_chain as g_chain  # noqa: E402
from gymnax.environments.bsuite import umbrella_chain as g_umbrella  # noqa: E402

# One instance per environment kind, so that each rollout compiles once per shape.
CATCH = g_catch.Catch()
DEEP_SEA = {size: g_deep_sea.DeepSea(size=size) for size in (10, 20)}
UMBRELLA = {n: g_umbrella.UmbrellaChain(n_distractor=n) for n in (0, 20)}
CHAIN = g_chain.DiscountingChain(mapping_seed=0)
BANDIT = g_bandit.SimpleBandit()


# Each rollout runs in milliseconds; XLA's backend optimisation (level 0 here) would only double its compile.
@partial(jax.jit, static_argnums=(0, 1), compiler_options={"xla_backend_optimization_level": 0})
def _rollout(env, sync, params, key, actions, starts, values):
    """gymnax driven by a fixed action sequence. Where ``starts`` is set (an episode's first step),
    ``sync(state, value)`` first writes bsuite's state into gymnax's; ``sync=None`` leaves gymnax
    alone. Per step: the observation before it (``first``), after it (``obs``, auto-reset),
    ``final``, reward, flags, and the state before (``state``) and after (``next``)."""
    k_reset, k_steps = jax.random.split(key)
    obs, state = env.reset(k_reset, params)

    def body(carry, x):
        obs, state = carry
        i, action, start, value = x
        k_obs, k_step = jax.random.split(jax.random.fold_in(k_steps, i))
        if sync is not None:
            state = jax.tree.map(partial(jnp.where, start), sync(state, value), state)
            obs = env.observe(k_obs, state, None, params)  # deterministic for the synced envs
        nobs, nstate, reward, terminated, truncated, info = env.step(k_step, state, action, params)
        out = dict(first=obs, obs=nobs, final=info["final_observation"], reward=reward, state=state, next=nstate)
        return (nobs, nstate), dict(out, terminated=terminated, truncated=truncated)

    return jax.lax.scan(body, (obs, state), (jnp.arange(actions.shape[0]), actions, starts, values))[1]


def _run_gymnax(env, sync, params, seed, actions, starts=None, values=None) -> dict:
    n = len(actions)
    starts = np.zeros(n, bool) if starts is None else starts
    values = np.zeros(n, np.int32) if values is None else values
    out = _rollout(env, sync, params, jax.random.key(seed), jnp.asarray(actions, jnp.int32), starts, values)
    return jax.tree.map(np.asarray, out)


def _run_bsuite(env, patterns, choose, value=lambda env: 0) -> dict:
    """bsuite's env, one episode per pattern, actions from ``choose(pattern, env)``. Per step: the
    observation before and after it, reward, discount, LAST, bsuite_info, and ``value(env)``, the
    state that gymnax gets at an episode's start."""
    rec = defaultdict(list)
    for pattern in patterns:
        ts, start = env.reset(), True
        while start or not ts.last():
            rec["start"].append(start)
            rec["value"].append(value(env))
            rec["before"].append(ts.observation)
            rec["action"].append(choose(pattern, env))
            ts, start = env.step(rec["action"][-1]), False
            rec["after"].append(ts.observation)
            rec["reward"].append(ts.reward)
            rec["discount"].append(ts.discount)
            rec["last"].append(ts.last())
            rec["info"].append(env.bsuite_info())
    return {k: v if k == "info" else np.asarray(v) for k, v in rec.items()}


def _assert_same_steps(b: dict, g: dict, *, terminal_obs=True) -> None:
    """The comparison every port shares: observations before and after each step, rewards."""
    n = len(b["action"])
    np.testing.assert_allclose(g["first"], b["before"].reshape(n, *g["first"].shape[1:]), rtol=1e-6)
    np.testing.assert_allclose(g["final"], b["after"].reshape(n, *g["final"].shape[1:]), rtol=1e-6)
    # float32 against float64 (e.g. 1 - 0.01 / size, 1.1): equal to float32's precision
    np.testing.assert_allclose(g["reward"], b["reward"], rtol=1e-6, atol=1e-7)


def _episode_lengths(last: np.ndarray) -> np.ndarray:
    ends = np.flatnonzero(last)
    return np.diff(np.concatenate([[-1], ends]))


# ---------------------------------------------------------------------------------------- Catch


def _catch_choose(rng):
    def choose(pattern, env):
        if pattern == "random":
            return int(rng.integers(0, 3))
        if pattern == "track":  # follows the ball: catches it every time
            return int(np.sign(env._ball_x - env._paddle_x)) + 1
        return {"left": 0, "stay": 1, "right": 2}[pattern]

    return choose


def _catch_sync(state, ball_x):
    # The ball's column is the only draw bsuite's reset makes; the rest of the start state (ball
    # in row 0, paddle in the middle of the last row) is fixed in both and checked below.
    return state.replace(ball_x=ball_x)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_catch_equals_bsuite(seed):
    b_env = b_catch.Catch(seed=seed)
    patterns = ["random", "left", "stay", "right", "track"] * 4
    b = _run_bsuite(b_env, patterns, _catch_choose(np.random.default_rng(100 + seed)), lambda env: env._ball_x)
    params = CATCH.default_params
    g = _run_gymnax(CATCH, _catch_sync, params, seed, b["action"], b["start"], b["value"].astype(np.int32))
    _assert_same_steps(b, g)
    start = g["state"]
    assert (start.ball_y[b["start"]] == 0).all() and (start.paddle_x[b["start"]] == 2).all()
    assert (start.paddle_y == 9).all() and (start.time[b["start"]] == 0).all()
    np.testing.assert_array_equal(g["terminated"], b["last"])
    assert not g["truncated"].any()  # gymnax's 1000-step limit is never reached
    assert (_episode_lengths(b["last"]) == 9).all() and len(_episode_lengths(b["last"])) == 20  # rows - 1
    # gymnax's auto-reset board: the ball in row 0 of a column it drew, the paddle in the middle.
    reset = g["obs"][b["last"]]
    assert (reset[:, 0].sum(axis=1) == 1).all() and (reset[:, -1, 2] == 1).all() and (reset.sum(axis=(1, 2)) == 2).all()
    outcomes = b["reward"][b["last"]]
    assert set(outcomes) == {-1.0, 1.0} and (b["reward"][~b["last"]] == 0).all()
    assert b["info"][-1]["total_regret"] == np.sum(1.0 - outcomes)


def test_bsuite_starts_the_next_episode_on_the_step_after_last():
    """The boundary difference the module docstring describes, on bsuite's side."""
    env = b_catch.Catch(seed=0)
    env.reset()
    ts = env.step(1)
    while not ts.last():
        ts = env.step(1)
    ts = env.step(2)  # its action is ignored: this call only starts the new episode
    assert ts.first() and ts.reward is None and env._paddle_x == 2


# ------------------------------------------------------------------------------------- DeepSea


def _deep_sea_choose(rng):
    def choose(pattern, env):
        right = int(env._action_mapping[env._row, env._column])
        if pattern == "right":  # the treasure path
            return right
        if pattern == "left":
            return 1 - right
        if pattern == "mostly_right":  # leaves the diagonal now and then
            return right if rng.random() < 0.9 else 1 - right
        return int(rng.integers(0, 2))

    return choose


def _deep_sea_sync(state, mapping):
    # The action mapping is DeepSea's only random part: bsuite draws it from mapping_seed, gymnax
    # from a jax key at construction and copies it into the state at every reset. Both store, per
    # cell, the action that moves right; gymnax gets bsuite's.
    return state.replace(action_mapping=mapping)


@pytest.mark.parametrize("size", [10, 20])
@pytest.mark.parametrize("mapping_seed", [42, 3])
def test_deep_sea_equals_bsuite(size, mapping_seed):
    b_env = b_deep_sea.DeepSea(size=size, deterministic=True, mapping_seed=mapping_seed)
    g_env = DEEP_SEA[size]
    params = g_env.default_params
    assert params.deterministic and params.unscaled_move_cost == b_env._unscaled_move_cost == 0.01
    patterns = ["right", "left", "mostly_right", "random"] * 3
    mapping = lambda env: env._action_mapping.astype(np.int32)  # noqa: E731
    b = _run_bsuite(b_env, patterns, _deep_sea_choose(np.random.default_rng(size + mapping_seed)), mapping)
    g = _run_gymnax(g_env, _deep_sea_sync, params, mapping_seed, b["action"], b["start"], b["value"])
    _assert_same_steps(b, g)  # the last observation is all zeros in both, once past the last row
    np.testing.assert_array_equal(g["terminated"], b["last"])
    # By design gymnax's default step limit is size, so the last step is flagged as both
    # terminated and truncated (its docstring says so); bsuite's has termination only.
    np.testing.assert_array_equal(g["truncated"], b["last"])
    assert (_episode_lengths(b["last"]) == size).all() and len(_episode_lengths(b["last"])) == 12
    # The totals bsuite's score reads; gymnax's step carries them across its resets.
    ends = np.flatnonzero(b["last"])
    np.testing.assert_array_equal(
        g["next"].total_bad_episodes[ends], [b["info"][i]["total_bad_episodes"] for i in ends]
    )
    np.testing.assert_array_equal(g["next"].denoised_return[ends], [b["info"][i]["denoised_return"] for i in ends])
    returns = np.add.reduceat(b["reward"], np.flatnonzero(b["start"]))
    assert returns[0] == pytest.approx(0.99) and returns[1] <= 0.0
    assert 0 < b["info"][-1]["total_bad_episodes"] < 12


# ------------------------------------------------------------------------------- UmbrellaChain


class _Draws:
    """Stands in for bsuite's RandomState: hands out, in the order bsuite asks, the draws gymnax made
    (the umbrella need and initial possession at reset, a +-1 reward on each non-final step, the
    distractor bits of each observation). An unexpected or missing request fails the test."""

    def __init__(self):
        self.scalars: list[int] = []
        self.arrays: list[np.ndarray] = []

    def binomial(self, n, p, size=None):
        assert (n, p) == (1, 0.5)
        if size is None:
            return self.scalars.pop(0)
        bits = self.arrays.pop(0)
        assert bits.shape == (size,)
        return bits

    def assert_used_up(self):
        assert self.scalars == [] and self.arrays == []


def _umbrella_bsuite(b_env: b_umbrella.UmbrellaChain, g: dict) -> dict:
    """bsuite's UmbrellaChain through gymnax's whole episodes, with gymnax's actions and draws."""
    draws, rec, ts = _Draws(), defaultdict(list), None
    b_env._rng = draws
    done = np.logical_or(g["terminated"], g["truncated"])
    n = np.flatnonzero(done)[-1] + 1  # whole episodes only
    for i in range(n):
        if i == 0 or done[i - 1]:
            draws.scalars += [int(g["state"].need_umbrella[i]), int(g["state"].has_umbrella[i])]
            draws.arrays.append(g["first"][i, 3:])
            rec["before"].append(b_env.reset().observation)
            draws.assert_used_up()
        else:
            rec["before"].append(ts.observation)
        if not g["terminated"][i]:
            draws.scalars.append(int(g["reward"][i] + 1) // 2)
        draws.arrays.append(g["final"][i, 3:])
        ts = b_env.step(int(g["action"][i]))
        draws.assert_used_up()  # bsuite asked for exactly the draws of a step of its kind
        for k, v in [("after", ts.observation), ("reward", ts.reward), ("last", ts.last()), ("action", g["action"][i])]:
            rec[k].append(v)
        rec["regret"].append(b_env.bsuite_info()["total_regret"])
    return {k: np.asarray(v) for k, v in rec.items()}


@pytest.mark.parametrize("n_distractor", [0, 20])
@pytest.mark.parametrize("chain_length", [1, 2, 10, 100])
def test_umbrella_chain_equals_bsuite(chain_length, n_distractor):
    g_env = UMBRELLA[n_distractor]
    params = g_env.default_params.replace(chain_length=chain_length)
    actions = np.random.default_rng(chain_length + n_distractor).integers(0, 2, 600)
    g = _run_gymnax(g_env, None, params, chain_length, actions)
    g["action"] = actions
    b_env = b_umbrella.UmbrellaChain(chain_length=chain_length, n_distractor=n_distractor, seed=0)
    b = _umbrella_bsuite(b_env, g)
    n = len(b["last"])
    g = jax.tree.map(lambda x: x[:n], g)
    # need, has (set by the first action), the time left 1 - t / chain_length, the distractors
    _assert_same_steps(b, g)
    np.testing.assert_array_equal(g["terminated"], b["last"])
    # gymnax's default step limit (100) also truncates bsuite's longest chain, on its last step.
    np.testing.assert_array_equal(g["truncated"], b["last"] & (chain_length >= 100))
    lengths = _episode_lengths(b["last"])
    assert (lengths == chain_length).all() and len(lengths) == 600 // chain_length
    first = np.flatnonzero(np.concatenate([[True], b["last"][:-1]]))
    np.testing.assert_array_equal(b["after"].reshape(n, -1)[first, 1], actions[first])  # has = first action
    finals = b["reward"][b["last"]]
    assert set(finals) == {-1.0, 1.0} and set(b["reward"][~b["last"]]) <= {-1.0, 1.0}
    np.testing.assert_array_equal(b["regret"][b["last"]], np.cumsum(1.0 - finals))
    # gymnax's state keeps the regret of the current episode only (0 after every reset), where
    # bsuite's total_regret is the running total its scores read.
    assert (g["next"].total_regret[b["last"]] == 0).all()


# ---------------------------------------------------------------------------- DiscountingChain


def _chain_sync(state, rewards):
    return state.replace(rewards=rewards)


@pytest.mark.parametrize("mapping_seed", [0, 2, 4, 7, 19])
def test_discounting_chain_equals_bsuite(mapping_seed):
    b_env = b_chain.DiscountingChain(mapping_seed=mapping_seed)
    params = CHAIN.default_params
    # bsuite puts the bonus on chain mapping_seed % 5 (its sweep uses seeds 0-19); gymnax's
    # constructor sets rewards.at[mapping_seed], which JAX drops when the index is out of range.
    _, own = g_chain.DiscountingChain(mapping_seed=mapping_seed % 5).reset_env(jax.random.key(0), params)
    np.testing.assert_allclose(np.asarray(own.rewards), b_env._rewards, rtol=1e-6)
    _, unreduced = g_chain.DiscountingChain(mapping_seed=mapping_seed).reset_env(jax.random.key(0), params)
    want = b_env._rewards if mapping_seed < 5 else np.ones(5)  # no bonus chain at all from 5 on
    np.testing.assert_allclose(np.asarray(unreduced.rewards), want, rtol=1e-6)
    rng = np.random.default_rng(mapping_seed)
    firsts = iter([0, 1, 2, 3, 4, *rng.integers(0, 5, 3)])
    choose = lambda pattern, env: int(next(firsts) if env._timestep == 0 else rng.integers(0, 5))  # noqa: E731
    b = _run_bsuite(b_env, range(8), choose, lambda env: env._rewards.astype(np.float32))
    # One compiled rollout for every mapping seed: the start state gets bsuite's chain rewards,
    # which are what mapping_seed % 5 gives gymnax's own reset (checked above).
    g = _run_gymnax(CHAIN, _chain_sync, params, 0, b["action"], b["start"], b["value"])
    _assert_same_steps(b, g)  # observation: the chain (-1 before the first step), t / 100
    # By design gymnax never terminates this chain: its 100 steps end by truncation, where bsuite's
    # end in a termination (discount 0). A learner that bootstraps on truncation values the last
    # step differently from bsuite's agents.
    assert not g["terminated"].any()
    np.testing.assert_array_equal(g["truncated"], b["last"])
    assert (b["discount"][b["last"]] == 0).all()
    assert (_episode_lengths(b["last"]) == 100).all() and len(_episode_lengths(b["last"])) == 8
    rewards = b["reward"].reshape(8, 100)
    chains = b["action"].reshape(8, 100)[:, 0]
    horizons = np.array([1, 3, 10, 30, 100])[chains]
    np.testing.assert_array_equal([np.flatnonzero(r).tolist() for r in rewards], (horizons - 1)[:, None])
    np.testing.assert_allclose(rewards.sum(axis=1), np.where(chains == mapping_seed % 5, 1.1, 1.0))


# -------------------------------------------------------------------------------- SimpleBandit

PULLS = 400


def _bandit_sync(state, rewards):
    return state.replace(rewards=rewards)


@pytest.mark.parametrize("mapping_seed", [0, 1, 13])
def test_simple_bandit_equals_bsuite_from_the_same_arms(mapping_seed):
    b_env = b_bandit.SimpleBandit(mapping_seed=mapping_seed)
    rng = np.random.default_rng(mapping_seed)
    actions = iter([*range(11), *rng.integers(0, 11, PULLS - 11)])
    b = _run_bsuite(b_env, range(PULLS), lambda p, env: int(next(actions)), lambda env: env._rewards.astype(np.float32))
    # The arms' rewards (a permutation of 0, 0.1, ..., 1) are the whole state; every pull starts
    # an episode, so each is made from bsuite's arms (gymnax redraws them: see the next test).
    g = _run_gymnax(BANDIT, _bandit_sync, BANDIT.default_params, mapping_seed, b["action"], b["start"], b["value"])
    _assert_same_steps(b, g)
    assert b["start"].all() and b["last"].all() and g["terminated"].all() and not g["truncated"].any()
    assert b["info"][-1]["total_regret"] == pytest.approx(np.sum(1.0 - b_env._rewards[b["action"]]))


def test_simple_bandit_redraws_its_arms_every_episode_unlike_bsuite():
    """By design (gymnax's docstring), gymnax's reset draws a new permutation of the arms' rewards,
    and every episode is one step, so the arms change after every pull; bsuite's are fixed by
    mapping_seed for the whole run. In gymnax no arm is better than another on average: pulling
    bsuite's best arm every time earns the mean of the 11 rewards, 0.5, where bsuite pays 1."""
    b_env = b_bandit.SimpleBandit(mapping_seed=0)
    fixed = b_env._rewards.copy()
    best = int(np.argmax(fixed))
    b = _run_bsuite(b_env, range(PULLS), lambda p, env: best)
    starts = np.arange(PULLS) == 0  # bsuite's arms at the first pull only
    values = np.broadcast_to(fixed.astype(np.float32), (PULLS, 11))
    g = _run_gymnax(BANDIT, _bandit_sync, BANDIT.default_params, 0, b["action"], starts, values)
    np.testing.assert_array_equal(b_env._rewards, fixed)
    assert (b["reward"] == 1.0).all()
    assert g["reward"][0] == pytest.approx(1.0)
    arms = g["next"].rewards
    np.testing.assert_allclose(np.sort(arms, axis=1), np.broadcast_to(np.linspace(0, 1, 11), arms.shape), atol=1e-6)
    assert (np.abs(arms - fixed).max(axis=1) > 0).all()  # never bsuite's arrangement again
    np.testing.assert_array_equal(g["state"].rewards[1:], arms[:-1])  # each pull meets the last redraw
    assert abs(g["reward"][1:].mean() - 0.5) < 0.05  # fixed keys: one number; 0.5 +- sd 0.016


def test_mnist_bandit_is_not_compared():
    pytest.skip("MNISTBandit-bsuite downloads MNIST at run time (bsuite and gymnax both), which this machine cannot")
