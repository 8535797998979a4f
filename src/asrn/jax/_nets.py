"""What the JAX agents share: their networks (Flax), the environment step, the logs of a run, and
the checks of a call.

The networks are initialised as Stable-Baselines3 initialises its own, so that the two engines
start from the same distribution of weights: DQN's Q-network as torch's ``nn.Linear`` and
``nn.Conv2d`` (weights and biases uniform in ``+-1/sqrt(fan_in)``), PPO's actor-critic with SB3's
orthogonal init (gain ``sqrt(2)`` for the hidden layers, 0.01 for the policy head, 1 for the value
head, zero biases).

The torso is chosen from the observation (:func:`resolve_torso`): a multi-layer perceptron on the
flat observation, or for an image (rank 3, height x width x channels, as MinAtar's 10 x 10 x C)
the network of the MinAtar paper's DQN (Young and Tian 2019, arXiv:1903.03176, and its
``examples/dqn.py``): one 3 x 3 convolution of 16 channels, stride 1, no padding, ReLU, then a
dense layer of 128 ReLU units. The MinAtar settings of gymnax-blines (``agents/*-MinAtar/ppo.yaml``:
``flatten_3d: True``, two layers of 256) and PureJaxRL (``FlattenObservationWrapper``) flatten the
image into an MLP instead; ``torso="mlp"`` is that network. Agents always hand the networks flat
rows (what a replay buffer stores); the convolution restores the image shape itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp


def _torch_bias_init(fan_in: int) -> Callable[..., jax.Array]:
    bound = 1.0 / math.sqrt(fan_in)

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class TorchDense(nn.Module):
    """A dense layer initialised as torch's ``nn.Linear`` (uniform in ``+-1/sqrt(fan_in)``)."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        fan_in = x.shape[-1]
        kernel = self.param(
            "kernel", nn.initializers.variance_scaling(1 / 3, "fan_in", "uniform"), (fan_in, self.features)
        )
        bias = self.param("bias", _torch_bias_init(fan_in), (self.features,))
        return x @ kernel + bias


TORSOS = ("auto", "mlp", "conv")
"""The torso of a network: ``"auto"`` (a convolution for a rank-3 observation, else an MLP), ``"mlp"``, ``"conv"``."""

CONV_CHANNELS, CONV_KERNEL, CONV_DENSE = 16, 3, 128
"""The MinAtar paper's DQN torso: 16 channels of 3 x 3, stride 1, then 128 dense units."""

ACTIVATIONS = ("tanh", "relu")


def resolve_torso(torso: str, obs_shape: tuple[int, ...]) -> str:
    """``"mlp"`` or ``"conv"`` for a config's ``torso`` and the observation's shape (refuses a
    convolution on an observation that is not an image of rank 3)."""
    if torso not in TORSOS:
        raise ValueError(f"torso must be one of {', '.join(map(repr, TORSOS))}, got {torso!r}")
    if torso == "auto":
        return "conv" if len(obs_shape) == 3 else "mlp"
    if torso == "conv" and (len(obs_shape) != 3 or min(obs_shape[:2]) < CONV_KERNEL):
        raise ValueError(
            f"torso='conv' needs an image observation (height, width, channels), each side >= {CONV_KERNEL}; "
            f"got shape {obs_shape}"
        )
    return torso


def check_net_arch(net_arch: Any) -> tuple[int, ...]:
    """``net_arch`` as a tuple of positive widths (a list is accepted), or ``ValueError``."""
    ok = isinstance(net_arch, list | tuple) and all(
        isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in net_arch
    )
    if not ok:
        raise ValueError(f"net_arch must be a sequence of integer widths >= 1 (or None), got {net_arch!r}")
    return tuple(net_arch)


def _image(x: jax.Array, obs_shape: tuple[int, ...]) -> jax.Array:
    """Flat rows ``[..., prod(obs_shape)]`` as images ``[..., H, W, C]``."""
    return x.reshape(x.shape[:-1] + tuple(obs_shape))


def _flat_features(x: jax.Array) -> jax.Array:
    return x.reshape(x.shape[:-3] + (-1,))


