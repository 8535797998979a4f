"""The suite's task table: every task, its budget and hyper-parameters, each with its public source.

One row per task (:class:`Task`). A task is a gymnax environment (or asrn's deep bandit), an
optional reward wrapper with bsuite's definition (:mod:`asrn.jax.wrappers`), a budget of
environment steps per algorithm, the algorithm's hyper-parameters, and the two returns that
normalise a score, ``(R - R_random) / (R_ref - R_random)``:

- ``R_random`` is measured by the engine: the mean return of a uniformly random policy on the
  task, over :data:`RANDOM_EPISODES` episodes from a fixed key (recorded in ``summary.json``);
- ``R_ref`` is the task's best possible return, or the published reference where the best
  possible return is not known (classic control), with its source; ``None`` for MinAtar, whose
  returns the suite reports raw, outside the normalised aggregates.

Sources of the settings (facts taken from their published configuration files):

- ``zoo``: RL Baselines3 Zoo's tuned hyper-parameters (``hyperparams/dqn.yml``, ``ppo.yml``),
  and its benchmark table for the published returns;
- ``blines``: gymnax-blines' PPO configurations (``agents/<env>/ppo.yaml``), for bsuite, the
  misc tasks and MinAtar; their ``num_train_steps`` is the budget of both algorithms there; their
  network is an MLP, on the flattened image where the observation is one (FourRooms, MinAtar);
- ``purejaxrl-dqn``: PureJaxRL's DQN configuration (``purejaxrl/dqn.py``; its one published DQN
  setting), for DQN where the zoo has none; ``learning_starts`` is capped at a tenth of a small
  budget;
- ``minatar``: the MinAtar paper's DQN settings (Young & Tian 2019) with its network (one 3x3
  convolution of 16 channels, then 128 units);
- ``asrn``: the deep broken-armed bandit of the consultant experiment, at that experiment's settings.

Evaluation: the final policy acts greedily (DQN: argmax Q; PPO: the argmax of its logits, as the
zoo evaluates with ``deterministic=True``) for :data:`EVAL_EPISODES` episodes on the task without
its reward wrapper: a noise or scale variant changes what the agent learns from, not what its
policy is worth, so its score is on the base task's rewards.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

ALGOS = ("dqn", "ppo")
GROUPS = ("classic", "bsuite", "bsuite-noise", "bsuite-scale", "misc", "asrn", "minatar")
EVAL_EPISODES = 32
"""Greedy evaluation episodes per run."""
RANDOM_EPISODES = 1000
"""Episodes of the uniformly random policy that measure ``R_random``."""

SOURCES = {
    "zoo": "RL Baselines3 Zoo, hyperparams/{algo}.yml (tuned settings) and its benchmark table",
    "blines": "gymnax-blines, agents/{env}/ppo.yaml",
    "purejaxrl-dqn": "PureJaxRL, purejaxrl/dqn.py (its DQN configuration)",
    "minatar": "MinAtar (Young & Tian 2019), the paper's DQN settings and network",
    "asrn": "asrn's consultant experiment (the deep broken-armed bandit), its DQN / PPO settings",
    "best": "the task's best possible return",
}


@dataclass(frozen=True)
class Published:
    """A return the settings' source published, that the engine's plain learner should reach."""

    algo: str
    value: float
    source: str


@dataclass(frozen=True)
class Task:
    """One row of the suite's table."""

    id: str
    """The suite's name for the task (``<env>`` or ``<env>+noise<s>`` / ``<env>+scale<s>``)."""
    group: str
    env: str
    """A gymnax id, or ``asrn/DeepBandit`` (:class:`asrn.jax.envs.DeepBandit`)."""
    budget: Mapping[str, int]
    """Environment steps of training per algorithm."""
    hyper: Mapping[str, Mapping[str, Any]]
    """Per algorithm: the agent config's fields (:class:`asrn.jax.dqn.DQNConfig`, :class:`asrn.jax.ppo.PPOConfig`)."""
    source: Mapping[str, str]
    """Per algorithm: the key in :data:`SOURCES` of its settings."""
    r_ref: float | None
    r_ref_source: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_params: Mapping[str, Any] = field(default_factory=dict)
    """Fields of the environment's params replaced (``params.replace(**env_params)``)."""
    wrapper: tuple[str, float] | None = None
    """``("noise", sigma)``: bsuite's RewardNoise; ``("scale", c)``: bsuite's RewardScale."""
    published: tuple[Published, ...] = ()
    end_is_terminal: bool = False
    """Whether a time-limit end counts as a termination (:class:`asrn.jax.wrappers.EndIsTerminal`)."""

    @property
    def base(self) -> str:
        """The task without its reward wrapper (its evaluation task)."""
        return self.id.split("+", 1)[0]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------------------------
