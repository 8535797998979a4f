"""bsuite's scores (Osband et al. 2020, bsuite 0.3.6) for the suite's bsuite tasks, as functions of
what a training run records per episode.

bsuite scores an agent from the rows its logging wrapper (``bsuite.utils.wrappers.Logging``)
writes: one row after each of the episodes 1, 2, ..., 10, 12, 14, 17, 20, 25, 30, 40, ..., 100,
120, ... (:func:`logged_episodes`), holding running totals since the run began: ``episode``,
``total_return`` (the rewards the agent was given) and the environment's own ``bsuite_info``
(``total_regret`` for catch, bandit and umbrella_length, computed from the environment's rewards
before any noise or scale wrapper; ``total_bad_episodes`` for deep_sea). Each score then reads
those totals at bsuite's episode count ``NUM_EPISODES`` (or at the last logged episode of a
shorter run).

Here a run is given as one value per episode, in the order the episodes ended (a 1-D array), and
several runs of one setting as a sequence of such arrays (they may differ in length) or a 2-D
array, one run per row. What each score needs per episode:

- catch, catch_noise, catch_scale: the episode's return from Catch's own rewards, before any
  noise or scale wrapper (+1 caught, -1 missed); regret ``1 - return``.
- bandit, bandit_noise, bandit_scale: the pulled arm's reward before any noise or scale wrapper
  (0 to 1, one pull per episode); regret ``1 - reward``.
- discounting_chain: the episode's return (bsuite's ``total_return`` is their running sum).
- umbrella_length: the reward of the episode's last step (+1 right umbrella, -1 wrong; the
  episode's return also holds the random rewards of the other steps); regret ``1 - final reward``.
- deep_sea: whether the episode was a bad one (it left the diagonal: bsuite's ``bad_episode``);
  on the deterministic DeepSea that is exactly an episode that missed the treasure, so the
  returns suffice (:func:`deep_sea_bad_episodes`).

Totals are accumulated in episode order with float64 ``cumsum``, as bsuite's ``+=`` does, so they
equal bsuite's logged totals exactly on the same episodes. The tests check each function against
bsuite's own analysis where that runs on current pandas (catch, catch_noise, catch_scale, bandit,
bandit_noise, bandit_scale, discounting_chain, umbrella_length), on rows made by bsuite's own
logging wrapper; deep_sea's analysis calls pandas' removed ``Series.append`` and no longer runs,
so its score is checked against the definition computed by hand, and against bsuite's function
with ``Series.append`` put back as the ``pd.concat`` it was.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "BANDIT_BASE_REGRET",
    "CATCH_BASE_REGRET",
    "DEEP_SEA_FORGIVENESS",
    "DEEP_SEA_THRESH",
    "DISCOUNTING_CHAIN_BASE_REGRET",
    "NUM_EPISODES",
    "SWEEPS",
    "UMBRELLA_REGRET_THRESH",
    "ave_regret_score",
    "bandit_noise_score",
    "bandit_scale_score",
    "bandit_score",
    "catch_noise_score",
    "catch_scale_score",
    "catch_score",
    "deep_sea_bad_episodes",
    "deep_sea_score",
    "deep_sea_solution",
    "discounting_chain_score",
    "logged_episodes",
    "score_by_scaling",
    "umbrella_length_score",
]

# Episodes per run, each experiment's sweep.NUM_EPISODES.
NUM_EPISODES = {
    "bandit": 10_000,
    "bandit_noise": 10_000,
    "bandit_scale": 10_000,
    "catch": 10_000,
    "catch_noise": 10_000,
    "catch_scale": 10_000,
    "deep_sea": 10_000,
    "discounting_chain": 1_000,
    "umbrella_length": 10_000,
}
CATCH_BASE_REGRET = 1.6  # catch/analysis.py BASE_REGRET: a uniformly random paddle's regret per episode
BANDIT_BASE_REGRET = 0.5  # bandit/analysis.py BASE_REGRET: a uniformly random arm's regret per pull
# discounting_chain/analysis.py BASE_REGRET: only the dashed line of its plots; its score is
# 1 - 10 (1.1 - average return), which reaches 0 at a regret of 0.1 per episode.
DISCOUNTING_CHAIN_BASE_REGRET = 0.08
UMBRELLA_REGRET_THRESH = 0.5  # umbrella_length/analysis.py REGRET_THRESH
DEEP_SEA_THRESH = 0.9  # deep_sea/analysis.py find_solution's thresh: fraction of bad episodes
DEEP_SEA_FORGIVENESS = 100.0  # deep_sea/analysis.py score's forgiveness, episodes beyond 2 ** size

# Each experiment's sweep.SETTINGS, the settings its score is defined over.
SWEEPS = {
    "bandit": {"mapping_seed": tuple(range(20))},
    "bandit_noise": {"noise_scale": (0.1, 0.3, 1.0, 3.0, 10.0), "mapping_seed": tuple(range(4))},
    "bandit_scale": {"reward_scale": (0.001, 0.03, 1.0, 30.0, 1000.0), "mapping_seed": tuple(range(4))},
    "catch": {"runs": 20},
    "catch_noise": {"noise_scale": (0.1, 0.3, 1.0, 3.0, 10.0), "runs_per_scale": 4},
    "catch_scale": {"reward_scale": (0.001, 0.03, 1.0, 30.0, 1000.0), "runs_per_scale": 4},
    "deep_sea": {"size": tuple(range(10, 51, 2)), "mapping_seed": 42},
    "discounting_chain": {"mapping_seed": tuple(range(20))},
    "umbrella_length": {
        "chain_length": (*range(1, 11), 12, 14, 17, 20, 25, *range(30, 105, 10)),
        "n_distractor": 20,
    },
}

_LOG_RATIOS = (1.0, 1.2, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)

Runs = np.ndarray | Sequence[Sequence[float]] | Sequence[np.ndarray]


def logged_episodes(n_episodes: int) -> np.ndarray:
    """The episode counts, up to ``n_episodes``, after which bsuite's logging wrapper writes a row.

    Reproduces ``bsuite.utils.wrappers._logarithmic_logging`` (logging by episode, the default of
    ``bsuite.load_and_record``): the whole numbers among ``10 ** k * r`` for ``r`` in 1, 1.2, 1.4,
    1.7, 2, 2.5, 3, 4, ..., 10, computed in floating point as bsuite does.
    """
    if n_episodes < 1:
        return np.zeros(0, dtype=np.int64)
    k = np.arange(int(np.floor(np.log10(n_episodes))) + 1, dtype=np.float64)
    values = (10.0 ** k[:, None] * np.asarray(_LOG_RATIOS)[None, :]).ravel()
    values = values[(values == np.round(values)) & (values <= n_episodes)]
    return np.unique(values.astype(np.int64))


def _as_runs(runs: Runs) -> list[np.ndarray]:
    """One float64 array per run, from a 1-D array (one run), a 2-D array or a sequence of runs."""
    if isinstance(runs, np.ndarray) and runs.ndim == 1:
        out = [runs.astype(np.float64)]
    elif isinstance(runs, np.ndarray) and runs.ndim == 2:
        out = [row.astype(np.float64) for row in runs]
    elif isinstance(runs, np.ndarray):
        raise ValueError(f"runs must be one run (1-D) or one run per row (2-D), not {runs.ndim}-D")
    else:
        items = list(runs)
        if items and np.ndim(items[0]) == 0:  # a plain list of numbers: one run
            items = [items]
        out = [np.asarray(r, dtype=np.float64) for r in items]
    if not out or any(r.ndim != 1 for r in out) or max(r.size for r in out) == 0:
        raise ValueError("need at least one run with at least one episode, each run a 1-D sequence")
    return out


def _totals_at_end(runs: Runs, num_episodes: int) -> tuple[int, np.ndarray]:
    """bsuite's reading of the totals: ``n_eps = min(last logged episode of any run, num_episodes)``
    and the running total at episode ``n_eps`` of each run logged there (shorter runs have no row
    at ``n_eps`` and drop out of the mean, as in bsuite)."""
    runs = _as_runs(runs)
    n_eps = min(int(logged_episodes(max(r.size for r in runs))[-1]), int(num_episodes))
    logged = n_eps in set(logged_episodes(n_eps).tolist())
    totals = [np.cumsum(r)[n_eps - 1] for r in runs if logged and r.size >= n_eps]
    return n_eps, np.asarray(totals, dtype=np.float64)


def ave_regret_score(regrets: Runs, baseline_regret: float, num_episodes: int) -> float:
    """bsuite's ``bsuite.utils.plotting.ave_regret_score``: the mean over runs of the total regret
    at ``n_eps`` episodes, per episode, scored ``(baseline - regret) / baseline`` clipped to [0, 1].

    Args:
        regrets: each episode's regret, per run (see the module docstring).
        baseline_regret: the regret per episode that scores 0.
        num_episodes: the experiment's ``NUM_EPISODES``; longer runs are read there.

    Returns NaN, as bsuite does, when no run has a row at ``n_eps`` (a ``num_episodes`` below the
    runs' length that is not itself a logged count).
    """
    n_eps, totals = _totals_at_end(regrets, num_episodes)
    mean_regret = totals.mean() / n_eps if totals.size else np.nan
    return float(np.clip((baseline_regret - mean_regret) / baseline_regret, 0.0, 1.0))


def score_by_scaling(scores: Sequence[float]) -> float:
    """bsuite's ``bsuite.utils.plotting.score_by_scaling`` given the score of each scale: the mean
    of ``clip(mean, 0, 1)`` and ``clip(mean - std, 0, 1)`` over the scales (std with ddof 0)."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 1 or scores.size == 0:
        raise ValueError("need one score per scale, at least one")
    mean_score = np.clip(np.mean(scores), 0.0, 1.0)
    lcb_score = np.clip(np.mean(scores) - np.std(scores), 0.0, 1.0)
    return float(0.5 * (mean_score + lcb_score))


def catch_score(returns: Runs, num_episodes: int = NUM_EPISODES["catch"]) -> float:
    """bsuite's ``bsuite.experiments.catch.analysis.score``: :func:`ave_regret_score` with regret
    ``1 - return`` per episode and baseline 1.6, at 10,000 episodes.

    Args:
        returns: each episode's return from Catch's own rewards (+1 or -1), per run; with bsuite's
            noise or scale wrappers, the return before them.
        num_episodes: the episode count the score is read at (bsuite's, 10,000).
    """
    regrets = [1.0 - r for r in _as_runs(returns)]
    return ave_regret_score(regrets, CATCH_BASE_REGRET, num_episodes)


def bandit_score(rewards: Runs, num_episodes: int = NUM_EPISODES["bandit"]) -> float:
    """bsuite's ``bsuite.experiments.bandit.analysis.score``: :func:`ave_regret_score` with regret
    ``1 - reward`` per pull (one pull per episode) and baseline 0.5, at 10,000 episodes.

    Args:
        rewards: each pull's reward from the bandit's own arms (0 to 1), per run; with bsuite's
            noise or scale wrappers, the reward before them.
        num_episodes: the episode count the score is read at (bsuite's, 10,000).
    """
    regrets = [1.0 - r for r in _as_runs(rewards)]
    return ave_regret_score(regrets, BANDIT_BASE_REGRET, num_episodes)


def _by_scale(runs_by_scale: Mapping[float, Runs], score) -> float:
    if not runs_by_scale:
        raise ValueError("need the runs of at least one scale")
    return score_by_scaling([score(runs) for _, runs in sorted(runs_by_scale.items())])


def catch_noise_score(returns_by_noise_scale: Mapping[float, Runs]) -> float:
    """bsuite's ``bsuite.experiments.catch_noise.analysis.score``: :func:`score_by_scaling` over the
    noise scales of :func:`catch_score` of each scale's runs. The returns are Catch's own, before
    the noise (bsuite reads Catch's ``total_regret``, which the noise wrapper leaves alone).

    bsuite's sweep has the scales 0.1, 0.3, 1, 3 and 10 with 4 runs each; with other scales the
    number is this definition applied to them, not bsuite's catch_noise score.
    """
    return _by_scale(returns_by_noise_scale, catch_score)


def catch_scale_score(returns_by_reward_scale: Mapping[float, Runs]) -> float:
    """bsuite's ``bsuite.experiments.catch_scale.analysis.score``: as :func:`catch_noise_score`,
    over the reward scales (bsuite's: 0.001, 0.03, 1, 30, 1000), with Catch's unscaled returns."""
    return _by_scale(returns_by_reward_scale, catch_score)


def bandit_noise_score(rewards_by_noise_scale: Mapping[float, Runs]) -> float:
    """bsuite's ``bsuite.experiments.bandit_noise.analysis.score``: :func:`score_by_scaling` over
    the noise scales of :func:`bandit_score` of each scale's runs, with the arms' rewards before
    the noise (bsuite's sweep: scales 0.1, 0.3, 1, 3, 10, mapping seeds 0-3 each)."""
    return _by_scale(rewards_by_noise_scale, bandit_score)


def bandit_scale_score(rewards_by_reward_scale: Mapping[float, Runs]) -> float:
    """bsuite's ``bsuite.experiments.bandit_scale.analysis.score``: as :func:`bandit_noise_score`,
    over the reward scales (bsuite's: 0.001, 0.03, 1, 30, 1000), with the unscaled rewards."""
    return _by_scale(rewards_by_reward_scale, bandit_score)


def discounting_chain_score(returns: Runs, num_episodes: int = NUM_EPISODES["discounting_chain"]) -> float:
    """bsuite's ``bsuite.experiments.discounting_chain.analysis.score``: the mean over runs of the
    total return at ``n_eps`` episodes (1,000 in bsuite), per episode, scored
    ``clip(1 - 10 (1.1 - average return), 0, 1)``: 1 for always taking the bonus chain (1.1 per
    episode), 0 at 1.0 per episode or less.

    Args:
        returns: each episode's return, per run (bsuite's ``total_return`` is their running sum).
        num_episodes: the episode count the score is read at (bsuite's, 1,000).
    """
    n_eps, totals = _totals_at_end(returns, num_episodes)
    ave_return = totals.mean() / n_eps if totals.size else np.nan
    return float(np.clip(1.0 - 10.0 * (1.1 - ave_return), 0.0, 1.0))


def umbrella_length_score(
    final_rewards_by_chain_length: Mapping[int, Runs], num_episodes: int = NUM_EPISODES["umbrella_length"]
) -> float:
    """bsuite's ``bsuite.experiments.umbrella_length.analysis.score`` (``score_by_group`` over
    ``chain_length``): per chain length, the mean over its runs of the total regret at ``n_eps``
    episodes, per episode; the score is the fraction of chain lengths where that is below 0.5.

    For the suite's single UmbrellaChain the score of one chain length is 1 or 0: whether the
    average regret is below 0.5, i.e. the umbrella is right in more than 75% of the episodes.
    bsuite's sweep has 23 chain lengths from 1 to 100, with 20 distractor bits.

    Args:
        final_rewards_by_chain_length: per chain length, each episode's last reward (+1 or -1),
            per run; regret ``1 - final reward`` (bsuite adds 2 per wrong umbrella).
        num_episodes: the episode count the score is read at (bsuite's, 10,000).
    """
    if not final_rewards_by_chain_length:
        raise ValueError("need the runs of at least one chain length")
    regrets = []
    for _, runs in sorted(final_rewards_by_chain_length.items()):
        n_eps, totals = _totals_at_end([1.0 - r for r in _as_runs(runs)], num_episodes)
        regrets.append(totals.mean() / n_eps if totals.size else np.nan)
    return float(np.mean(np.asarray(regrets) < UMBRELLA_REGRET_THRESH))


def deep_sea_bad_episodes(returns: Runs, unscaled_move_cost: float = 0.01) -> list[np.ndarray]:
    """Each episode's bad flag of the deterministic DeepSea, from its return.

    An episode is bad when the agent moves left from the diagonal (row == column). Reaching the
    treasure takes a right move in every row, so on the deterministic DeepSea an episode is bad
    exactly when it missed the treasure: its return is ``1 - unscaled_move_cost`` with the
    treasure and at most 0 without it (the move cost only subtracts). Not valid for the stochastic
    DeepSea, nor under reward noise or scale wrappers.
    """
    threshold = 0.5 * (1.0 - unscaled_move_cost)
    return [(r < threshold).astype(np.float64) for r in _as_runs(returns)]


def deep_sea_solution(
    bad_episodes: Runs, num_episodes: int = NUM_EPISODES["deep_sea"], thresh: float = DEEP_SEA_THRESH
) -> tuple[int, bool, int]:
    """``bsuite.experiments.deep_sea.analysis.find_solution`` for one size: the first logged
    episode (up to ``num_episodes``) at which the fraction of bad episodes so far is below
    ``thresh`` in any of the runs, else the last logged episode of any run.

    bsuite's function no longer runs on current pandas (it calls the removed ``Series.append``);
    this follows its definition.

    Returns:
        ``(episode, solved, weight)``: ``weight`` is the number of runs with a row at that episode,
        which is how often bsuite's ``merge`` repeats the size in the mean of :func:`deep_sea_score`
        (1 with bsuite's sweep, one run per size).
    """
    runs = _as_runs(bad_episodes)
    first, last = None, 0
    for r in runs:
        episodes = logged_episodes(min(r.size, int(num_episodes)))
        if episodes.size == 0:
            continue
        last = max(last, int(episodes[-1]))
        below = episodes[np.cumsum(r)[episodes - 1] / episodes < thresh]
        if below.size:
            first = int(below[0]) if first is None else min(first, int(below[0]))
    if last == 0:
        raise ValueError("no run has a logged episode within num_episodes")
    episode = last if first is None else first
    weight = sum(1 for r in runs if r.size >= episode)  # every run logs at the same counts
    return episode, first is not None, weight


def deep_sea_score(
    bad_episodes_by_size: Mapping[int, Runs],
    num_episodes: int = NUM_EPISODES["deep_sea"],
    forgiveness: float = DEEP_SEA_FORGIVENESS,
) -> float:
    """bsuite's ``bsuite.experiments.deep_sea.analysis.score``: the fraction of sizes ``N`` solved
    (:func:`deep_sea_solution`: fewer than 90% bad episodes so far at a logged episode) before
    episode ``2 ** N + forgiveness``, the time a dithering agent needs.

    bsuite's analysis no longer runs on current pandas (``find_solution`` calls the removed
    ``Series.append``); this re-implements its definition. With
    more than one run of a size, bsuite's merge counts the size once per run logged at the found
    episode; that weighting is kept.

    Args:
        bad_episodes_by_size: per size, each episode's bad flag (1 bad, 0 not), per run; see
            :func:`deep_sea_bad_episodes` for the deterministic DeepSea.
        num_episodes: the episode count the search stops at (bsuite's, 10,000).
        forgiveness: episodes allowed beyond ``2 ** size`` (bsuite's, 100).
    """
    if not bad_episodes_by_size:
        raise ValueError("need the runs of at least one size")
    beat, weights = [], []
    for size, runs in sorted(bad_episodes_by_size.items()):
        episode, solved, weight = deep_sea_solution(runs, num_episodes)
        beat.append(solved and episode < 2**size + forgiveness)
        weights.append(weight)
    return float(np.average(beat, weights=weights))
