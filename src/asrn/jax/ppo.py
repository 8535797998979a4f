"""PPO with ASRN in JAX: a whole training run under one ``jit``, ``vmap``ped over seeds and conditions.

The agent is Stable-Baselines3's PPO at the consultant's settings (:class:`PPOConfig`; SB3's
defaults elsewhere): rollouts of ``n_steps`` transitions from each of ``n_envs`` environments,
GAE(lambda) advantages, ``n_epochs`` passes of shuffled minibatches (over all ``n_envs * n_steps``
transitions) of the clipped surrogate loss plus ``vf_coef`` times the value loss (minus
``ent_coef`` times the entropy), advantages normalised per minibatch, Adam (eps 1e-5) with the
gradient clipped to norm ``max_grad_norm``, separate MLPs for the policy and the value with SB3's
orthogonal init (or, for an image observation, the MinAtar paper's convolution shared by both:
:func:`asrn.jax._nets.resolve_torso`). A time-limit truncation bootstraps from the episode's last
observation, ``r + gamma V(s_final)``, as SB3 folds it into the reward.

The learning rate and the clip range are constant or linear in SB3's ``progress_remaining``
(SB3 zoo's ``lin_X``): for the update after the ``i``-th rollout, ``X * (1 - i * n_envs * n_steps /
steps)``, from just under ``X`` to 0 at the run's end, as SB3 sets them once per rollout.

``normalize=True`` is SB3's ``VecNormalize`` (the zoo's ``normalize: true``) inside the run: the
observations by a running mean and variance (every observation the envs return, reset ones
included, ``(obs - mean) / sqrt(var + 1e-8)`` clipped to +-10), the rewards divided by the
standard deviation of a running discounted return (``ret = gamma * ret + r`` with PPO's
``gamma``, as SB3 zoo passes it to VecNormalize; set to 0 at the end of an episode;
``r / sqrt(var_ret + 1e-8)`` clipped to +-10); both statistics start from SB3's ``RunningMeanStd``
(mean 0, variance 1, count 1e-4); the observations' are returned (:attr:`TrainOutput.obs_stats`)
so that an evaluation uses them frozen.

ASRN bins ``v = |delta_t|``, the one-step TD error GAE uses for the transition, computed
with the raw reward under the critic that scored the rollout, ``r_t + gamma (1 - done_t) V(s_{t+1})
- V(s_t)`` (``r_t + gamma V(s_final) - V(s_t)`` at a truncation). Only the raw ``r_t`` is recorded
and noised; the bootstrap term is added back unchanged, and the noised ``r'_t`` enters the returns
and advantages. Calibration counts rollout transitions, in time order (time major, the envs in
order within a step), from the second rollout on (the first is scored by an untrained critic: its
rewards pass unchanged and unrecorded). With ``normalize=True`` "raw" means not yet noised: ASRN
acts on the normalised reward, the one the critic learns and GAE uses, so that ``v`` and the
noise are in the critic's units (the raw reward beside a normalised ``V`` would mix two scales),
as the SB3 engine's :mod:`asrn.learners.onpolicy` does under ``VecNormalize``; the normaliser's
statistics are those of the environment's rewards, never of the noised ones.

One run is a ``lax.scan`` over rollouts; which rollout it is (the first skips the scheme) is the
scan index, shared by all seeds, so under ``vmap`` the branch stays a branch.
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
from asrn.jax._nets import ACTIVATIONS, TORSOS

SCHEDULES = ("constant", "linear")
"""How the learning rate and the clip range move over a run: constant, or linear to 0 (SB3 zoo's ``lin_X``)."""

NORM_CLIP, NORM_EPS, NORM_COUNT0 = 10.0, 1e-8, 1e-4
"""VecNormalize's ``clip_obs`` and ``clip_reward``, its ``epsilon``, and ``RunningMeanStd``'s first count."""


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters of the JAX PPO; the defaults are the SB3 engine's consultant settings
    (:data:`asrn.experiments.consultant.config.ALGORITHMS` ``["ppo"]``; SB3's defaults elsewhere)."""

    steps: int = 10240
    """Environment steps of training, all envs together (a multiple of ``n_envs * n_steps``)."""
    learning_rate: float = 3e-4
    learning_rate_schedule: str = "constant"
    """``"constant"``, or ``"linear"``: ``learning_rate * progress_remaining`` (SB3 zoo's ``lin_X``)."""
    n_steps: int = 256
    """Transitions per environment per rollout."""
    n_envs: int = 1
    """Environments stepped side by side (SB3's vectorised env); a rollout holds ``n_envs * n_steps``."""
    batch_size: int = 64
    """Minibatch size (divides ``n_envs * n_steps``)."""
    n_epochs: int = 10
    gamma: float = 0.9
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    clip_range_schedule: str = "constant"
    """``"constant"``, or ``"linear"``: ``clip_range * progress_remaining``."""
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    normalize: bool = False
    """SB3's ``VecNormalize`` (observations and rewards; see the module's docstring)."""
    net_width: int = 64
    net_depth: int = 2
    """The MLPs' hidden layers (``net_depth`` of ``net_width`` units; not used by the convolution)."""
    net_arch: tuple[int, ...] | None = None
    """The hidden widths, layer by layer, as SB3's ``net_arch`` (e.g. ``(120, 84)``); ``None``:
    ``net_depth`` layers of ``net_width``."""
    activation: str = "tanh"
    """The MLPs' activation: ``"tanh"`` (SB3's) or ``"relu"`` (gymnax-blines')."""
    torso: str = "auto"
    """``"auto"`` (the MinAtar paper's convolution for an image observation of rank 3, else MLPs),
    ``"mlp"`` (any observation, flattened) or ``"conv"``."""
    curve_points: int = 50
    """Stretches of equal env steps over which the logs (TD losses, episode returns) are averaged."""

    def __post_init__(self) -> None:
        for name in ("steps", "n_steps", "n_envs", "batch_size", "n_epochs", "net_width", "curve_points"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        check_int("net_depth", self.net_depth, minimum=0, strict=True)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("gae_lambda", self.gae_lambda, low=0.0, high=1.0)
        check_real("clip_range", self.clip_range, low=0.0, low_open=True)
        check_real("ent_coef", self.ent_coef, low=0.0)
        check_real("vf_coef", self.vf_coef, low=0.0)
        check_real("max_grad_norm", self.max_grad_norm, low=0.0, low_open=True)
        for name in ("learning_rate_schedule", "clip_range_schedule"):
            check_choice(name, getattr(self, name), SCHEDULES)
        check_choice("activation", self.activation, ACTIVATIONS)
        check_choice("torso", self.torso, TORSOS)
        if self.net_arch is not None:
            object.__setattr__(self, "net_arch", _nets.check_net_arch(self.net_arch))
        for name in ("normalize_advantage", "normalize"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.steps % self.n_steps:
            raise ValueError(f"steps must be a multiple of n_steps ({self.n_steps}), got {self.steps}")
        if self.steps % self.rollout_size:
            raise ValueError(
                f"steps must be a multiple of n_envs * n_steps ({self.n_envs} x {self.n_steps}), got {self.steps}"
            )
        if self.rollout_size % self.batch_size:
            what = "n_steps" if self.n_envs == 1 else "n_envs * n_steps"
            raise ValueError(f"batch_size must divide {what} ({self.rollout_size}), got {self.batch_size}")
        if self.normalize_advantage and self.batch_size < 2:
            raise ValueError("batch_size must be >= 2 with normalize_advantage (a std over the minibatch)")
        if self.curve_points > self.steps:
            raise ValueError(f"curve_points must be <= steps ({self.steps}), got {self.curve_points}")

    @property
    def hidden(self) -> tuple[int, ...]:
        if self.net_arch is not None:
            return self.net_arch
        return (self.net_width,) * self.net_depth

    @property
    def rollout_size(self) -> int:
        """Transitions per rollout, all envs together."""
        return self.n_envs * self.n_steps

    @property
    def n_rollouts(self) -> int:
        return self.steps // self.rollout_size

    @property
    def n_updates(self) -> int:
        """Gradient steps of the run."""
        return self.n_rollouts * self.n_epochs * (self.rollout_size // self.batch_size)

    def learned_transitions(self) -> int:
        """What ASRN's K counts over the run: rollout transitions from the second rollout on."""
        return self.steps - self.rollout_size

    def progress_remaining(self, rollout: jax.Array | int) -> jax.Array:
        """SB3's ``progress_remaining`` when it trains on rollout ``rollout`` (0-based): ``1 - steps done / steps``."""
        return 1.0 - jnp.asarray(rollout + 1, jnp.float32) * self.rollout_size / self.steps

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class RunningStats(NamedTuple):
    """SB3's ``RunningMeanStd``: a running mean and (population) variance of a stream of batches."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array
    """f32: the observations seen, plus the first count 1e-4."""


class Normalizer(NamedTuple):
    """VecNormalize's state within one run."""

    obs: RunningStats
    """Of the observations, f32[obs] each."""
    ret: RunningStats
    """Of the discounted returns, f32 scalars."""
    returns: jax.Array
    """f32[n_envs]: each env's discounted return so far."""


class TrainOutput(NamedTuple):
    """What a run returns; every leaf has a leading seed axis ``N``."""

    params: Any
    """The final actor-critic parameters."""
    scheme: Any
    """The final ``SchemeState`` (``None`` without a scheme)."""
    episode_returns: jax.Array
    """f32[N, curve_points]: mean return of the episodes that ended in each stretch (nan: none)."""
    td_boring: jax.Array
    """f32[N, curve_points]: mean ``|delta_t|`` with the reward learned from, over the rollout
    transitions with the boring action, per stretch (nan: none, or not the deep bandit)."""
    td_interesting: jax.Array
    """The same for the interesting action."""
    td_count: jax.Array
    """i32[N, 2, curve_points]: rollout transitions with action 0 / action 1 per stretch."""
    n_updates: jax.Array
    """i32[N]: gradient steps made."""
    episode_counts: jax.Array
    """i32[N, curve_points]: training episodes that ended in each stretch."""
    mean_episode_return: jax.Array
    """f32[N]: the mean (environment, never normalised) return of every training episode that ended
    in the run (the area under the learning curve, weighted by episodes; nan: none ended)."""
    noise_sq_by_action: jax.Array
    """f32[N, A]: sum of ``(r_used - r)^2`` over the learned transitions (from the second rollout
    on, what ASRN's ``K`` counts) with each action; zeros without a scheme; in normalised reward
    units with ``normalize``."""
    learned_by_action: jax.Array
    """i32[N, A]: how many learned transitions had each action (their sum is
    :meth:`PPOConfig.learned_transitions`)."""
    obs_stats: Any
    """The observation normaliser at the run's end (:class:`RunningStats`, leaves with the seed
    axis), to evaluate with; ``None`` without ``normalize``."""


class _Rollout(NamedTuple):
    obs: jax.Array
    """What the policy saw (normalised with ``normalize``)."""
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    reward: jax.Array
    """The reward before noise (normalised with ``normalize``)."""
    bootstrap: jax.Array
    """``gamma V(s_final)`` at a truncation, else 0 (SB3 folds it into the reward)."""
    done: jax.Array
    """f32: the episode ended (terminated or truncated) with this transition."""


class _Carry(NamedTuple):
    params: jax.Array
    """The actor-critic's parameters as one flat vector."""
    opt_state: Any
    obs: jax.Array
    """f32[n_envs, obs]: the next observation of each env, as the policy sees it."""
    env_state: Any
    scheme: Any
    logs: _nets.Logs
    actions: _nets.ActionLogs
    norm: Any


def actor_critic(cfg: PPOConfig, n_actions: int, obs_shape: tuple[int, ...] | None = None) -> _nets.ActorCritic:
    """The actor-critic for observations of ``obs_shape`` (``None``: flat rows, MLPs); it takes flat rows."""
    shape = () if obs_shape is None else tuple(obs_shape)
    torso = _nets.resolve_torso(cfg.torso, shape)
    return _nets.ActorCritic(
        hidden=cfg.hidden, n_actions=n_actions, torso=torso, obs_shape=shape, activation=cfg.activation
    )


def _n_actions_of(params: Any) -> int:
    inner = params["params"] if "params" in params else params
    if "pi" in inner:  # the shared convolution's heads
        return int(inner["pi"]["bias"].shape[-1])
    heads = sorted(inner, key=lambda name: int(name.rsplit("_", 1)[1]))
    return int(inner[heads[-2]]["bias"].shape[-1])  # the policy head (the value head is last)


def greedy_actions(
    cfg: PPOConfig, params: Any, obs: jax.Array, obs_shape: tuple[int, ...] | None = None, obs_stats: Any = None
) -> jax.Array:
    """The deterministic action (argmax of the policy logits) of one seed's ``params`` per observation.

    ``obs`` is ``[..., *obs_shape]``, or flat rows ``[..., obs]`` when ``obs_shape`` is ``None`` (a
    network with the convolution needs ``obs_shape``); with ``obs_stats`` (one seed's
    :attr:`TrainOutput.obs_stats`) the raw observations are normalised by them first.
    """
    obs = jnp.asarray(obs, jnp.float32)
    if obs_shape is not None:
        obs = _nets.flat_rows(obs, tuple(obs_shape))
    else:
        obs_shape = obs.shape[-1:]
        if _nets.has_conv(params):
            raise ValueError("greedy_actions needs obs_shape for a network with a convolution")
    if obs_stats is not None:
        obs = normalize_obs(obs_stats, obs)
    logits, _ = actor_critic(cfg, _n_actions_of(params), tuple(obs_shape)).apply(params, obs)
    return jnp.argmax(logits, axis=-1).astype(jnp.int32)


def gae(cfg: PPOConfig, rewards, values, dones, last_value) -> tuple[jax.Array, jax.Array]:
    """SB3's ``compute_returns_and_advantage`` for one rollout: ``(advantages, returns)``.

    ``rewards`` already hold any truncation bootstrap; ``dones[t]`` ends the episode after step t.
    Time is the first axis; any axes after it (the envs) are independent.
    """
    next_values = jnp.concatenate([values[1:], last_value[None]])
    not_done = 1.0 - dones
    deltas = rewards + cfg.gamma * next_values * not_done - values

    def back(gae_next, x):
        delta, nd = x
        g = delta + cfg.gamma * cfg.gae_lambda * nd * gae_next
        return g, g

    _, adv = jax.lax.scan(back, jnp.zeros_like(last_value, jnp.float32), (deltas, not_done), reverse=True)
    return adv, adv + values


def init_stats(shape: tuple[int, ...]) -> RunningStats:
    return RunningStats(jnp.zeros(shape, jnp.float32), jnp.ones(shape, jnp.float32), jnp.float32(NORM_COUNT0))


def update_stats(stats: RunningStats, x: jax.Array) -> RunningStats:
    """``RunningMeanStd.update`` with a batch ``x`` (first axis: the batch), Chan et al.'s parallel merge."""
    batch_mean, batch_var, n = jnp.mean(x, axis=0), jnp.var(x, axis=0), x.shape[0]
    delta = batch_mean - stats.mean
    total = stats.count + n
    m2 = stats.var * stats.count + batch_var * n + jnp.square(delta) * stats.count * n / total
    return RunningStats(stats.mean + delta * n / total, m2 / total, total)


def normalize_obs(stats: RunningStats, obs: jax.Array) -> jax.Array:
    """VecNormalize's ``normalize_obs`` (rows of flat observations)."""
    return jnp.clip((obs - stats.mean) / jnp.sqrt(stats.var + NORM_EPS), -NORM_CLIP, NORM_CLIP)


def make_train(
    cfg: PPOConfig,
    env: Any,
    env_params: Any,
    scheme: Any | None = None,
    *,
    compiler_options: dict[str, Any] | None = None,
):
    """The jitted ``train(keys [N], noise: NoiseParams with leaves f32[N] | None) -> TrainOutput``.

    As :func:`asrn.jax.dqn.make_train`: any gymnax-interface env with discrete actions,
    ``scheme`` a static ``SchemeParams`` or ``None`` (plain PPO), the condition the ``noise``
    argument, one value per seed (``None`` allowed without a scheme), ``keys`` typed
    ``jax.random`` keys; ``compiler_options`` go to :func:`jax.jit`. The seeds' initial parameters
    are drawn one seed after another (``lax.map``), so that the orthogonal init's QR is never
    jaxlib's batched CPU kernel (which can deadlock a 2-thread pool); a batch of seeds and one run
    per call (:class:`asrn.jax.experiment._JaxProgram`) both work.
    """
    if not isinstance(cfg, PPOConfig):
        raise ValueError(f"cfg must be a PPOConfig, got {type(cfg).__name__}")
    _nets.check_env(env, env_params)
    sch = None
    if scheme is not None:
        from asrn.jax import scheme as sch

        if not isinstance(scheme, sch.SchemeParams):
            raise ValueError(f"scheme must be an asrn.jax.scheme.SchemeParams or None, got {type(scheme).__name__}")
    n_act = _nets.n_actions(env, env_params)
    shape = _nets.obs_shape(env, env_params)
    obs_dim = _nets.obs_size(env, env_params)
    net = actor_critic(cfg, n_act, shape)
    _, unravel = ravel_pytree(net.init(jax.random.key(0), jnp.zeros((obs_dim,), jnp.float32)))
    # Adam without its learning rate, which is applied below (constant, or one value per rollout).
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.scale_by_adam(eps=1e-5))
    bandit = _nets.is_deep_bandit(env)
    points, n, n_envs, mb = cfg.curve_points, cfg.n_steps, cfg.n_envs, cfg.batch_size
    size = cfg.rollout_size
    n_minibatches = size // mb

    def forward(flat: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return net.apply(unravel(flat), obs)

    def env_keys(key: jax.Array) -> jax.Array:
        return key[None] if n_envs == 1 else jax.random.split(key, n_envs)

    def reset(key: jax.Array):
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(env_keys(key), env_params)
        return jax.vmap(_nets.flat_obs)(obs), state

    def step_envs(key: jax.Array, state: Any, action: jax.Array) -> _nets.EnvStep:
        return jax.vmap(lambda k, s, a: _nets.env_step(env, k, s, a, env_params))(env_keys(key), state, action)

    def normalized(norm: Normalizer, st: _nets.EnvStep):
        """VecNormalize's ``step_wait``: update, then normalise the observations and the reward."""
        obs_stats = update_stats(norm.obs, st.obs)
        returns = norm.returns * cfg.gamma + st.reward
        ret_stats = update_stats(norm.ret, returns)
        reward = jnp.clip(st.reward / jnp.sqrt(ret_stats.var + NORM_EPS), -NORM_CLIP, NORM_CLIP)
        done = st.terminated | st.truncated
        norm = Normalizer(obs_stats, ret_stats, jnp.where(done, 0.0, returns))
        return norm, normalize_obs(obs_stats, st.obs), normalize_obs(obs_stats, st.final_obs), reward

    def collect(carry: _Carry, k_act: jax.Array, k_env: jax.Array, u: jax.Array):
        keys_act = jax.random.split(k_act, n)
        keys_env = jax.random.split(k_env, n)
        t0 = u * size

        def step(c: _Carry, j: jax.Array):
            logits, value = forward(c.params, c.obs)
            action = jax.random.categorical(keys_act[j], logits).astype(jnp.int32)
            logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
            st = step_envs(keys_env[j], c.env_state, action)
            norm, next_obs, final_obs, reward = c.norm, st.obs, st.final_obs, st.reward
            if cfg.normalize:
                norm, next_obs, final_obs, reward = normalized(c.norm, st)
            _, final_value = forward(c.params, final_obs)
            bootstrap = jnp.where(st.truncated, cfg.gamma * final_value, 0.0)
            done = st.terminated | st.truncated
            logs = _nets.log_episode(c.logs, _nets.stretch(t0 + j * n_envs, cfg.steps, points), st.reward, done)
            tr = _Rollout(c.obs, action, logp, value, reward, bootstrap, done.astype(jnp.float32))
            return c._replace(obs=next_obs, env_state=st.state, logs=logs, norm=norm), tr

        carry, ro = jax.lax.scan(step, carry, jnp.arange(n))
        _, last_value = forward(carry.params, carry.obs)
        return carry, ro, last_value

    def loss_fn(flat, clip, obs, action, old_logp, adv, ret):
        logits, value = forward(flat, obs)
        logp_all = jax.nn.log_softmax(logits)
        logp = jnp.take_along_axis(logp_all, action[:, None], axis=-1)[:, 0]
        if cfg.normalize_advantage:
            adv = (adv - jnp.mean(adv)) / (jnp.std(adv, ddof=1) + 1e-8)
        ratio = jnp.exp(logp - old_logp)
        clipped = jnp.clip(ratio, 1.0 - clip, 1.0 + clip)
        policy_loss = -jnp.mean(jnp.minimum(adv * ratio, adv * clipped))
        value_loss = jnp.mean((ret - value) ** 2)
        entropy = -jnp.mean(jnp.sum(jnp.exp(logp_all) * logp_all, axis=-1))
        return policy_loss - cfg.ent_coef * entropy + cfg.vf_coef * value_loss

    def schedule(value: float, kind: str, u: jax.Array) -> Any:
        return value if kind == "constant" else value * cfg.progress_remaining(u)

    def update(carry: _Carry, ro: _Rollout, adv, ret, k_perm, u):
        lr = schedule(cfg.learning_rate, cfg.learning_rate_schedule, u)
        clip = schedule(cfg.clip_range, cfg.clip_range_schedule, u)
        # The rollout as one batch, time major (t * n_envs + env), as SB3's buffer flattens it.
        flat = jax.tree.map(lambda x: x.reshape((size,) + x.shape[2:]), (ro.obs, ro.action, ro.logp, adv, ret))

        def epoch(c: _Carry, key):
            order = jax.random.permutation(key, size).reshape(n_minibatches, mb)

            def minibatch(c: _Carry, idx):
                grads = jax.grad(loss_fn)(c.params, clip, *(x[idx] for x in flat))
                updates, opt_state = tx.update(grads, c.opt_state, c.params)
                params = optax.apply_updates(c.params, jax.tree.map(lambda g: -lr * g, updates))
                return c._replace(params=params, opt_state=opt_state), None

            return jax.lax.scan(minibatch, c, order)[0], None

        return jax.lax.scan(epoch, carry, jax.random.split(k_perm, cfg.n_epochs))[0]

    def init_params(key: jax.Array) -> jax.Array:
        k_init = jax.random.split(seeding.split_streams(key).agent, 3)[0]
        return ravel_pytree(net.init(k_init, jnp.zeros((obs_dim,), jnp.float32)))[0]

    def train_one(key: jax.Array, noise: Any, params: jax.Array) -> TrainOutput:
        k_env, k_agent, k_noise = seeding.split_streams(key)
        _, k_act, k_perm = jax.random.split(k_agent, 3)
        k_reset, k_env = jax.random.split(k_env)
        obs, env_state = reset(k_reset)
        norm = None
        if cfg.normalize:  # VecNormalize's reset: the first observations enter the statistics
            norm = Normalizer(update_stats(init_stats((obs_dim,)), obs), init_stats(()), jnp.zeros((n_envs,)))
            obs = normalize_obs(norm.obs, obs)
        carry = _Carry(
            params=params,
            opt_state=tx.init(params),
            obs=obs,
            env_state=env_state,
            scheme=None if sch is None else sch.init(scheme),
            logs=_nets.init_logs(points, n_envs),
            actions=_nets.init_action_logs(n_act),
            norm=norm,
        )

        def rollout(carry: _Carry, u: jax.Array):
            carry, ro, last_value = collect(carry, jax.random.fold_in(k_act, u), jax.random.fold_in(k_env, u), u)
            folded = ro.reward + ro.bootstrap
            next_values = jnp.concatenate([ro.value[1:], last_value[None]])
            delta = folded + cfg.gamma * next_values * (1.0 - ro.done) - ro.value  # GAE's, raw reward
            noise_r = jnp.zeros_like(ro.reward)
            scheme_state = carry.scheme
            if sch is not None:

                def noised(state):
                    # The rollout's transitions in time order, the envs in order within a step.
                    state, r_used = sch.apply(
                        scheme,
                        state,
                        jnp.abs(delta).reshape(-1),
                        ro.reward.reshape(-1),
                        jax.random.fold_in(k_noise, u),
                        noise,
                    )
                    return state, r_used.reshape(ro.reward.shape) - ro.reward

                # The first rollout was scored by an untrained critic: unchanged and unrecorded.
                scheme_state, noise_r = jax.lax.cond(u > 0, noised, lambda s: (s, noise_r), scheme_state)
            adv, ret = gae(cfg, folded + noise_r, ro.value, ro.done, last_value)
            k_log = _nets.stretch((u + 1) * size, cfg.steps, points)
            logs = _nets.log_td(carry.logs, k_log, jnp.abs(delta + noise_r).reshape(-1), ro.action.reshape(-1))
            actions = _nets.log_actions(carry.actions, ro.action.reshape(-1), noise_r.reshape(-1), u > 0)
            carry = carry._replace(scheme=scheme_state, logs=logs, actions=actions)
            return update(carry, ro, adv, ret, jax.random.fold_in(k_perm, u), u), None

        carry, _ = jax.lax.scan(rollout, carry, jnp.arange(cfg.n_rollouts))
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
            obs_stats=None if carry.norm is None else carry.norm.obs,
        )

    def train_all(keys: jax.Array, noise: Any) -> TrainOutput:
        # The initial parameters one seed after another (lax.map), not vmapped: the orthogonal
        # init's QR then runs unbatched, never jaxlib's batched CPU QR, which splits a batch over
        # the intra-op thread pool and can wait forever for it on a 2-core machine.
        return jax.vmap(train_one)(keys, noise, jax.lax.map(init_params, keys))

    means = _nets.finish_fn(bandit)
    batched = jax.jit(train_all, compiler_options=compiler_options)

    def train(keys: jax.Array, noise: Any = None) -> TrainOutput:
        n_seeds = _nets.check_keys(keys)
        noise = _nets.noise_or_none(noise, n_seeds, sch is not None)
        _nets.check_noise(noise, n_seeds)
        return means(batched(keys, noise))

    train.jitted = batched  # type: ignore[attr-defined]  # the training program (sums, before the means)
    return train


def estimate_bytes(
    cfg: PPOConfig, obs_shape: tuple[int, ...], n_actions: int, n_runs: int, *, calibration: int = 0
) -> int:
    """Bytes XLA needs to train ``n_runs`` runs at once (one compiled batch), within about 2x.

    Per run: the rollout (``n_envs * n_steps`` transitions of the observation and six floats:
    action, log-probability, value, reward, bootstrap, done) with its flat copy for the minibatches,
    the advantages and returns; the parameters about five times over (the parameters, Adam's two
    moments, the gradient, the update); a minibatch's activations (forward and backward); the
    scheme's calibration buffer and its sort (``calibration``: the scheme's ``K``, 0 without one).
    """
    if not isinstance(cfg, PPOConfig):
        raise ValueError(f"cfg must be a PPOConfig, got {type(cfg).__name__}")
    shape = tuple(int(d) for d in obs_shape)
    check_int("n_actions", n_actions, minimum=1)
    check_int("n_runs", n_runs, minimum=1)
    check_int("calibration", calibration, minimum=0)
    obs = math.prod(shape)
    net = actor_critic(cfg, n_actions, shape)
    n_params = ravel_pytree(net.init(jax.random.key(0), jnp.zeros((obs,), jnp.float32)))[0].size
    widths = _nets.activation_widths(net.torso, cfg.hidden, shape, n_actions) + 1  # the value head
    if net.torso == "mlp":
        widths += sum(cfg.hidden)  # separate policy and value networks
    rollout = cfg.rollout_size * (2 * obs + 14)
    per_run = rollout + 5 * n_params + 3 * cfg.batch_size * (obs + widths) + 4 * calibration
    return int(4 * per_run * n_runs)


__all__ = [
    "ACTIVATIONS",
    "SCHEDULES",
    "TORSOS",
    "Normalizer",
    "PPOConfig",
    "RunningStats",
    "TrainOutput",
    "actor_critic",
    "estimate_bytes",
    "gae",
    "greedy_actions",
    "make_train",
    "normalize_obs",
]
