"""asrn's re-implementation of bsuite's scores against bsuite's own analyses.

Where bsuite's analysis runs on current pandas (catch, catch_noise, catch_scale, bandit,
bandit_noise, bandit_scale, discounting_chain, umbrella_length), the test drives bsuite's own
environments, wrapped in bsuite's own logging wrapper (so the rows, their episode counts and their
running totals are bsuite's), calls bsuite's ``score`` on those rows and asks for the same number
from the per-episode values asrn's functions take. deep_sea's analysis calls pandas' removed
``Series.append``: its score is checked against the definition computed by hand, and also against
bsuite's own function with ``Series.append`` put back as the ``pd.concat`` it was.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from asrn.experiments.suite import bsuite_score as bs


@pytest.fixture(scope="module")
def bsuite():
    pytest.importorskip("pandas")
    return pytest.importorskip("bsuite")


class _Rows:
    """The logger bsuite's logging wrapper writes to: keeps each row."""

    def __init__(self):
        self.rows: list[dict] = []

    def write(self, data):
        self.rows.append(dict(data))


def _bsuite_log(env, n_episodes: int, act, outcome, **columns):
    """bsuite's env under bsuite's logging wrapper for n_episodes; ``act(raw_env)`` picks each
    action, ``outcome(raw_env, action, timestep, episode_return)`` is the per-episode value asrn's
    score takes. Returns bsuite's rows (with ``columns`` added, like bsuite's sweep columns) and
    the per-episode values."""
    import pandas as pd
    from bsuite.utils import wrappers

    logger = _Rows()
    wrapped = wrappers.Logging(env, logger)
    raw = wrapped.raw_env
    values = []
    for _ in range(n_episodes):
        ts, ret = wrapped.reset(), 0.0
        while not ts.last():
            action = act(raw)
            ts = wrapped.step(action)
            ret += ts.reward
        values.append(outcome(raw, action, ts, ret))
    return pd.DataFrame(logger.rows).assign(**columns), np.asarray(values, dtype=np.float64)


# ------------------------------------------------------------------------- bsuite's definitions


def test_logged_episodes_are_bsuites_logging_schedule(bsuite):
    from bsuite.utils.wrappers import _logarithmic_logging

    n = 30_000
    want = [e for e in range(1, n + 1) if _logarithmic_logging(e)]
    assert bs.logged_episodes(n).tolist() == want
    assert bs.logged_episodes(n)[:16].tolist() == [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 14, 17, 20, 25, 30]
    big = bs.logged_episodes(2_000_000)
    assert all(_logarithmic_logging(int(e)) for e in big[big > n])
    assert not any(_logarithmic_logging(e) for e in (1_000_001, 1_100_000, 1_250_000, 1_999_999))
    assert bs.logged_episodes(0).size == 0 and bs.logged_episodes(9).tolist() == list(range(1, 10))


def test_constants_are_bsuites(bsuite):
    from bsuite.experiments.bandit import analysis as bandit
    from bsuite.experiments.catch import analysis as catch
    from bsuite.experiments.deep_sea import analysis as deep_sea
    from bsuite.experiments.discounting_chain import analysis as chain
    from bsuite.experiments.umbrella_length import analysis as umbrella
    from bsuite.experiments.umbrella_length import sweep as umbrella_sweep

    for name in bs.NUM_EPISODES:
        sweep = __import__(f"bsuite.experiments.{name}.sweep", fromlist=["sweep"])
        assert bs.NUM_EPISODES[name] == sweep.NUM_EPISODES, name
    assert (bs.CATCH_BASE_REGRET, bs.BANDIT_BASE_REGRET) == (catch.BASE_REGRET, bandit.BASE_REGRET)
    assert bs.DISCOUNTING_CHAIN_BASE_REGRET == chain.BASE_REGRET
    assert bs.UMBRELLA_REGRET_THRESH == umbrella.REGRET_THRESH
    assert bs.DEEP_SEA_THRESH == inspect.signature(deep_sea.find_solution).parameters["thresh"].default
    assert bs.DEEP_SEA_FORGIVENESS == inspect.signature(deep_sea.score).parameters["forgiveness"].default
    settings = {name: __import__(f"bsuite.experiments.{name}.sweep", fromlist=["s"]).SETTINGS for name in bs.SWEEPS}
    assert bs.SWEEPS["umbrella_length"]["chain_length"] == tuple(s["chain_length"] for s in umbrella_sweep.SETTINGS)
    assert {s["n_distractor"] for s in settings["umbrella_length"]} == {20}
    assert bs.SWEEPS["deep_sea"]["size"] == tuple(s["size"] for s in settings["deep_sea"])
    assert {s["mapping_seed"] for s in settings["deep_sea"]} == {42}
    for name in ("bandit", "discounting_chain"):
        assert bs.SWEEPS[name]["mapping_seed"] == tuple(s["mapping_seed"] for s in settings[name])
    assert len(settings["catch"]) == bs.SWEEPS["catch"]["runs"]
    for name, var in [("catch_noise", "noise_scale"), ("catch_scale", "reward_scale")]:
        scales = [s[var] for s in settings[name]]
        assert tuple(sorted(set(scales))) == bs.SWEEPS[name][var]
        assert all(scales.count(x) == bs.SWEEPS[name]["runs_per_scale"] for x in set(scales))
    for name, var in [("bandit_noise", "noise_scale"), ("bandit_scale", "reward_scale")]:
        pairs = {(s[var], s["mapping_seed"]) for s in settings[name]}
        assert pairs == {(x, m) for x in bs.SWEEPS[name][var] for m in bs.SWEEPS[name]["mapping_seed"]}


