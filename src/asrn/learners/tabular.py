"""The tabular Q-learner of the paper's bandit experiments, with optional per-agent ASRN.

It plays the two-armed bandit of the paper (:class:`asrn.envs.bandit.BanditArms`) or a k-armed
one, fixed or changing (:class:`asrn.envs.karmed.KArms`); with two arms both
give the same numbers.

Two forms with one semantics:

- :class:`TabularQAgent`: one agent, one pull per Python call: the plain reference learner, a
  straightforward per-step implementation kept as the yardstick for faster simulators;
- :func:`run_tabular`: many independent agents stepped together with numpy.

With one agent and the same seed both draw the same random numbers in the same order and give
identical records.

Each pull:

0. a reboot (only with a ``periodic`` ASRN, when its procedure starts over at this pull's reward,
   :func:`asrn.learners.reboot.reboot_due`): epsilon back to its start (``reboot_epsilon``) and
   alpha times ``reboot_alpha`` (the "rebooted" ASRN of the follow-up paper, Noulawe Tchamanbe and
   Melatagia Yonta, 2021);
1. if ``epsilon > epsilon_min``: ``epsilon <- epsilon * epsilon_decay``; with probability
   ``epsilon`` an arm uniformly at random, else greedy: the highest Q, a tie to the lowest index
   (two arms: right iff ``Q_right > Q_left``, a tie goes left);
2. the arm pays a reward ``r``;
3. ``v = |alpha * delta|`` with ``delta = r + gamma * B - Q(a)`` from the raw reward, where the
   bootstrap ``B`` is ``Q(a)`` itself (``bootstrap="self"``, the reference program) or
   ``max_a' Q(a')`` (``"max"``, the paper's eq. 5);
4. ASRN (when on) turns ``r`` into ``r'`` given ``v``; ``Q(a) <- Q(a) + alpha (r' + gamma B - Q(a))``.

Recorded per pull: the raw reward, the greedy choice *before* the update (whatever exploration
did: ``greedy``, and ``prefers_right`` for arm 1), the currently best arm (``best_arm``), the loss
``|Q_new - Q_old|`` of the update made, and optionally Q after it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_finite_outcome, check_int, check_memory, check_real
from asrn.envs.bandit import FIG2, RIGHT, BanditArms, VectorBandit
from asrn.envs.karmed import KArms, as_karms
from asrn.learners.reboot import reboot_due, reboot_learner
from asrn.scheme import ASRN, ASRNBatch, ASRNConfig

BOOTSTRAPS = ("self", "max")
INITS = ("optimal", "zeros", "random")
RECORDS = ("reward", "prefers_right", "loss", "q", "greedy", "best_arm")


@dataclass(frozen=True)
class TabularConfig:
    """Hyper-parameters of the tabular Q-learner. Defaults: the reference program's fig 2 run."""

    alpha: float = FIG2.alpha
    """Learning rate, in (0, 1]."""
    gamma: float = FIG2.gamma
    """Discount, in [0, 1)."""
    epsilon: float = FIG2.epsilon
    """Initial exploration rate, in [0, 1]; decayed before every pull."""
    epsilon_decay: float = FIG2.epsilon_decay
    """Factor ``d`` applied to epsilon before every pull, in [0, 1]."""
    bootstrap: str = "self"
    """``"self"``: bootstrap from the pulled arm (reference program, fixed point mu_a/(1-gamma));
    ``"max"``: from the best arm (the paper's eq. 5)."""
    init: str = "optimal"
    """``"optimal"``: the fixed point of the update (a trained agent); ``"zeros"``; ``"random"``:
    Normal(0, ``init_scale``^2) per arm."""
    init_scale: float = 1.0
    """Standard deviation of the ``"random"`` initialisation."""
    epsilon_min: float = 0.0
    """Floor of the decay: epsilon is decayed only while ``epsilon > epsilon_min`` (the follow-up's
    0.01; with 0, the reference, it decays at every pull)."""
    reboot_epsilon: bool = False
    """At each reboot of a periodic ASRN: epsilon back to its start ``epsilon``."""
    reboot_alpha: float = 1.0
    """At each reboot of a periodic ASRN: alpha multiplied by this factor, in (0, 1] (the follow-up's
    stepwise decay: 0.5). Reboots need ``refit="periodic"``; with any other scheme they never happen."""

    def __post_init__(self) -> None:
        check_real("alpha", self.alpha, low=0.0, high=1.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0, high_open=True)
        check_real("epsilon", self.epsilon, low=0.0, high=1.0)
        check_real("epsilon_decay", self.epsilon_decay, low=0.0, high=1.0)
        check_choice("bootstrap", self.bootstrap, BOOTSTRAPS)
        check_choice("init", self.init, INITS)
        check_real("init_scale", self.init_scale, low=0.0)
        check_real("epsilon_min", self.epsilon_min, low=0.0, high=1.0)
        if not isinstance(self.reboot_epsilon, (bool, np.bool_)):
            raise ValueError(f"reboot_epsilon must be True or False, got {self.reboot_epsilon!r}")
        check_real("reboot_alpha", self.reboot_alpha, low=0.0, high=1.0, low_open=True)

    @property
    def reboots(self) -> bool:
        """Whether a reboot changes anything (epsilon reset, or alpha scaled)."""
        return bool(self.reboot_epsilon) or self.reboot_alpha != 1.0


