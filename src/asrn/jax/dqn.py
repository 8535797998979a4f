"""DQN with ASRN in JAX: a whole training run under one ``jit``, ``vmap``ped over seeds and conditions.

The agent is Stable-Baselines3's DQN at the consultant's settings (:class:`DQNConfig`): a replay
buffer, epsilon-greedy exploration decaying linearly over ``exploration_fraction`` of the run,
uniformly random actions before ``learning_starts``, one gradient step of Huber loss (or the
squared error: ``loss``) every ``train_freq`` env steps once more than ``learning_starts`` steps
were taken, Adam with the gradient clipped to norm ``max_grad_norm``, the target network copied every
``target_update_interval`` env steps. Time-limit truncations bootstrap from the episode's last
observation, as SB3's buffer does (``handle_timeout_termination``).

Any gymnax-interface environment with discrete actions trains: the buffer stores flat rows, the
network sees the observation's shape (an MLP, or for an image the MinAtar paper's convolution,
:func:`asrn.jax._nets.resolve_torso`). The settings of SB3 zoo (``gradient_steps=-1``,
``learning_starts=0``, many gradient steps per block) are the config's fields.

ASRN bins ``v = |y - Q(s, a)|``, ``y = r + gamma (1 - done) max_a' Q_target(s', a')``,
computed with the raw reward under the networks that make the update, and replaces ``r`` by
``r' ~ Normal(r, std^2)`` (:mod:`asrn.jax.scheme`; the condition, ``NoiseParams``, is data):

``noise_timing="replay"`` (default, as in :mod:`asrn.learners.dqn`)
    every replayed sample of a gradient step is a learned transition: the scheme sees the
    ``batch_size`` pairs ``(v, r)`` of the batch in order and the target is ``y + (r' - r)``.
``"store"``
    once per transition, when it enters the buffer, from the first step after ``learning_starts``
    on (earlier ones were scored by an untrained network), ``v`` under the networks of that
    moment; the buffer keeps ``r'``.

One run is a ``lax.scan`` over blocks of ``train_freq`` env steps (an inner scan) each followed
by the block's gradient steps (a ``lax.scan`` of them: a compile that does not grow with their
number). Every schedule (epsilon, learning starts, the target copy, when to train) is a
function of the scan index, which all seeds share, so under ``vmap`` a ``lax.cond`` on it stays a
branch taken once for all seeds (a per-seed predicate would run both branches).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

from asrn._validate import check_choice, check_int, check_real
from asrn.jax import _nets, seeding
from asrn.jax._nets import TORSOS

NOISE_TIMINGS = ("replay", "store")
LOSSES = ("huber", "mse")


@dataclass(frozen=True)
class DQNConfig:
    """Hyper-parameters of the JAX DQN; the defaults are the SB3 engine's consultant settings
    (:data:`asrn.experiments.consultant.config.ALGORITHMS` ``["dqn"]``; SB3's defaults elsewhere)."""

    steps: int = 6000
    """Environment steps of training (a multiple of ``train_freq``)."""
    learning_rate: float = 1e-3
    buffer_size: int = 2000
    learning_starts: int = 500
    """Steps of uniformly random actions and no learning; training starts once more were taken."""
    batch_size: int = 32
    train_freq: int = 4
    """Env steps between gradient steps."""
    gradient_steps: int = 1
    """Gradient steps after every ``train_freq`` env steps; ``-1``, as SB3's: as many as the block's
    env steps (``train_freq``)."""
    target_update_interval: int = 250
    """Env steps between copies of the Q-network into the target network."""
    exploration_fraction: float = 0.5
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.02
    gamma: float = 0.9
    max_grad_norm: float = 10.0
    net_width: int = 64
    net_depth: int = 2
    """The MLP's hidden layers (``net_depth`` of ``net_width`` ReLU units; not used by the convolution)."""
    net_arch: tuple[int, ...] | None = None
    """The hidden widths, layer by layer, as SB3's ``net_arch`` (e.g. ``(120, 84)``); ``None``:
    ``net_depth`` layers of ``net_width``."""
    torso: str = "auto"
    """The network's torso: ``"auto"`` (the MinAtar paper's convolution for an image observation of
    rank 3, else an MLP), ``"mlp"`` (any observation, flattened) or ``"conv"``."""
    noise_timing: str = "replay"
    """When ASRN draws its noise: ``"replay"`` (each replayed sample) or ``"store"`` (each stored transition)."""
    curve_points: int = 50
    """Stretches of equal env steps over which the logs (TD losses, episode returns) are averaged."""
    loss: str = "huber"
    """The TD loss: ``"huber"`` (SB3's, torch's ``smooth_l1_loss`` with delta 1) or ``"mse"``
    (the squared error, whose gradient grows with the target's noise)."""
    marked_action: int = -1
    """The action whose learned transitions a ``marked_only`` condition noises (``oracle-boring``:
    the deep bandit's boring choice, action 0); -1: no action, such a condition noises nothing."""

    def __post_init__(self) -> None:
        for name in ("steps", "buffer_size", "batch_size", "train_freq", "target_update_interval"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        check_int("gradient_steps", self.gradient_steps, minimum=-1, strict=True)
        if self.gradient_steps == 0:
            raise ValueError("gradient_steps must be >= 1, or -1 (as many as train_freq), got 0")
        check_int("learning_starts", self.learning_starts, minimum=0, strict=True)
        check_int("net_width", self.net_width, minimum=1, strict=True)
        check_int("net_depth", self.net_depth, minimum=0, strict=True)
        check_int("curve_points", self.curve_points, minimum=1, strict=True)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("exploration_fraction", self.exploration_fraction, low=0.0, high=1.0, low_open=True)
        check_real("exploration_initial_eps", self.exploration_initial_eps, low=0.0, high=1.0)
        check_real("exploration_final_eps", self.exploration_final_eps, low=0.0, high=1.0)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("max_grad_norm", self.max_grad_norm, low=0.0, low_open=True)
        check_choice("noise_timing", self.noise_timing, NOISE_TIMINGS)
        check_choice("loss", self.loss, LOSSES)
        check_int("marked_action", self.marked_action, minimum=-1, strict=True)
        check_choice("torso", self.torso, TORSOS)
        if self.net_arch is not None:
            object.__setattr__(self, "net_arch", _nets.check_net_arch(self.net_arch))
        if self.steps % self.train_freq:
            raise ValueError(f"steps must be a multiple of train_freq ({self.train_freq}), got {self.steps}")
        if self.learning_starts >= self.steps:
            raise ValueError(f"learning_starts must be < steps ({self.steps}), got {self.learning_starts}")
        if self.curve_points > self.steps:
            raise ValueError(f"curve_points must be <= steps ({self.steps}), got {self.curve_points}")

    @property
    def hidden(self) -> tuple[int, ...]:
        if self.net_arch is not None:
            return self.net_arch
        return (self.net_width,) * self.net_depth

    @property
    def n_gradient_steps(self) -> int:
        """Gradient steps per block: ``gradient_steps``, or ``train_freq`` for ``-1``."""
        return self.train_freq if self.gradient_steps == -1 else self.gradient_steps

    @property
    def n_updates(self) -> int:
        """Gradient steps of the run (SB3: after every ``train_freq`` steps once past ``learning_starts``)."""
        blocks = self.steps // self.train_freq
        first = self.learning_starts // self.train_freq  # blocks k with (k + 1) * train_freq <= learning_starts
        return (blocks - first) * self.n_gradient_steps

    def learned_transitions(self) -> int:
        """What ASRN's K counts over the run: replayed samples (``"replay"``) or transitions stored
        after ``learning_starts`` (``"store"``)."""
        if self.noise_timing == "store":
            return self.steps - self.learning_starts
        return self.n_updates * self.batch_size

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class TrainOutput(NamedTuple):
    """What a run returns; every leaf has a leading seed axis ``N``."""

    params: Any
    """The final Q-network parameters."""
    scheme: Any
    """The final ``SchemeState`` (``None`` without a scheme)."""
    episode_returns: jax.Array
    """f32[N, curve_points]: mean return of the episodes that ended in each stretch (nan: none)."""
    td_boring: jax.Array
    """f32[N, curve_points]: mean TD loss ``|y' - Q(s,a)|`` (with the reward learned from) of the
    learned transitions with the boring action, per stretch (nan: none, or not the deep bandit)."""
    td_interesting: jax.Array
    """The same for the interesting action."""
    td_count: jax.Array
    """i32[N, 2, curve_points]: learned transitions with action 0 / action 1 per stretch."""
    n_updates: jax.Array
    """i32[N]: gradient steps made."""
    episode_counts: jax.Array
    """i32[N, curve_points]: training episodes that ended in each stretch."""
    mean_episode_return: jax.Array
    """f32[N]: the mean return of every training episode that ended in the run (the area under the
    learning curve of ``episode_returns``, weighted by episodes; nan: none ended)."""
    noise_sq_by_action: jax.Array
    """f32[N, A]: sum of ``(r_used - r)^2`` over the learned transitions (what ASRN's ``K`` counts:
    the replayed samples, or the stored transitions after ``learning_starts``) with each action;
    zeros without a scheme."""
    learned_by_action: jax.Array
    """i32[N, A]: how many learned transitions had each action (their sum is
    :meth:`DQNConfig.learned_transitions`); ``sqrt(noise_sq_by_action / learned_by_action)`` is the
    RMS of the noise put on each action's rewards."""


class _Carry(NamedTuple):
    params: jax.Array
    """The Q-network's parameters as one flat vector (few, large arrays: a fast compile)."""
    target: jax.Array
    opt_state: Any
    buffer: jax.Array
    """f32[buffer_size, 2 * obs + 3]: one row a transition (obs, next obs, action, reward, terminal)."""
    obs: jax.Array
    env_state: Any
    scheme: Any
    logs: _nets.Logs
    actions: _nets.ActionLogs


def q_network(cfg: DQNConfig, n_actions: int, obs_shape: tuple[int, ...] | None = None) -> _nets.QNetwork:
    """The Q-network for observations of ``obs_shape`` (``None``: flat rows, an MLP); it takes flat rows."""
    shape = () if obs_shape is None else tuple(obs_shape)
    torso = _nets.resolve_torso(cfg.torso, shape)
    return _nets.QNetwork(hidden=cfg.hidden, n_actions=n_actions, torso=torso, obs_shape=shape)


def _n_actions_of(params: Any) -> int:
    leaves = jax.tree_util.tree_leaves(params)
    return int(leaves[-1].shape[-1])  # the last layer's bias


def greedy_actions(cfg: DQNConfig, params: Any, obs: jax.Array, obs_shape: tuple[int, ...] | None = None) -> jax.Array:
    """The greedy action (argmax of Q) of one seed's ``params`` for every observation of ``obs``.

    ``obs`` is ``[..., *obs_shape]``, or flat rows ``[..., obs]`` when ``obs_shape`` is ``None``
    (a network with the convolution needs ``obs_shape``).
    """
    obs = jnp.asarray(obs, jnp.float32)
    if obs_shape is not None:
        obs = _nets.flat_rows(obs, tuple(obs_shape))
    else:
        obs_shape = obs.shape[-1:]
        if _nets.has_conv(params):
            raise ValueError("greedy_actions needs obs_shape for a network with a convolution")
    net = q_network(cfg, _n_actions_of(params), tuple(obs_shape))
    return jnp.argmax(net.apply(params, obs), axis=-1).astype(jnp.int32)


def epsilon(cfg: DQNConfig, t: jax.Array) -> jax.Array:
    """SB3's linear exploration schedule at env step ``t`` (0-based: the progress of ``t`` steps done)."""
    done = jnp.asarray(t, jnp.float32) / cfg.steps
    start, end = cfg.exploration_initial_eps, cfg.exploration_final_eps
    return jnp.where(done > cfg.exploration_fraction, end, start + done * (end - start) / cfg.exploration_fraction)


def make_train(
    cfg: DQNConfig,
    env: Any,
    env_params: Any,
    scheme: Any | None = None,
    *,
    compiler_options: dict[str, Any] | None = None,
):
    """The jitted ``train(keys [N], noise: NoiseParams with leaves f32[N] | None) -> TrainOutput``.

    ``env`` is any environment with gymnax's interface and a discrete action space (a Gymnasium
    one is refused: ``gymnax.make`` gives the JAX ports). ``scheme`` is an
    ``asrn.jax.scheme.SchemeParams`` (static; ``None``: no ASRN at all, the plain DQN). The
    condition (none / asrn / uniform / a dose) is the ``noise`` argument, one value per seed, so
    one compile serves every condition; with ``scheme=None`` it is ignored and may be ``None``.
    ``keys`` are typed ``jax.random`` keys (:func:`asrn.jax.seeding.seed_keys`).
    ``compiler_options`` go to :func:`jax.jit` (XLA options, e.g. a lower
    ``xla_backend_optimization_level`` for a faster compile of a short run).
    """
    if not isinstance(cfg, DQNConfig):
        raise ValueError(f"cfg must be a DQNConfig, got {type(cfg).__name__}")
    _nets.check_env(env, env_params)
    sch = None
    if scheme is not None:
        from asrn.jax import scheme as sch

        if not isinstance(scheme, sch.SchemeParams):
            raise ValueError(f"scheme must be an asrn.jax.scheme.SchemeParams or None, got {type(scheme).__name__}")
    n_act = _nets.n_actions(env, env_params)
    if cfg.marked_action >= n_act:
        raise ValueError(f"marked_action must be < the environment's {n_act} actions (or -1), got {cfg.marked_action}")
    shape = _nets.obs_shape(env, env_params)
    obs_dim = _nets.obs_size(env, env_params)
    net = q_network(cfg, n_act, shape)
    _, unravel = ravel_pytree(net.init(jax.random.key(0), jnp.zeros((obs_dim,), jnp.float32)))
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.learning_rate, eps=1e-8))
    bandit = _nets.is_deep_bandit(env)
    store_noise = sch is not None and cfg.noise_timing == "store"
    replay_noise = sch is not None and cfg.noise_timing == "replay"
    points, tf, batch = cfg.curve_points, cfg.train_freq, cfg.batch_size
    n_blocks, n_grad = cfg.steps // tf, cfg.n_gradient_steps
    first_update = cfg.learning_starts // tf  # the block of the first gradient step
    targets_at = cfg.target_update_interval

    def q_values(flat: jax.Array, obs: jax.Array) -> jax.Array:
        return net.apply(unravel(flat), obs)

    def q_taken(flat: jax.Array, obs: jax.Array, action: jax.Array) -> jax.Array:
        return jnp.take_along_axis(q_values(flat, obs), action[..., None], axis=-1)[..., 0]

    def td_target(target: jax.Array, reward, next_obs, terminal) -> jax.Array:
        return reward + (1.0 - terminal) * cfg.gamma * jnp.max(q_values(target, next_obs), axis=-1)

    def env_step(carry: _Carry, t: jax.Array, u_eps, u_act, k_step, k_noise, noise) -> _Carry:
        greedy = jnp.argmax(q_values(carry.params, carry.obs)).astype(jnp.int32)
        random_action = jnp.minimum((u_act * n_act).astype(jnp.int32), n_act - 1)
        explore = (t < cfg.learning_starts) | (u_eps < epsilon(cfg, t))
        action = jnp.where(explore, random_action, greedy)
        st = _nets.env_step(env, k_step, carry.env_state, action, env_params)
        terminal = st.terminated.astype(jnp.float32)
        reward, scheme_state, actions = st.reward, carry.scheme, carry.actions
        if store_noise:

            def noised(state):
                q = q_taken(carry.params, carry.obs, action)
                y = td_target(carry.target, st.reward, st.final_obs, terminal)
                v = jnp.abs(y - q)[None]
                marked = (action == cfg.marked_action)[None]
                key = jax.random.fold_in(k_noise, t)
                state, r_used = sch.apply(scheme, state, v, st.reward[None], key, noise, marked)
                return state, r_used[0]

            scheme_state, reward = jax.lax.cond(
                t >= cfg.learning_starts, noised, lambda state: (state, st.reward), scheme_state
            )
        if cfg.noise_timing == "store":  # a stored transition after learning_starts is a learned one
            actions = _nets.log_actions(actions, action[None], (reward - st.reward)[None], t >= cfg.learning_starts)
        row = jnp.concatenate([carry.obs, st.final_obs, jnp.stack([action.astype(jnp.float32), reward, terminal])])
        buffer = jax.lax.dynamic_update_slice(carry.buffer, row[None], (t % cfg.buffer_size, 0))
        done = st.terminated | st.truncated
        logs = _nets.log_episode(carry.logs, _nets.stretch(t, cfg.steps, points), st.reward, done)
        return carry._replace(
            buffer=buffer, obs=st.obs, env_state=st.state, scheme=scheme_state, logs=logs, actions=actions
        )

    def gradient_step(carry: _Carry, u: jax.Array, n_stored: jax.Array, k_sample, k_noise, noise, k_log) -> _Carry:
        high = jnp.minimum(n_stored, cfg.buffer_size)
        rows = carry.buffer[jax.random.randint(jax.random.fold_in(k_sample, u), (batch,), 0, high)]
        obs, next_obs = rows[:, :obs_dim], rows[:, obs_dim : 2 * obs_dim]
        action, reward, terminal = rows[:, -3].astype(jnp.int32), rows[:, -2], rows[:, -1]
        y = td_target(carry.target, reward, next_obs, terminal)
        # One forward pass gives both v = |y - Q(s, a)| (before the update) and the loss's gradient.
        q, pullback = jax.vjp(lambda flat: q_taken(flat, obs, action), carry.params)
        scheme_state, actions = carry.scheme, carry.actions
        if replay_noise:
            marked = action == cfg.marked_action
            key = jax.random.fold_in(k_noise, u)
            scheme_state, r_used = sch.apply(scheme, scheme_state, jnp.abs(y - q), reward, key, noise, marked)
            y = y + (r_used - reward)
            actions = _nets.log_actions(actions, action, r_used - reward)
        elif cfg.noise_timing == "replay":
            actions = _nets.log_actions(actions, action, jnp.zeros_like(reward))
        # d/dq of mean(huber(q - y)), delta 1 (torch's smooth_l1_loss): clip(q - y, -1, 1) / batch;
        # of mean((q - y)^2) (torch's mse_loss): 2 (q - y) / batch.
        error = jnp.clip(q - y, -1.0, 1.0) if cfg.loss == "huber" else 2.0 * (q - y)
        (grads,) = pullback(error / batch)
        updates, opt_state = tx.update(grads, carry.opt_state, carry.params)
        params = optax.apply_updates(carry.params, updates)
        logs = _nets.log_td(carry.logs, k_log, jnp.abs(y - q), action)
        return carry._replace(params=params, opt_state=opt_state, scheme=scheme_state, logs=logs, actions=actions)

    def train_one(key: jax.Array, noise: Any) -> TrainOutput:
        k_env, k_agent, k_noise = seeding.split_streams(key)
        k_init, k_act, k_sample = jax.random.split(k_agent, 3)
        k_reset, k_env = jax.random.split(k_env)
        obs, env_state = env.reset(k_reset, env_params)
        obs = _nets.flat_obs(obs)
        params, _ = ravel_pytree(net.init(k_init, jnp.zeros((obs_dim,), jnp.float32)))
        carry = _Carry(
            params=params,
            target=params,
            opt_state=tx.init(params),
            buffer=jnp.zeros((cfg.buffer_size, 2 * obs_dim + 3), jnp.float32),
            obs=obs,
            env_state=env_state,
            scheme=None if sch is None else sch.init(scheme),
            logs=_nets.init_logs(points),
            actions=_nets.init_action_logs(n_act),
        )

        def block(carry: _Carry, k: jax.Array):
            # The block's random numbers at once: exploration draws and the env steps' keys.
            u = jax.random.uniform(jax.random.fold_in(k_act, k), (2, tf))
            k_steps = jax.random.split(jax.random.fold_in(k_env, k), tf)

            def one(c: _Carry, j: jax.Array):
                return env_step(c, k * tf + j, u[0, j], u[1, j], k_steps[j], k_noise, noise), None

            carry, _ = jax.lax.scan(one, carry, jnp.arange(tf))
            n = (k + 1) * tf  # env steps taken, as SB3's num_timesteps when it trains
            # SB3 copies the target after every target_update_interval-th step; the parameters do
            # not change inside a block, so the copy at the block's end is the same copy.
            copy = n // targets_at > (n - tf) // targets_at
            carry = carry._replace(target=jnp.where(copy, carry.params, carry.target))

            def learn(carry: _Carry) -> _Carry:
                k_log = _nets.stretch(n - 1, cfg.steps, points)
                first = (k - first_update) * n_grad  # the index of the block's first gradient step

                def grad(c: _Carry, g: jax.Array) -> _Carry:
                    return gradient_step(c, first + g, n, k_sample, k_noise, noise, k_log)

                if n_grad == 1:
                    return grad(carry, 0)
                return jax.lax.scan(lambda c, g: (grad(c, g), None), carry, jnp.arange(n_grad))[0]

            return jax.lax.cond(n > cfg.learning_starts, learn, lambda c: c, carry), None

        carry, _ = jax.lax.scan(block, carry, jnp.arange(n_blocks))
        logs = carry.logs
        return TrainOutput(  # sums where the means go: _nets.finish divides them
            params=unravel(carry.params),
            scheme=carry.scheme,
            episode_returns=logs.return_sum,
            td_boring=logs.td_sum[0],
            td_interesting=logs.td_sum[1],
            td_count=logs.td_count,
            n_updates=jnp.asarray(cfg.n_updates, jnp.int32),
            episode_counts=logs.return_count,
            mean_episode_return=logs.return_total,
            noise_sq_by_action=carry.actions.noise_sq,
            learned_by_action=carry.actions.learned,
        )

    means = _nets.finish_fn(bandit)
    batched = jax.jit(jax.vmap(train_one), compiler_options=compiler_options)

    def train(keys: jax.Array, noise: Any = None) -> TrainOutput:
        n = _nets.check_keys(keys)
        noise = _nets.noise_or_none(noise, n, sch is not None)
        _nets.check_noise(noise, n)
        return means(batched(keys, noise))

    train.jitted = batched  # type: ignore[attr-defined]  # the training program (sums, before the means)
    return train