def test_ave_regret_score_and_score_by_scaling_by_hand():
    # 0.8 regret per episode against the 1.6 baseline: half way
    assert bs.ave_regret_score(np.full(50, 0.8), 1.6, 10_000) == pytest.approx(0.5)
    # two runs of 30 episodes and one of 20: read at 30 episodes, the short run left out
    runs = [np.full(30, 0.4), np.full(30, 1.2), np.zeros(20)]
    assert bs.ave_regret_score(runs, 1.6, 10_000) == pytest.approx(0.5)
    # a 13-episode run is read at 12 (the last logged count), the 13th episode not counted
    assert bs.ave_regret_score(np.r_[np.zeros(12), 100.0], 1.6, 10_000) == 1.0
    assert bs.ave_regret_score(np.full(12, 5.0), 1.6, 10_000) == 0.0  # clipped
    assert bs.ave_regret_score(np.r_[np.zeros(10), np.ones(5)], 1.0, 10) == 1.0  # read at num_episodes
    assert np.isnan(bs.ave_regret_score(np.zeros(20), 1.0, 11))  # no row at episode 11: bsuite's NaN
    # mean 0.5, std 0.3: (0.5 + 0.2) / 2; the lower bound clipped at 0: (0.3 + 0) / 2
    assert bs.score_by_scaling([0.2, 0.8]) == pytest.approx(0.35)
    assert bs.score_by_scaling([0.0, 0.6]) == pytest.approx(0.15)


@pytest.mark.parametrize("bad", [np.zeros((2, 2, 2)), [], [[]], np.zeros(0)])
def test_malformed_runs_are_refused(bad):
    with pytest.raises(ValueError):
        bs.catch_score(bad)


# ---------------------------------------------------------------------------------------- Catch


def _catch_runs(rng, n_runs: int, lengths, skill: float, wrap=None, seed0: int = 0):
    """Catch runs under bsuite's logging: the paddle tracks the ball with probability ``skill``,
    else moves at random. The per-episode value is Catch's own return, read off its state."""
    from bsuite.environments import catch

    def act(env):
        if rng.random() < skill:
            return int(np.sign(env._ball_x - env._paddle_x)) + 1
        return int(rng.integers(0, 3))

    def outcome(env, action, ts, ret):
        return 1.0 if env._paddle_x == env._ball_x else -1.0

    frames, values = [], []
    for i in range(n_runs):
        env = catch.Catch(seed=seed0 + i)
        df, v = _bsuite_log(env if wrap is None else wrap(env, seed0 + i), lengths[i], act, outcome, bsuite_id=i)
        frames.append(df)
        values.append(v)
    return frames, values


def test_catch_score_is_bsuites(bsuite):
    import pandas as pd
    from bsuite.experiments.catch import analysis

    rng = np.random.default_rng(0)
    frames, returns = _catch_runs(rng, 3, [130, 125, 100], skill=0.5)
    # bsuite's rows carry Catch's regret; asrn's input, the returns, give the same regret
    np.testing.assert_array_equal(frames[0].total_regret, np.cumsum(1 - returns[0])[frames[0].episode - 1])
    df = pd.concat(frames)
    want = analysis.score(df)
    assert 0.1 < want < 0.9  # a score strictly inside [0, 1]: nothing clipped
    assert bs.catch_score(returns) == want  # read at 120 episodes; the 100-episode run left out
    assert bs.catch_score(returns[:2]) == want
    assert bs.catch_score(returns[0]) == analysis.score(frames[0])