def optimal_q(config: TabularConfig, arms: BanditArms | KArms) -> np.ndarray:
    """The fixed point of the update for the (first) true arm means: the Q of a trained agent."""
    mu = np.asarray(arms.mu, dtype=np.float64)
    if config.bootstrap == "self":
        return mu / (1.0 - config.gamma)
    return mu + config.gamma * mu.max() / (1.0 - config.gamma)


def initial_q(config: TabularConfig, arms: BanditArms | KArms, n_agents: int, rng: np.random.Generator) -> np.ndarray:
    """Initial Q-tables, shape ``(n_agents, k)``."""
    k = len(arms.mu)
    if config.init == "optimal":
        return np.tile(optimal_q(config, arms), (n_agents, 1))
    if config.init == "zeros":
        return np.zeros((n_agents, k))
    return config.init_scale * rng.standard_normal((n_agents, k))


def spawn_streams(seed: int | np.random.SeedSequence) -> tuple[np.random.Generator, ...]:
    """Independent generators for the env, the agent (init and exploration) and the noise."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(check_int("seed", seed))
    return tuple(np.random.default_rng(s) for s in ss.spawn(3))


@dataclass
class TabularRun:
    """Per-pull records of a run, each of shape ``(n_pulls, n_agents)`` (``q``: ``(..., k)``).

    A record not asked for is ``None``. ``q_final`` (``(n_agents, 2)``) is always kept.
    """

    reward: np.ndarray | None
    prefers_right: np.ndarray | None
    loss: np.ndarray | None
    q: np.ndarray | None
    q_final: np.ndarray
    greedy: np.ndarray | None = None
    best_arm: np.ndarray | None = None

    @property
    def final_prefers_right(self) -> np.ndarray:
        """Greedy preference after the last pull, per agent."""
        return self.q_final[:, RIGHT] > self.q_final[:, 0]


def _allocate(record: tuple[str, ...], n_pulls: int, n_agents: int, k: int) -> dict[str, Any]:
    out: dict[str, Any] = {name: None for name in RECORDS}
    dtypes = {"prefers_right": bool, "greedy": np.int64, "best_arm": np.int64}
    for name in record:
        check_choice("record", name, RECORDS)
        shape = (n_pulls, n_agents, k) if name == "q" else (n_pulls, n_agents)
        out[name] = np.empty(shape, dtype=dtypes.get(name, np.float64))
    return out


def _memory_needed(n_agents: int, n_pulls: int, k: int, record: tuple[str, ...], asrn: ASRNConfig | None) -> float:
    """Bytes :func:`run_tabular` allocates, estimated before anything is (a user sets the sizes):
    the records, the agents' state and each pull's temporaries, and ASRN's buffers and fit."""
    n = float(n_agents)
    sizes = {"prefers_right": 1, "q": 8 * k}
    records = sum(n_pulls * n * sizes.get(name, 8) for name in set(record) if name in RECORDS)
    state = n * 8 * (3 * k + 16)
    scheme = 0.0
    if asrn is not None:
        capacity = asrn.window_size if asrn.refit == "window" else asrn.calibration
        per_bin = 17 * asrn.n_bins if asrn.binning == "uniform" else 0
        scheme = n * capacity * (16 + 64 + per_bin)
    return records + state + scheme


