"""The k-armed Gaussian bandit, fixed or changing, as a Gymnasium env and in vectorised form.

Arm ``a`` pays ``Normal(mu_a, sigma_a^2)``. Two kinds of change, which combine:

- *switches*: at given pulls the arms' ``mu`` and ``sigma`` are replaced (piecewise-constant
  arms; a switch at pull ``p`` holds from the ``p``-th pull on, counted from 0);
- *drift*: after each pull's reward is drawn, every arm's mean takes a random-walk step
  ``Normal(0, drift^2)``, in arm order (Sutton and Barto, exercise 2.5, use ``drift = 0.01``).

With two arms and no change, :class:`KArms` is :class:`asrn.envs.bandit.BanditArms` (left = 0,
right = 1), and every form draws the same numbers as the two-armed one.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from asrn._validate import check_int, check_memory, check_real

DRIFT_STEP = 0.01
"""The random-walk step of the drifting-means scenario (Sutton and Barto, exercise 2.5)."""

DRAW_BOUND = 20.0
"""Arms must keep ``|mu| + DRAW_BOUND * sigma`` inside the float range, so that no reward drawn
overflows to infinity: a standard normal draw stays below 14 in magnitude in both generators
(numpy's and the compiled simulator's ziggurat tails start from a uniform of at least 2**-53)."""

FLOAT_MAX = sys.float_info.max


def check_arm(mu_name: str, mu: float, sigma_name: str, sigma: float) -> None:
    """Refuse an arm ``Normal(mu, sigma^2)`` whose draws can overflow the float range (inf rewards),
    naming ``sigma_name`` and the largest sigma accepted with this ``mu``."""
    bound = (FLOAT_MAX - abs(mu)) / DRAW_BOUND
    if sigma > bound:
        raise ValueError(
            f"{sigma_name} must be <= {bound:.4g} with {mu_name} = {mu:g} (|mu| + {DRAW_BOUND:g} sigma inside "
            f"the float range, {FLOAT_MAX:.4g}, so that no draw overflows to inf), got {sigma!r}"
        )


def _vector(name: str, values: Any, low: float = -np.inf) -> tuple[float, ...]:
    if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a sequence of numbers, one per arm, got {_describe(values)}")
    out = tuple(
        check_real(f"{name}[{i}]", float(x) if isinstance(x, np.floating) else x, low=low) for i, x in enumerate(values)
    )
    if len(out) < 2:
        raise ValueError(f"{name} must hold at least 2 arms, got {len(out)}")
    return out


def _check_arms(prefix: str, mu: tuple[float, ...], sigma: tuple[float, ...]) -> None:
    if len(mu) != len(sigma):
        raise ValueError(f"{prefix}mu and sigma must have one length, got {len(mu)} and {len(sigma)}")
    for i, (m, s) in enumerate(zip(mu, sigma, strict=True)):
        check_arm(f"{prefix}mu[{i}]", m, f"{prefix}sigma[{i}]", s)


def _describe(value: Any) -> str:
    """What a malformed value is, in a few words: ``a tuple of 2``, ``int``."""
    if isinstance(value, (str, bytes)):
        return type(value).__name__
    if isinstance(value, Sequence):
        return f"a {type(value).__name__} of {len(value)}"
    return type(value).__name__


SWITCH_SHAPE = "a Switch, a mapping {pull, mu, sigma} or a (pull, mu, sigma) triple"
"""What one entry of ``switches`` may be."""


@dataclass(frozen=True)
class Switch:
    """From pull ``pull`` on (counted from 0), the arms pay ``Normal(mu_a, sigma_a^2)``."""

    pull: int
    mu: tuple[float, ...]
    sigma: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "pull", check_int("switch pull", self.pull, minimum=1))
        object.__setattr__(self, "mu", _vector("switch mu", self.mu))
        object.__setattr__(self, "sigma", _vector("switch sigma", self.sigma, low=0.0))
        _check_arms("switch ", self.mu, self.sigma)

    @classmethod
    def make(cls, value: Any, name: str = "switch") -> Switch:
        """A switch from a :class:`Switch`, a mapping ``{pull, mu, sigma}`` or a triple; anything
        else is refused naming ``name`` and the shapes accepted."""
        if isinstance(value, Switch):
            return value
        if isinstance(value, Mapping):
            keys = ("pull", "mu", "sigma")
            for key in keys:
                if key not in value:
                    raise ValueError(f"{name}: missing {key!r} (a switch is {SWITCH_SHAPE})")
            for key in value:
                if key not in keys:
                    raise ValueError(f"{name}: unknown key {key!r} (a switch is {SWITCH_SHAPE})")
            return cls(value["pull"], value["mu"], value["sigma"])
        if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 3:
            raise ValueError(f"{name} must be {SWITCH_SHAPE}, got {_describe(value)}")
        pull, mu, sigma = value
        return cls(pull, mu, sigma)


@dataclass(frozen=True)
class KArms:
    """The arms of a k-armed bandit (k >= 2): means, standard deviations, and how they change.

    >>> KArms(mu=(0.0, 0.0, 1.0), sigma=(0.0, 0.5, 10.0)).k
    3
    """

    mu: tuple[float, ...]
    sigma: tuple[float, ...]
    switches: tuple[Switch, ...] = field(default=())
    """Switches in increasing order of pull, each with ``k`` arms."""
    drift: float = 0.0
    """Standard deviation of each arm mean's step after every pull (0: no drift)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", _vector("mu", self.mu))
        object.__setattr__(self, "sigma", _vector("sigma", self.sigma, low=0.0))
        _check_arms("", self.mu, self.sigma)
        if isinstance(self.switches, (str, bytes, Mapping)) or not isinstance(self.switches, (Sequence, np.ndarray)):
            raise ValueError(f"switches must be a sequence of switches, got {_describe(self.switches)}")
        switches = tuple(Switch.make(s, f"switches[{i}]") for i, s in enumerate(self.switches))
        object.__setattr__(self, "switches", switches)
        object.__setattr__(self, "drift", check_real("drift", self.drift, low=0.0))
        pulls = [s.pull for s in switches]
        if pulls != sorted(set(pulls)):
            raise ValueError(f"switch pulls must be strictly increasing, got {pulls}")
        if any(len(s.mu) != self.k for s in switches):
            raise ValueError(f"every switch must give {self.k} arms")

    @property
    def k(self) -> int:
        return len(self.mu)

    @property
    def changing(self) -> bool:
        return bool(self.switches) or self.drift > 0.0

    def pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(starts, mu, sigma)``: the first pull of each piece ``(pieces,)`` and its arms ``(pieces, k)``."""
        starts = np.array([0] + [s.pull for s in self.switches], dtype=np.int64)
        mu = np.array([self.mu] + [s.mu for s in self.switches], dtype=np.float64)
        sigma = np.array([self.sigma] + [s.sigma for s in self.switches], dtype=np.float64)
        return starts, mu, sigma


def as_karms(arms: Any) -> KArms:
    """``arms`` as :class:`KArms`: a :class:`KArms` itself, or a two-armed ``BanditArms``."""
    if isinstance(arms, KArms):
        return arms
    mu, sigma = getattr(arms, "mu", None), getattr(arms, "sigma", None)
    if mu is None or sigma is None:
        raise ValueError(f"arms must be a KArms or a BanditArms, got {arms!r}")
    return KArms(tuple(float(x) for x in mu), tuple(float(x) for x in sigma))


class _Arms:
    """The current arms of ``n`` independent copies: piece lookup and drift, shared by both forms."""

    def __init__(self, arms: KArms, n: int):
        self.spec = arms
        self.starts, self._mu, self._sigma = arms.pieces()
        self.reset(n)

    def reset(self, n: int) -> None:
        self.pulls = 0
        self.piece = 0
        self.mu = np.tile(self._mu[0], (n, 1))
        self.sigma = self._sigma[0]

    def draw(self, actions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Rewards of one pull per copy, then the switch or drift that follows it."""
        rows = np.arange(actions.shape[0])
        reward = self.mu[rows, actions] + self.sigma[actions] * rng.standard_normal(actions.shape[0])
        self.pulls += 1
        if self.spec.drift > 0.0:
            self.mu += self.spec.drift * rng.standard_normal(self.mu.shape)
        if self.piece + 1 < len(self.starts) and self.pulls == self.starts[self.piece + 1]:
            self.piece += 1
            self.mu[:] = self._mu[self.piece]
            self.sigma = self._sigma[self.piece]
        return reward

    def best_arm(self) -> np.ndarray:
        """Per copy: the arm with the highest current mean (ties to the lowest index)."""
        return np.argmax(self.mu, axis=1)