# Settings, by source
# --------------------------------------------------------------------------------------------

_ZOO_DQN = {
    "CartPole-v1": dict(
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=100_000,
        learning_starts=1000,
        gamma=0.99,
        target_update_interval=10,
        train_freq=256,
        gradient_steps=128,
        exploration_fraction=0.16,
        exploration_final_eps=0.04,
        net_width=256,
        net_depth=2,
    ),
    "MountainCar-v0": dict(
        learning_rate=4e-3,
        batch_size=128,
        buffer_size=10_000,
        learning_starts=1000,
        gamma=0.98,
        target_update_interval=600,
        train_freq=16,
        gradient_steps=8,
        exploration_fraction=0.2,
        exploration_final_eps=0.07,
        net_width=256,
        net_depth=2,
    ),
    "Acrobot-v1": dict(
        learning_rate=6.3e-4,
        batch_size=128,
        buffer_size=50_000,
        learning_starts=0,
        gamma=0.99,
        target_update_interval=250,
        train_freq=4,
        gradient_steps=-1,
        exploration_fraction=0.12,
        exploration_final_eps=0.1,
        net_width=256,
        net_depth=2,
    ),
}
_ZOO_DQN_STEPS = {"CartPole-v1": 50_000, "MountainCar-v0": 120_000, "Acrobot-v1": 100_000}

_ZOO_PPO = {
    "CartPole-v1": dict(
        n_envs=8,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        ent_coef=0.0,
        learning_rate=1e-3,
        learning_rate_schedule="linear",
        clip_range=0.2,
        clip_range_schedule="linear",
    ),
    "MountainCar-v0": dict(
        normalize=True, n_envs=16, n_steps=16, gae_lambda=0.98, gamma=0.99, n_epochs=4, ent_coef=0.0
    ),
    "Acrobot-v1": dict(normalize=True, n_envs=16, n_steps=256, gae_lambda=0.94, gamma=0.99, n_epochs=4, ent_coef=0.0),
}
_ZOO_PPO_STEPS = {"CartPole-v1": 100_000, "MountainCar-v0": 1_000_000, "Acrobot-v1": 1_000_000}
# The zoo's PPO defaults where its file names nothing: SB3's (lr 3e-4, batch 64, clip 0.2, vf 0.5,
# max_grad_norm 0.5, separate 64x64 tanh networks), which are PPOConfig's own.
_ZOO_PPO_DEFAULTS = dict(learning_rate=3e-4, batch_size=64, clip_range=0.2, vf_coef=0.5, max_grad_norm=0.5)

_ZOO_PUBLISHED = {
    "CartPole-v1": (("dqn", 500.0), ("ppo", 500.0)),
    "Acrobot-v1": (("dqn", -76.6), ("ppo", -73.5)),
    "MountainCar-v0": (("dqn", -100.8), ("ppo", -110.4)),
}