@pytest.mark.parametrize("kind", ["noise", "scale"])
def test_catch_noise_and_scale_scores_are_bsuites(bsuite, kind):
    import pandas as pd
    from bsuite.experiments.catch_noise import analysis as noise
    from bsuite.experiments.catch_scale import analysis as scale
    from bsuite.utils import wrappers

    var, scales = ("noise_scale", (0.1, 1.0, 10.0)) if kind == "noise" else ("reward_scale", (0.001, 1.0, 1000.0))
    wrapper = wrappers.RewardNoise if kind == "noise" else wrappers.RewardScale
    rng = np.random.default_rng(1)
    frames, by_scale = [], {}
    for j, (x, skill) in enumerate(zip(scales, (0.2, 0.5, 0.8), strict=True)):
        wrap = lambda env, seed, x=x: wrapper(env, x, seed=seed)  # noqa: E731
        dfs, returns = _catch_runs(rng, 2, [60, 60], skill, wrap=wrap, seed0=10 * j)
        frames += [df.assign(**{var: x}) for df in dfs]
        by_scale[x] = returns
    df = pd.concat(frames)
    want = (noise if kind == "noise" else scale).score(df)
    assert 0.05 < want < 0.95
    got = (bs.catch_noise_score if kind == "noise" else bs.catch_scale_score)(by_scale)
    assert got == pytest.approx(want, abs=1e-12)


# ------------------------------------------------------------------------------------- Bandit


def _bandit_runs(rng, mapping_seeds, lengths, skill: float, wrap=None):
    """SimpleBandit runs under bsuite's logging: the best arm with probability ``skill``, else a
    random one. The per-episode value is the arm's own reward."""
    from bsuite.environments import bandit

    act = lambda env: int(np.argmax(env._rewards)) if rng.random() < skill else int(rng.integers(0, 11))  # noqa: E731
    outcome = lambda env, action, ts, ret: env._rewards[action]  # noqa: E731
    frames, values = [], []
    for m, n in zip(mapping_seeds, lengths, strict=True):
        env = bandit.SimpleBandit(mapping_seed=m)
        df, v = _bsuite_log(env if wrap is None else wrap(env, m), n, act, outcome, mapping_seed=m)
        frames.append(df)
        values.append(v)
    return frames, values


def test_bandit_score_is_bsuites_past_its_episode_count(bsuite):
    import pandas as pd
    from bsuite.experiments.bandit import analysis

    rng = np.random.default_rng(2)
    frames, rewards = _bandit_runs(rng, [0, 1], [10_050, 3_000], skill=0.3)
    df = pd.concat(frames)
    want = analysis.score(df)  # read at 10,000 episodes: the 3,000-episode run left out
    assert 0.1 < want < 0.9
    assert bs.bandit_score(rewards) == want
    assert bs.bandit_score(rewards[1]) == analysis.score(frames[1])  # read at 3,000
    assert bs.bandit_score(rewards[1]) != bs.bandit_score(rewards[0])


@pytest.mark.parametrize("kind", ["noise", "scale"])
def test_bandit_noise_and_scale_scores_are_bsuites(bsuite, kind):
    import pandas as pd
    from bsuite.experiments.bandit_noise import analysis as noise
    from bsuite.experiments.bandit_scale import analysis as scale
    from bsuite.utils import wrappers

    var = "noise_scale" if kind == "noise" else "reward_scale"
    wrapper = wrappers.RewardNoise if kind == "noise" else wrappers.RewardScale
    rng = np.random.default_rng(3)
    frames, by_scale = [], {}
    for x, skill in zip(bs.SWEEPS[f"bandit_{kind}"][var], (0.9, 0.7, 0.5, 0.3, 0.1), strict=True):
        wrap = lambda env, m, x=x: wrapper(env, x, seed=m)  # noqa: E731
        dfs, rewards = _bandit_runs(rng, range(4), [200] * 4, skill, wrap=wrap)
        frames += [df.assign(**{var: x}) for df in dfs]
        by_scale[x] = rewards
    df = pd.concat(frames)
    want = (noise if kind == "noise" else scale).score(df)
    assert 0.05 < want < 0.95
    got = (bs.bandit_noise_score if kind == "noise" else bs.bandit_scale_score)(by_scale)
    assert got == pytest.approx(want, abs=1e-12)


# ---------------------------------------------------------------------------- DiscountingChain