class KArmedBanditEnv(gym.Env[np.int64, np.int64]):
    """A single-state bandit with ``k`` Gaussian arms, optionally changing over the pulls.

    ## Description
    The k-armed Gaussian bandit of the studies beyond the paper's limits: boring areas are low-variance arms, the
    interesting area a high-variance arm with a higher mean. Beyond the paper, the arms may switch
    at given pulls, and their means may drift as random walks.

    ## Action Space
    ``Discrete(k)``: the arm to pull.

    ## Observation Space
    ``Discrete(1)``: there is one state, always observed as 0.

    ## Rewards
    Pulling arm ``a`` pays a draw of ``Normal(mu_a, sigma_a^2)`` from the env's own generator, with
    the arms of the current piece (and drifted means: after each reward every mean moves by
    ``Normal(0, drift^2)``, drawn from the same generator, in arm order).

    ## Starting State
    The arms of the first piece, the pull counter at 0 (``reset`` undoes switches and drift).

    ## Episode End
    Never terminates; truncated after ``max_pulls`` pulls when that is set (default: never).

    ## Arguments
    ``mu``, ``sigma`` (sequences of ``k >= 2``), ``switches`` (a sequence of :class:`Switch`, of
    ``{"pull", "mu", "sigma"}`` mappings or of ``(pull, mu, sigma)`` triples), ``drift`` and
    ``max_pulls``. Registered as ``asrn/KArmedBandit-v0`` (default: one interesting arm
    ``mu 1, sigma 10`` after three boring ones, ``sigma`` 0, 0.25, 0.5):
    ``gym.make("asrn/KArmedBandit-v0", mu=[0, 1, 0.5], sigma=[0, 10, 1])``.
    The ``info`` of a step holds the pulled arm's mean and the currently best arm.

    ## Version History
    - v0: first version.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        mu: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        sigma: Sequence[float] = (0.0, 0.25, 0.5, 10.0),
        switches: Sequence[Any] = (),
        drift: float = 0.0,
        max_pulls: int | None = None,
    ):
        self.arms = KArms(mu, sigma, switches, drift)
        self.max_pulls = None if max_pulls is None else check_int("max_pulls", max_pulls, minimum=1)
        self.action_space = gym.spaces.Discrete(self.arms.k)
        self.observation_space = gym.spaces.Discrete(1)
        self._state = _Arms(self.arms, 1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._state.reset(1)
        return np.int64(0), {}

    def step(self, action: Any):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an arm in 0..{self.arms.k - 1}, got {action!r}")
        arm = np.array([int(action)])
        mean = float(self._state.mu[0, arm[0]])
        best = int(self._state.best_arm()[0])
        reward = float(self._state.draw(arm, self.np_random)[0])
        truncated = self.max_pulls is not None and self._state.pulls >= self.max_pulls
        return np.int64(0), reward, False, truncated, {"arm_mean": mean, "best_arm": best}


class VectorKArmedBandit:
    """Many independent copies of a k-armed bandit, one per agent, stepped together.

    ``pull(actions)`` returns one reward per agent, drawn from this object's own generator; with
    one agent it draws exactly what :class:`KArmedBanditEnv` draws for the same generator.
    ``best_arm()`` is each copy's currently best arm (before the next pull).
    """

    def __init__(self, n_agents: int, arms: Any, rng: np.random.Generator):
        self.n_agents = check_int("n_agents", n_agents, minimum=1)
        self.arms = as_karms(arms)
        # The copies' means and one pull's temporaries.
        check_memory(
            float(self.n_agents) * 8 * (3 * self.arms.k + 4), f"a VectorKArmedBandit of {self.n_agents} copies"
        )
        self.rng = rng
        self._state = _Arms(self.arms, self.n_agents)

    @property
    def means(self) -> np.ndarray:
        """``(n_agents, k)``: the current arm means of every copy."""
        return self._state.mu

    def best_arm(self) -> np.ndarray:
        return self._state.best_arm()

    def pull(self, actions: np.ndarray) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.n_agents,):
            raise ValueError(f"actions must have shape ({self.n_agents},), got {actions.shape}")
        if actions.size and (actions.min() < 0 or actions.max() >= self.arms.k):
            raise ValueError(f"actions must be arms in 0..{self.arms.k - 1}")
        return self._state.draw(actions, self.rng)