def estimate_bytes(
    cfg: DQNConfig, obs_shape: tuple[int, ...], n_actions: int, n_runs: int, *, calibration: int = 0
) -> int:
    """Bytes XLA needs to train ``n_runs`` runs at once (one compiled batch), within about 2x.

    The replay buffer dominates: ``buffer_size * (2 * obs + 3)`` float32 per run. Beside it each
    run holds its parameters about six times over (online, target, Adam's two moments, the
    gradient and the update), a batch's activations (forward passes of the online and target
    networks and the backward pass) and the scheme's calibration buffer and its sort
    (``calibration``: the scheme's ``K``, 0 without one).
    """
    if not isinstance(cfg, DQNConfig):
        raise ValueError(f"cfg must be a DQNConfig, got {type(cfg).__name__}")
    shape = tuple(int(d) for d in obs_shape)
    check_int("n_actions", n_actions, minimum=1)
    check_int("n_runs", n_runs, minimum=1)
    check_int("calibration", calibration, minimum=0)
    obs = math.prod(shape)
    net = q_network(cfg, n_actions, shape)
    n_params = ravel_pytree(net.init(jax.random.key(0), jnp.zeros((obs,), jnp.float32)))[0].size
    widths = _nets.activation_widths(net.torso, cfg.hidden, shape, n_actions)
    buffer = cfg.buffer_size * (2 * obs + 3)
    activations = 4 * cfg.batch_size * (2 * obs + widths)  # the sampled rows; two forward passes, a backward
    per_run = buffer + 6 * n_params + activations + 4 * calibration + cfg.train_freq * 8
    return int(4 * per_run * n_runs)


__all__ = [
    "LOSSES",
    "NOISE_TIMINGS",
    "TORSOS",
    "DQNConfig",
    "TrainOutput",
    "epsilon",
    "estimate_bytes",
    "greedy_actions",
    "make_train",
    "q_network",
]