def torch_conv(x: jax.Array) -> nn.Conv:
    """The torso's convolution (stride 1, no padding) initialised as torch's ``nn.Conv2d``, for inputs ``x``."""
    return nn.Conv(
        CONV_CHANNELS,
        (CONV_KERNEL, CONV_KERNEL),
        padding="VALID",
        kernel_init=nn.initializers.variance_scaling(1 / 3, "fan_in", "uniform"),
        bias_init=_torch_bias_init(x.shape[-1] * CONV_KERNEL * CONV_KERNEL),
    )


def has_conv(params: Any) -> bool:
    """Whether a network's ``params`` hold the convolution torso."""
    inner = params.get("params", params) if hasattr(params, "get") else params
    return "Conv_0" in inner


class QNetwork(nn.Module):
    """SB3's DQN ``QNetwork``: a ReLU MLP from the flat observation to one value per action
    (``torso="mlp"``), or the MinAtar paper's network on the image (``torso="conv"``: the hidden
    widths are not used). Input: flat rows ``[..., prod(obs_shape)]``."""

    hidden: tuple[int, ...]
    n_actions: int
    torso: str = "mlp"
    obs_shape: tuple[int, ...] = ()
    """The observation's shape (needed by the convolution only)."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs
        if self.torso == "conv":
            x = _image(x, self.obs_shape)
            x = nn.relu(torch_conv(x)(x))
            x = nn.relu(TorchDense(CONV_DENSE)(_flat_features(x)))
        else:
            for width in self.hidden:
                x = nn.relu(TorchDense(width)(x))
        return TorchDense(self.n_actions)(x)


class ActorCritic(nn.Module):
    """SB3's ``ActorCriticPolicy`` for a discrete action, orthogonal init; returns ``(logits, value)``.

    ``torso="mlp"``: separate MLPs for the policy and the value (SB3's ``MlpPolicy``; tanh, or
    ReLU as gymnax-blines' ``Categorical-MLP``). ``torso="conv"``: the MinAtar paper's torso shared
    by both heads, as SB3's ``CnnPolicy`` shares its feature extractor (the hidden widths are not
    used). Input: flat rows ``[..., prod(obs_shape)]``.
    """

    hidden: tuple[int, ...]
    n_actions: int
    torso: str = "mlp"
    obs_shape: tuple[int, ...] = ()
    activation: str = "tanh"

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        ortho = nn.initializers.orthogonal
        zeros = nn.initializers.zeros
        act = nn.relu if self.activation == "relu" else nn.tanh
        if self.torso == "conv":
            conv = nn.Conv(CONV_CHANNELS, (CONV_KERNEL, CONV_KERNEL), padding="VALID", kernel_init=ortho(math.sqrt(2)))
            x = nn.relu(conv(_image(obs, self.obs_shape)))
            x = nn.relu(nn.Dense(CONV_DENSE, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(_flat_features(x)))
            pi = vf = x
            logits = nn.Dense(self.n_actions, kernel_init=ortho(0.01), bias_init=zeros, name="pi")(pi)
            value = nn.Dense(1, kernel_init=ortho(1.0), bias_init=zeros, name="vf")(vf)
            return logits, value[..., 0]
        pi, vf = obs, obs
        for width in self.hidden:
            pi = act(nn.Dense(width, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(pi))
        for width in self.hidden:
            vf = act(nn.Dense(width, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(vf))
        logits = nn.Dense(self.n_actions, kernel_init=ortho(0.01), bias_init=zeros)(pi)
        value = nn.Dense(1, kernel_init=ortho(1.0), bias_init=zeros)(vf)
        return logits, value[..., 0]


class EnvStep(NamedTuple):
    """One environment step, whatever the gymnax version's return convention."""

    obs: jax.Array
    """The next observation (flat float32; already the reset one when the episode ended)."""
    state: Any
    reward: jax.Array
    terminated: jax.Array
    """A natural end: nothing to bootstrap from."""
    truncated: jax.Array
    """A time limit: bootstrap from ``final_obs``."""
    final_obs: jax.Array
    """The episode's true last observation (``obs`` when it did not end)."""


def flat_obs(obs: Any) -> jax.Array:
    return jnp.ravel(jnp.asarray(obs, dtype=jnp.float32))