def test_discounting_chain_score_is_bsuites(bsuite):
    import pandas as pd
    from bsuite.environments import discounting_chain
    from bsuite.experiments.discounting_chain import analysis

    rng = np.random.default_rng(4)
    frames, returns = [], []
    for m, n, skill in [(0, 130, 0.95), (3, 125, 0.9), (7, 60, 0.0)]:
        env = discounting_chain.DiscountingChain(mapping_seed=m)
        best = m % 5

        def act(env, best=best, skill=skill):
            return best if env._timestep == 0 and rng.random() < skill else int(rng.integers(0, 5))

        df, v = _bsuite_log(env, n, act, lambda env, a, ts, ret: ret, mapping_seed=m)
        frames.append(df)
        returns.append(v)
    df = pd.concat(frames)
    want = analysis.score(df)
    assert 0.05 < want < 0.95
    assert bs.discounting_chain_score(returns) == pytest.approx(want, abs=1e-12)
    # by hand: always the bonus chain scores 1, a 1.0 chain every episode 0, 1.09 on average 0.9
    assert bs.discounting_chain_score(np.full(40, 1.1)) == 1.0
    assert bs.discounting_chain_score(np.ones(40)) == 0.0
    assert bs.discounting_chain_score(np.r_[np.full(9, 1.1), 1.0]) == pytest.approx(0.9)


# ------------------------------------------------------------------------------- UmbrellaChain


def test_umbrella_length_score_is_bsuites(bsuite):
    import pandas as pd
    from bsuite.environments import umbrella_chain
    from bsuite.experiments.umbrella_length import analysis

    rng = np.random.default_rng(5)
    frames, by_length = [], {}
    # right umbrella with probability skill + (1 - skill) / 2: average regret 1 - skill
    for length, skill, n in [(1, 0.9, 130), (3, 0.7, 120), (5, 0.3, 120), (8, 0.0, 100)]:
        by_length[length] = []
        for seed in range(2):
            env = umbrella_chain.UmbrellaChain(chain_length=length, n_distractor=20, seed=seed)

            def act(env, skill=skill):
                right = env._timestep == 0 and rng.random() < skill
                return int(env._need_umbrella) if right else int(rng.integers(0, 2))

            df, v = _bsuite_log(env, n + seed, act, lambda env, a, ts, ret: ts.reward, chain_length=length)
            np.testing.assert_array_equal(df.total_regret, np.cumsum(1 - v)[df.episode - 1])
            frames.append(df)
            by_length[length].append(v)
    df = pd.concat(frames)
    want = analysis.score(df)  # runs on current pandas
    assert want == 0.5  # the two most skilful lengths are below the threshold
    assert bs.umbrella_length_score(by_length) == want
    assert bs.umbrella_length_score({1: by_length[1]}) == 1.0 and bs.umbrella_length_score({8: by_length[8]}) == 0.0


def test_umbrella_length_score_by_hand():
    # 30% wrong umbrellas: regret 0.6 per episode, above the 0.5 threshold; 20% wrong: 0.4, below
    wrong30 = np.where(np.arange(100) % 10 < 3, -1.0, 1.0)
    wrong20 = np.where(np.arange(100) % 10 < 2, -1.0, 1.0)
    assert bs.umbrella_length_score({10: wrong30}) == 0.0
    assert bs.umbrella_length_score({10: wrong20}) == 1.0
    assert bs.umbrella_length_score({10: wrong20, 20: wrong30, 30: wrong20}) == pytest.approx(2 / 3)
    # exactly 25% wrong: regret 0.5, not below the threshold
    assert bs.umbrella_length_score({10: np.where(np.arange(100) % 4 == 0, -1.0, 1.0)}) == 0.0


# ------------------------------------------------------------------------------------- DeepSea