def run_tabular(
    config: TabularConfig,
    arms: BanditArms | KArms,
    n_agents: int,
    n_pulls: int,
    seed: int | np.random.SeedSequence = 0,
    asrn: ASRNConfig | None = None,
    record: tuple[str, ...] = ("reward", "prefers_right", "loss"),
    on_pull: Callable[[int], None] | None = None,
) -> TabularRun:
    """Run ``n_agents`` independent tabular agents for ``n_pulls`` pulls each.

    ``asrn=None`` runs plain Q-learning; otherwise every agent owns an ASRN instance with the
    given config (calibrated on its own first ``calibration`` pulls). ``on_pull(t)``, when
    given, is called after each pull with the pulls done so far (a progress bar's hook).
    """
    n_agents = check_int("n_agents", n_agents, minimum=1)
    n_pulls = check_int("n_pulls", n_pulls, minimum=1)
    k = as_karms(arms).k
    check_memory(
        _memory_needed(n_agents, n_pulls, k, tuple(record), asrn),
        f"a run of {n_agents} agents x {n_pulls} pulls (record={tuple(record)!r})",
    )
    out = _allocate(tuple(record), n_pulls, n_agents, k)
    env_rng, agent_rng, noise_rng = spawn_streams(seed)
    bandit = VectorBandit(n_agents, arms, env_rng)
    q = initial_q(config, arms, n_agents, agent_rng)
    scheme = None if asrn is None else ASRNBatch(n_agents, asrn, noise_rng)
    rows = np.arange(n_agents)
    eps = config.epsilon
    alpha, gamma = config.alpha, config.gamma
    for t in range(n_pulls):
        if scheme is not None and reboot_due(scheme):
            eps, alpha = reboot_learner(config, eps, alpha)
        if eps > config.epsilon_min:
            eps *= config.epsilon_decay
        explore = agent_rng.random(n_agents) < eps
        random_arm = agent_rng.integers(0, k, n_agents)
        greedy = np.argmax(q, axis=1)
        if out["best_arm"] is not None:
            out["best_arm"][t] = bandit.best_arm()
        arm = np.where(explore, random_arm, greedy)
        r = bandit.pull(arm)
        q_a = q[rows, arm]
        boot = q_a if config.bootstrap == "self" else q.max(axis=1)
        target_rest = gamma * boot - q_a
        r_used = r if scheme is None else scheme(np.abs(alpha * (r + target_rest)), r)
        step = alpha * (r_used + target_rest)
        q[rows, arm] = q_a + step
        for name, value in (("reward", r), ("prefers_right", greedy == RIGHT), ("greedy", greedy), ("q", q)):
            if out[name] is not None:
                out[name][t] = value
        if out["loss"] is not None:
            out["loss"][t] = np.abs(step)
        if on_pull is not None:
            on_pull(t + 1)
    check_finite_outcome("run_tabular", q, out["loss"], asrn=asrn is not None)
    return TabularRun(q_final=q, **out)