def flat_rows(obs: jax.Array, obs_shape: tuple[int, ...]) -> jax.Array:
    """Observations ``[..., *obs_shape]`` as flat rows ``[..., prod(obs_shape)]``."""
    k = len(obs_shape)
    if tuple(obs.shape[obs.ndim - k :]) != tuple(obs_shape) or obs.ndim < k:
        raise ValueError(f"observations must have shape [..., *{tuple(obs_shape)}], got {tuple(obs.shape)}")
    return obs.reshape(obs.shape[: obs.ndim - k] + (math.prod(obs_shape),))


def env_step(env: Any, key: jax.Array, state: Any, action: jax.Array, params: Any) -> EnvStep:
    """``env.step`` read into an :class:`EnvStep`.

    gymnax >= 1.1 returns ``(obs, state, reward, terminated, truncated, info)`` with the last
    observation in ``info["final_observation"]``; earlier versions (and envs written to their
    interface) return ``(obs, state, reward, done, info)``, where ``info["discount"] == 0`` marks a
    termination (a done with discount 1 is a truncation) and ``info["final_observation"]``, when
    present, the last observation.
    """
    out = env.step(key, state, action, params)
    if len(out) == 6:
        obs, state, reward, terminated, truncated, info = out
    elif len(out) == 5:
        obs, state, reward, done, info = out
        done = jnp.asarray(done, dtype=bool)
        if isinstance(info, dict) and "discount" in info:
            terminated = done & (jnp.asarray(info["discount"]) == 0)
        elif isinstance(info, dict) and "truncated" in info:
            terminated = done & ~jnp.asarray(info["truncated"], dtype=bool)
        else:
            terminated = done
        truncated = done & ~terminated
    else:
        raise ValueError(f"env.step must return 5 or 6 values (gymnax's interface), got {len(out)}")
    final = info.get("final_observation", obs) if isinstance(info, dict) else obs
    return EnvStep(
        obs=flat_obs(obs),
        state=state,
        reward=jnp.asarray(reward, dtype=jnp.float32).reshape(()),
        terminated=jnp.asarray(terminated, dtype=bool).reshape(()),
        truncated=jnp.asarray(truncated, dtype=bool).reshape(()) & ~jnp.asarray(terminated, dtype=bool).reshape(()),
        final_obs=flat_obs(final),
    )


def check_env(env: Any, env_params: Any) -> None:
    """Refuse anything but an environment with gymnax's interface (``reset(key, params)``,
    ``step(key, state, action, params)``, ``action_space(params)``, ``observation_space(params)``),
    a Gymnasium environment first, in the caller's terms (``TypeError``)."""
    gymnasium_env = False
    try:
        import gymnasium

        gymnasium_env = isinstance(env, gymnasium.Env | gymnasium.vector.VectorEnv)
    except ImportError:  # pragma: no cover - gymnasium is a core dependency
        pass
    if gymnasium_env:
        raise TypeError(
            f"env must be a gymnax environment (pure reset(key, params) / step(key, state, action, params)), "
            f"got the Gymnasium environment {type(env).__name__}: use gymnax.make(name) for its JAX port "
            "(env, env_params = gymnax.make('CartPole-v1'))"
        )
    missing = [m for m in ("reset", "step", "action_space", "observation_space") if not callable(getattr(env, m, None))]
    if missing:
        raise TypeError(
            f"env must be a gymnax environment (with reset, step, action_space and observation_space), "
            f"got {type(env).__name__} without {', '.join(missing)}"
        )
    if env_params is None:
        raise TypeError("env_params must be the environment's parameters (env.default_params), got None")


def n_actions(env: Any, env_params: Any) -> int:
    """The number of discrete actions of ``env`` (refused for any other action space)."""
    space = env.action_space(env_params)
    n = getattr(space, "n", None)
    if n is None or getattr(space, "shape", ()) not in ((), None):
        shape = getattr(space, "shape", None)
        raise ValueError(
            "the JAX DQN and PPO need a discrete action space (gymnax spaces.Discrete: one of n actions), "
            f"got {type(space).__name__}" + (f" of shape {tuple(shape)}" if shape is not None else "")
        )
    return int(n)


def obs_shape(env: Any, env_params: Any) -> tuple[int, ...]:
    """The shape of one observation of ``env``."""
    return tuple(int(d) for d in env.observation_space(env_params).shape)