def test_deep_sea_score_by_hand():
    """bsuite's definition computed by hand: per size, the first logged episode with fewer than
    90% bad episodes so far (solved), else the last logged episode (unsolved); a size counts when
    solved before episode 2 ** size + 100."""
    b10 = np.r_[np.ones(5), np.zeros(200)]  # 5/6 = 0.83 < 0.9 at episode 6 (logged): solved at 6 < 1124
    b12 = np.r_[np.ones(4000), np.zeros(1100)]  # 4000/e < 0.9 from e = 4445; first logged 5000 >= 4196
    b14 = np.ones(3000)  # never: unsolved, at its last logged episode, 3000
    assert bs.deep_sea_solution(b10) == (6, True, 1)
    assert bs.deep_sea_solution(b12) == (5000, True, 1)
    assert bs.deep_sea_solution(b14) == (3000, False, 1)
    assert bs.deep_sea_score({10: b10, 12: b12, 14: b14}) == pytest.approx(1 / 3)
    assert bs.deep_sea_score({10: b10}) == 1.0 and bs.deep_sea_score({12: b12}) == 0.0
    # 9 of 10 bad is 0.9, not below 0.9: solved at 12 (9/12), the next logged episode
    assert bs.deep_sea_solution(np.r_[np.ones(9), np.zeros(20)]) == (12, True, 1)
    # the search stops at num_episodes: b12 is unsolved within 4000 episodes
    assert bs.deep_sea_solution(b12, num_episodes=4000) == (4000, False, 1)
    # two runs of one size: the earliest episode either run reaches; the size is counted once
    # per run logged there (bsuite's merge), here both
    assert bs.deep_sea_solution([b12[:1000], b10[:100]]) == (6, True, 2)
    assert bs.deep_sea_score({10: [b10, b10], 14: b14}) == pytest.approx(2 / 3)


def _deep_sea_frame(bad_by_size):
    """The rows bsuite's logging writes for deep_sea: episode, total_bad_episodes, size."""
    import pandas as pd

    rows = []
    for size, runs in bad_by_size.items():
        for i, bad in enumerate(runs):
            total = np.cumsum(bad)
            for e in bs.logged_episodes(len(bad)):
                rows.append(
                    dict(bsuite_id=f"deep_sea/{size}/{i}", size=size, episode=e, total_bad_episodes=total[e - 1])
                )
    return pd.DataFrame(rows)


@pytest.mark.filterwarnings("ignore:The inplace keyword:DeprecationWarning")  # pandas on bsuite's code
def test_deep_sea_score_is_bsuites_with_series_append_put_back(bsuite, monkeypatch):
    """bsuite's own deep_sea score, with ``Series.append`` (removed in pandas 2) restored as the
    ``pd.concat`` of the two series that it was."""
    import pandas as pd
    from bsuite.experiments.deep_sea import analysis

    with pytest.raises(AttributeError, match="append"):  # why asrn re-implements it
        analysis.score(_deep_sea_frame({10: [np.ones(20)]}))
    monkeypatch.setattr(pd.Series, "append", lambda self, other: pd.concat([self, other]), raising=False)
    rng = np.random.default_rng(6)
    cases = {  # per size, the runs' bad flags: solved early, solved late, never, two runs
        10: [np.r_[np.ones(30), rng.random(400) < 0.5]],
        12: [np.r_[np.ones(4000), rng.random(1100) < 0.3]],
        14: [np.ones(1500)],
        16: [np.r_[np.ones(250), np.zeros(50)], np.r_[np.ones(40), rng.random(300) < 0.8]],
    }
    for sizes in ([10], [12], [14], [16], [10, 12, 14], [10, 12, 14, 16]):
        sub = {s: cases[s] for s in sizes}
        assert bs.deep_sea_score(sub) == pytest.approx(analysis.score(_deep_sea_frame(sub)), abs=1e-12), sizes
    solution = analysis.find_solution(_deep_sea_frame(cases), merge=False).set_index("size")
    for size, runs in cases.items():
        episode, solved, _ = bs.deep_sea_solution(runs)
        assert (episode, solved) == (solution.episode[size], solution.solved[size])


def test_deep_sea_bad_episodes_are_bsuites_bad_episodes(bsuite):
    """On bsuite's deterministic DeepSea, the flags derived from the returns are bsuite's own
    bad-episode count, episode by episode."""
    from bsuite.environments import deep_sea

    rng = np.random.default_rng(7)
    for size in (10, 20):
        env = deep_sea.DeepSea(size=size, deterministic=True, mapping_seed=42)
        returns, bad = [], []
        for p_right in np.repeat([1.0, 0.99, 0.95, 0.5, 0.0], 8):
            ts, ret, before = env.reset(), 0.0, env.bsuite_info()["total_bad_episodes"]
            while not ts.last():
                right = int(env._action_mapping[env._row, env._column])
                ts = env.step(right if rng.random() < p_right else 1 - right)
                ret += ts.reward
            returns.append(ret)
            bad.append(env.bsuite_info()["total_bad_episodes"] - before)
        (flags,) = bs.deep_sea_bad_episodes(np.asarray(returns))
        np.testing.assert_array_equal(flags, bad)
        assert 0 < sum(bad) < len(bad)