class TabularQAgent:
    """One tabular Q-learner playing a bandit, one pull per call: the plain reference learner.

    >>> from asrn.envs.bandit import BanditArms
    >>> agent = TabularQAgent(TabularConfig(), BanditArms(), seed=0)
    >>> record = agent.pull()
    >>> sorted(record)
    ['alpha', 'arm', 'epsilon', 'greedy', 'learned', 'loss', 'prefers_right', 'q', 'reboot', 'reward']
    """

    def __init__(
        self,
        config: TabularConfig,
        arms: BanditArms | KArms,
        seed: int | np.random.SeedSequence = 0,
        asrn: ASRNConfig | None = None,
    ):
        self.config = config
        self.arms = arms
        self.env_rng, self.agent_rng, noise_rng = spawn_streams(seed)
        self.q = initial_q(config, arms, 1, self.agent_rng)[0]
        self.epsilon = config.epsilon
        self.alpha = config.alpha
        """The learning rate now (``reboot_alpha`` scales it at each reboot)."""
        self.learned = float("nan")
        """The reward the last update learned from (ASRN's, when on)."""
        self.asrn = None if asrn is None else ASRN(asrn, noise_rng)
        spec = as_karms(arms)
        self._k = spec.k
        # Fixed arms draw directly (the per-step yardstick stays lean); changing ones go through
        # the vector bandit, which draws the same numbers.
        self._bandit = VectorBandit(1, spec, self.env_rng) if spec.changing else None
        self._mu = list(spec.mu)
        self._sigma = list(spec.sigma)

    def greedy(self) -> int:
        """The greedy arm: the highest Q, a tie to the lowest index."""
        return int(self.q[1] > self.q[0]) if self._k == 2 else int(np.argmax(self.q))

    def reboot(self) -> bool:
        """At a pull whose reward starts the scheme's procedure over (a reboot), apply the learner's
        reboot actions; return whether it was one. Called by :meth:`pull` before acting."""
        if self.asrn is None or not reboot_due(self.asrn):
            return False
        self.epsilon, self.alpha = reboot_learner(self.config, self.epsilon, self.alpha)
        return True

    def act(self) -> int:
        if self.epsilon > self.config.epsilon_min:
            self.epsilon *= self.config.epsilon_decay
        explore = self.agent_rng.random() < self.epsilon
        random_arm = int(self.agent_rng.integers(0, self._k))
        return random_arm if explore else self.greedy()

    def draw(self, arm: int) -> float:
        """The reward of pulling ``arm`` (then the arms switch or drift, if they do)."""
        if self._bandit is not None:
            return float(self._bandit.pull(np.array([arm]))[0])
        return self._mu[arm] + self._sigma[arm] * float(self.env_rng.standard_normal(1)[0])

    def update(self, arm: int, reward: float) -> float:
        """Learn from one reward; return the loss ``|Q_new - Q_old|`` of the update made."""
        alpha, gamma = self.alpha, self.config.gamma
        q_a = float(self.q[arm])
        boot = q_a if self.config.bootstrap == "self" else float(max(self.q))
        rest = gamma * boot - q_a
        if self.asrn is not None:
            reward = self.asrn(abs(alpha * (reward + rest)), reward)
        self.learned = reward
        step = alpha * (reward + rest)
        self.q[arm] = q_a + step
        return abs(step)

    def pull(self) -> dict[str, Any]:
        """One pull: reboot (if due), act, draw the reward, update. Returns the pull's records, with
        the ``epsilon`` and ``alpha`` the pull used, the reward learned from (``learned``: the raw one,
        or ASRN's) and whether it was a reboot."""
        rebooted = self.reboot()
        greedy = self.greedy()
        arm = self.act()
        reward = self.draw(arm)
        eps, alpha = self.epsilon, self.alpha
        loss = self.update(arm, reward)
        record = {"arm": arm, "reward": reward, "prefers_right": greedy == RIGHT, "loss": loss, "learned": self.learned}
        return {**record, "greedy": greedy, "q": self.q.copy(), "epsilon": eps, "alpha": alpha, "reboot": rebooted}