def obs_size(env: Any, env_params: Any) -> int:
    return int(math.prod(obs_shape(env, env_params)))


def check_keys(keys: Any, name: str = "keys") -> int:
    """The number of seeds of a 1-D array of typed ``jax.random`` keys (refused otherwise)."""
    dtype = getattr(keys, "dtype", None)
    if dtype is None or not jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        shown = f"an array of {dtype}" if dtype is not None else type(keys).__name__
        raise TypeError(
            f"{name} must be typed jax.random keys, one per seed, got {shown}: make them from integer seeds "
            "with asrn.jax.seeding.seed_keys(seeds)"
        )
    if jnp.ndim(keys) != 1 or jnp.shape(keys)[0] < 1:
        raise ValueError(f"{name} must be a 1-D array of keys (one per seed), got shape {jnp.shape(keys)}")
    return int(jnp.shape(keys)[0])


def is_deep_bandit(env: Any) -> bool:
    """Whether ``env`` is the JAX deep bandit (its actions are the boring and interesting choices)."""
    try:
        from asrn.jax.envs import DeepBandit
    except ImportError:  # pragma: no cover - the envs module is part of the same package
        return False
    return isinstance(env, DeepBandit)


class Logs(NamedTuple):
    """Per-stretch sums of one seed's run (``points`` stretches of equal env steps)."""

    td_sum: jax.Array
    """f32[2, points]: sum of the TD losses of learned transitions with action 0 / action 1."""
    td_count: jax.Array
    """i32[2, points]: how many."""
    return_sum: jax.Array
    """f32[points]: sum of the returns of the episodes that ended in the stretch."""
    return_count: jax.Array
    """i32[points]."""
    episode_return: jax.Array
    """f32: the return of the episode under way (one per env with several)."""
    return_total: jax.Array
    """f32: sum of the returns of every episode that ended, in the order they ended."""


def init_logs(points: int, envs: int | None = None) -> Logs:
    """Empty logs; ``envs``: the number of environments stepped side by side (``None``: one, unbatched)."""
    return Logs(
        td_sum=jnp.zeros((2, points), jnp.float32),
        td_count=jnp.zeros((2, points), jnp.int32),
        return_sum=jnp.zeros((points,), jnp.float32),
        return_count=jnp.zeros((points,), jnp.int32),
        episode_return=jnp.zeros(() if envs is None else (envs,), jnp.float32),
        return_total=jnp.zeros((), jnp.float32),
    )