def _blines_ppo(num_envs: int, max_grad_norm: float, width: int = 64, n_steps: int = 32, minibatches: int = 4) -> dict:
    """gymnax-blines' PPO settings: constant learning rate 5e-4 (its 5% warm-up is not modelled),
    4 epochs, clip 0.2, GAE 0.95, entropy 0.01, value 0.5, gamma 0.99 (0.999 for MinAtar)."""
    return dict(
        n_envs=num_envs,
        n_steps=n_steps,
        batch_size=num_envs * n_steps // minibatches,
        n_epochs=4,
        learning_rate=5e-4,
        clip_range=0.2,
        gae_lambda=0.95,
        ent_coef=0.01,
        vf_coef=0.5,
        max_grad_norm=max_grad_norm,
        gamma=0.99,
        net_width=width,
        net_depth=2,
    )


def _purejaxrl_dqn(steps: int) -> dict:
    """PureJaxRL's DQN: buffer 10000, batch 128, lr 2.5e-4, epsilon 1 -> 0.05 over half the run,
    the target copied every 500 steps, a gradient step every 10 steps, learning from step 10000
    (a tenth of the budget when that is less), gamma 0.99, a 120-84 ReLU MLP."""
    return dict(
        learning_rate=2.5e-4,
        batch_size=128,
        buffer_size=10_000,
        learning_starts=min(10_000, steps // 10),
        gamma=0.99,
        target_update_interval=500,
        train_freq=10,
        gradient_steps=1,
        exploration_fraction=0.5,
        exploration_final_eps=0.05,
        net_arch=(120, 84),
    )


def _minatar_dqn(steps: int) -> dict:
    """MinAtar's DQN (Young & Tian 2019): buffer 100000, batch 32, lr 2.5e-4 (the paper uses
    RMSProp; Adam here), epsilon 1 -> 0.1 over the first 100000 steps, target copied every 1000
    steps, a gradient step every step from step 5000, gamma 0.99, the conv torso."""
    return dict(
        learning_rate=2.5e-4,
        batch_size=32,
        buffer_size=100_000,
        learning_starts=5000,
        gamma=0.99,
        target_update_interval=1000,
        train_freq=1,
        gradient_steps=1,
        exploration_fraction=min(1.0, 100_000 / steps),
        exploration_final_eps=0.1,
        torso="conv",
    )


# --------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------


def _classic() -> list[Task]:
    out = []
    for env, ref in (("CartPole-v1", 500.0), ("Acrobot-v1", -73.5), ("MountainCar-v0", -100.8)):
        ref_source = "best" if env == "CartPole-v1" else "zoo"
        out.append(
            Task(
                id=env,
                group="classic",
                env=env,
                budget={"dqn": _ZOO_DQN_STEPS[env], "ppo": _ZOO_PPO_STEPS[env]},
                hyper={"dqn": _ZOO_DQN[env], "ppo": {**_ZOO_PPO_DEFAULTS, **_ZOO_PPO[env]}},
                source={"dqn": "zoo", "ppo": "zoo"},
                r_ref=ref,
                r_ref_source=ref_source,
                published=tuple(Published(a, v, "zoo") for a, v in _ZOO_PUBLISHED[env]),
            )
        )
    return out


def _bsuite_task(
    env: str, steps: int, r_ref: float, num_envs: int, max_grad_norm: float, suffix: str = "", **kwargs: Any
) -> Task:
    return Task(
        id=env + suffix,
        group="bsuite",
        env=env,
        budget={"dqn": steps, "ppo": steps},
        hyper={"dqn": _purejaxrl_dqn(steps), "ppo": _blines_ppo(num_envs, max_grad_norm)},
        source={"dqn": "purejaxrl-dqn", "ppo": "blines"},
        r_ref=r_ref,
        r_ref_source="best",
        **kwargs,
    )


def _bsuite() -> list[Task]:
    return [
        _bsuite_task("Catch-bsuite", 100_000, 1.0, 16, 1.0, published=(Published("ppo", 1.0, "blines"),)),
        # DeepSea: the only positive reward (1) needs "right" in every row, each costing 0.01 / size.
        _bsuite_task("DeepSea-bsuite", 150_000, 0.99, 8, 0.5, suffix="-10", env_kwargs={"size": 10}),
        _bsuite_task("DeepSea-bsuite", 150_000, 0.99, 8, 0.5, suffix="-20", env_kwargs={"size": 20}),
        _bsuite_task("UmbrellaChain-bsuite", 150_000, 1.0, 8, 0.5),
        # gymnax's chain ends by its time limit where bsuite's terminates: the end is terminal here.
        _bsuite_task("DiscountingChain-bsuite", 150_000, 1.1, 8, 0.5, end_is_terminal=True),
    ]


def _variants() -> list[Task]:
    """bsuite's noise (Gaussian noise of scale 1 and 10 on every reward) and scale (rewards times
    0.01 and 100) experiments, as reward wrappers on Catch and CartPole."""
    base = {t.id: t for t in _bsuite() + _classic()}
    out = []
    for name in ("Catch-bsuite", "CartPole-v1"):
        t = base[name]
        for kind, values in (("noise", (1.0, 10.0)), ("scale", (0.01, 100.0))):
            for value in values:
                out.append(
                    dataclasses.replace(
                        t,
                        id=f"{name}+{kind}{value:g}",
                        group=f"bsuite-{kind}",
                        wrapper=(kind, value),
                        published=(),
                    )
                )
    return out


def _misc() -> list[Task]:
    rooms = Task(
        id="FourRooms-misc",
        group="misc",
        env="FourRooms-misc",
        budget={"dqn": 200_000, "ppo": 200_000},
        # gymnax-blines' network for this visual observation is an MLP on the flattened image
        # (``flatten_3d``); PureJaxRL's DQN is an MLP too: not the convolution "auto" would pick.
        hyper={"dqn": {**_purejaxrl_dqn(200_000), "torso": "mlp"}, "ppo": {**_blines_ppo(16, 1.0), "torso": "mlp"}},
        source={"dqn": "purejaxrl-dqn", "ppo": "blines"},
        r_ref=1.0,
        r_ref_source="best",
        env_kwargs={"use_visual_obs": True},
        env_params={"resample_init_pos": True, "resample_goal_pos": False},
        published=(Published("ppo", 1.0, "blines"),),
    )
    bandit = Task(
        id="DeepBandit-asrn",
        group="asrn",
        env="asrn/DeepBandit",
        budget={"dqn": 6000, "ppo": 10240},
        hyper={"dqn": {}, "ppo": {}},
        source={"dqn": "asrn", "ppo": "asrn"},
        # 100 steps an episode; the interesting choice pays 1 on average, the boring one 0.
        r_ref=100.0,
        r_ref_source="best",
    )
    return [rooms, bandit]


MINATAR_STEPS = 500_000
"""MinAtar's CPU budget per run (gymnax-blines trains PPO for 10 M steps; more on an accelerator)."""


def _minatar() -> list[Task]:
    out = []
    for game in ("Breakout", "SpaceInvaders", "Asterix", "Freeway"):
        ppo = _blines_ppo(64, 0.5, width=256, n_steps=128, minibatches=8)
        ppo["gamma"] = 0.999
        ppo["torso"] = "mlp"  # gymnax-blines' MinAtar PPO: an MLP on the flattened image (``flatten_3d``)
        out.append(
            Task(
                id=f"{game}-MinAtar",
                group="minatar",
                env=f"{game}-MinAtar",
                budget={"dqn": MINATAR_STEPS, "ppo": MINATAR_STEPS},
                hyper={"dqn": _minatar_dqn(MINATAR_STEPS), "ppo": ppo},
                source={"dqn": "minatar", "ppo": "blines"},
                r_ref=None,
                r_ref_source="none: MinAtar's returns are reported raw",
            )
        )
    return out


def _table() -> dict[str, Task]:
    tasks = _classic() + _bsuite() + _variants() + _misc() + _minatar()
    table = {t.id: t for t in tasks}
    if len(table) != len(tasks):  # pragma: no cover - a mistake in the table itself
        raise RuntimeError("duplicate task ids in the suite's table")
    return table


TASKS: dict[str, Task] = _table()
"""Every task of the suite, by id, in the table's order."""

SKIPPED = {
    "MNISTBandit-bsuite": "gymnax downloads MNIST when the environment is built; this suite runs offline",
    "SimpleBandit-bsuite": "gymnax's port redraws the arms' rewards at every reset, i.e. after every pull, so "
    "every policy earns 0.5 on average: nothing to learn (bsuite's arms stay fixed)",
}
"""Tasks of the suite's definition that it cannot run, with the reason."""


def select(ids: Sequence[str] | None = None, groups: Sequence[str] | None = None) -> list[Task]:
    """The tasks named (ids, or group names), in the table's order; ``None``: every task but MinAtar.

    Raises ``ValueError`` naming an unknown id or group (and the close ones)."""
    if not ids:
        return [t for t in TASKS.values() if t.group != "minatar"]
    wanted: set[str] = set()
    for name in ids:
        if name in TASKS:
            wanted.add(name)
        elif name in GROUPS:
            wanted.update(t.id for t in TASKS.values() if t.group == name)
        elif name == "all":
            wanted.update(TASKS)
        elif name in SKIPPED:
            raise ValueError(f"task {name!r} cannot run here: {SKIPPED[name]}")
        else:
            import difflib

            close = difflib.get_close_matches(name, [*TASKS, *GROUPS], n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ValueError(f"unknown task {name!r}{hint}; see `asrn suite --list`")
    return [t for t in TASKS.values() if t.id in wanted]


def _setting(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(map(str, value)) + "]"
    return str(value)


def markdown_table() -> str:
    """The table as Markdown (the guide prints it): one row per task, then each task's settings."""
    lines = [
        "| task | group | DQN steps | PPO steps | settings (DQN / PPO) | R_ref (source) | published returns |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in TASKS.values():
        ref = "raw returns" if t.r_ref is None else f"{t.r_ref:g} ({t.r_ref_source})"
        pub = ", ".join(f"{p.algo.upper()} {p.value:g} ({p.source})" for p in t.published) or ""
        lines.append(
            f"| `{t.id}` | {t.group} | {t.budget['dqn']:,} | {t.budget['ppo']:,} | "
            f"{t.source['dqn']} / {t.source['ppo']} | {ref} | {pub} |"
        )
    for name, why in SKIPPED.items():
        lines.append(f"| `{name}` | not run | | | | | {why} |")
    lines += ["", "Sources:", ""]
    lines += [f"- `{k}`: {v}" for k, v in SOURCES.items()]
    lines += ["", "Each task's settings (fields of `DQNConfig` / `PPOConfig`; the rest are their defaults):", ""]
    for t in TASKS.values():
        extra = []
        if t.env_kwargs:
            extra.append("env " + ", ".join(f"{k}={_setting(v)}" for k, v in t.env_kwargs.items()))
        if t.env_params:
            extra.append("params " + ", ".join(f"{k}={_setting(v)}" for k, v in t.env_params.items()))
        if t.wrapper:
            extra.append(f"reward wrapper {t.wrapper[0]} {t.wrapper[1]:g}")
        if t.end_is_terminal:
            extra.append("a time-limit end is terminal")
        head = f"- `{t.id}`" + (f" ({'; '.join(extra)})" if extra else "") + ":"
        lines.append(head)
        for algo in ALGOS:
            hyper = ", ".join(f"{k}={_setting(v)}" for k, v in t.hyper[algo].items()) or "the consultant's defaults"
            lines.append(f"    - {algo.upper()}: {hyper}")
    return "\n".join(lines) + "\n"


__all__ = [
    "ALGOS",
    "EVAL_EPISODES",
    "GROUPS",
    "MINATAR_STEPS",
    "RANDOM_EPISODES",
    "SKIPPED",
    "SOURCES",
    "TASKS",
    "Published",
    "markdown_table",
    "Task",
    "select",
]