def stretch(t: jax.Array | int, steps: int, points: int) -> jax.Array:
    """The log stretch of env step ``t`` (0-based) of a run of ``steps``."""
    return jnp.minimum(jnp.asarray(t, jnp.int32) * points // steps, points - 1)


def log_episode(logs: Logs, k: jax.Array, reward: jax.Array, done: jax.Array) -> Logs:
    """Add a step's rewards (one env, or one per env) to the episodes under way; the episodes that
    ended (``done``) go to stretch ``k``."""
    ret = logs.episode_return + reward
    ended = jnp.sum(jnp.where(done, ret, 0.0))
    return logs._replace(
        return_sum=logs.return_sum.at[k].add(ended),
        return_total=logs.return_total + ended,
        return_count=logs.return_count.at[k].add(jnp.sum(done.astype(jnp.int32))),
        episode_return=jnp.where(done, 0.0, ret),
    )


def log_td(logs: Logs, k: jax.Array, td: jax.Array, actions: jax.Array, mask: jax.Array | None = None) -> Logs:
    """Add the TD losses ``td`` of a batch (action 0 / action 1 apart) to stretch ``k``."""
    one = actions == 1
    w = jnp.ones_like(td) if mask is None else mask.astype(jnp.float32)
    sums = jnp.stack([jnp.sum(td * w * ~one), jnp.sum(td * w * one)])
    counts = jnp.stack([jnp.sum(w * ~one), jnp.sum(w * one)]).astype(jnp.int32)
    return logs._replace(td_sum=logs.td_sum.at[:, k].add(sums), td_count=logs.td_count.at[:, k].add(counts))


class ActionLogs(NamedTuple):
    """Per-action sums of one seed's run, over the transitions learned from (ASRN's ``K`` counts them)."""

    noise_sq: jax.Array
    """f32[A]: sum of ``(r_used - r)^2``, the squared noise the scheme put on each action's rewards."""
    learned: jax.Array
    """i32[A]: how many transitions with each action were learned from."""


def init_action_logs(n_actions: int) -> ActionLogs:
    return ActionLogs(jnp.zeros((n_actions,), jnp.float32), jnp.zeros((n_actions,), jnp.int32))


def log_actions(logs: ActionLogs, actions: jax.Array, noise: jax.Array, mask: jax.Array | bool = True) -> ActionLogs:
    """Add a batch's noises ``r_used - r`` (``mask``: which of them count) to their actions' sums."""
    n = logs.learned.shape[0]
    hot = jax.nn.one_hot(actions, n, dtype=jnp.float32) * jnp.asarray(mask, jnp.float32)[..., None]
    return ActionLogs(
        noise_sq=logs.noise_sq + jnp.sum(hot * jnp.square(noise)[..., None], axis=0),
        learned=logs.learned + jnp.sum(hot, axis=0).astype(jnp.int32),
    )


def finish(out: Any, bandit: bool) -> Any:
    """A ``TrainOutput`` of sums (the training program's) with its means: ``episode_returns``,
    ``td_boring``, ``td_interesting`` and ``mean_episode_return`` held sums, ``episode_counts``
    and ``td_count`` their counts.

    The divisions run in a program of their own (:func:`finish_fn`): inside the training program
    XLA may turn a division into a multiplication by a reciprocal differently for different numbers
    of runs, one ulp apart; here every mean is the correctly rounded quotient of sums that do not
    depend on the batch.
    """
    counts = out.episode_counts
    td_boring = mean_or_nan(out.td_boring, out.td_count[..., 0, :])
    td_interesting = mean_or_nan(out.td_interesting, out.td_count[..., 1, :])
    if not bandit:
        td_boring, td_interesting = jnp.full_like(td_boring, jnp.nan), jnp.full_like(td_interesting, jnp.nan)
    return out._replace(
        episode_returns=mean_or_nan(out.episode_returns, counts),
        td_boring=td_boring,
        td_interesting=td_interesting,
        mean_episode_return=mean_or_nan(out.mean_episode_return, jnp.sum(counts, axis=-1)),
    )


def finish_fn(bandit: bool) -> Callable[[Any], Any]:
    """:func:`finish` jitted (elementwise: one compile per shape)."""
    return jax.jit(lambda out: finish(out, bandit))


def mean_or_nan(total: jax.Array, count: jax.Array) -> jax.Array:
    return jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan).astype(jnp.float32)


def activation_widths(torso: str, hidden: tuple[int, ...], obs_shape: tuple[int, ...], n_actions: int) -> int:
    """Floats one observation's forward pass produces (every layer's outputs; for an estimate of memory)."""
    if torso == "conv":
        h, w = obs_shape[0] - CONV_KERNEL + 1, obs_shape[1] - CONV_KERNEL + 1
        return h * w * CONV_CHANNELS + CONV_DENSE + n_actions
    return sum(hidden) + n_actions


def noise_or_none(noise: Any, n: int, has_scheme: bool) -> Any:
    """``noise`` as given, or for ``None`` without a scheme the condition none for each of ``n`` seeds."""
    if noise is not None:
        return noise
    if has_scheme:
        raise ValueError(
            "noise must be a NoiseParams with one value per seed when the run has a scheme "
            "(asrn.jax.scheme.stack_noise_params([asrn.jax.scheme.noise_params('asrn')] * n_seeds))"
        )
    from asrn.jax.scheme import NoiseParams

    zeros = jnp.zeros((n,), jnp.float32)
    return NoiseParams(zeros, zeros, zeros)


def check_noise(noise: Any, n: int) -> None:
    """Refuse NoiseParams whose leaves are not one float per seed."""
    for name, leaf in zip(getattr(noise, "_fields", ()), noise, strict=False):
        shape = jnp.shape(leaf)
        if shape != (n,):
            raise ValueError(f"noise.{name} must have one value per seed, shape ({n},), got {shape}")
