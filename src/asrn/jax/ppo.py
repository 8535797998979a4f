"""PPO with ASRN in JAX: a whole training run under one ``jit``, ``vmap``ped over seeds and conditions.

The agent is Stable-Baselines3's PPO at the consultant's settings (:class:`PPOConfig`; SB3's
defaults elsewhere): rollouts of ``n_steps`` transitions from one environment, GAE(lambda)
advantages, ``n_epochs`` passes of shuffled minibatches of the clipped surrogate loss plus
``vf_coef`` times the value loss (minus ``ent_coef`` times the entropy), advantages normalised per
minibatch, Adam (eps 1e-5) with the gradient clipped to norm ``max_grad_norm``, separate tanh MLPs
for the policy and the value with SB3's orthogonal init. A time-limit truncation bootstraps from
the episode's last observation, ``r + gamma V(s_final)``, as SB3 folds it into the reward.

ASRN (SPEC 5) bins ``v = |delta_t|``, the one-step TD error GAE uses for the transition, computed
with the raw reward under the critic that scored the rollout, ``r_t + gamma (1 - done_t) V(s_{t+1})
- V(s_t)`` (``r_t + gamma V(s_final) - V(s_t)`` at a truncation). Only the raw ``r_t`` is recorded
and noised; the bootstrap term is added back unchanged, and the noised ``r'_t`` enters the returns
and advantages. Calibration counts rollout transitions, in time order, from the second rollout on
(the first is scored by an untrained critic: its rewards pass unchanged and unrecorded).

One run is a ``lax.scan`` over rollouts; which rollout it is (the first skips the scheme) is the
scan index, shared by all seeds, so under ``vmap`` the branch stays a branch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

from asrn._validate import check_int, check_real
from asrn.jax import _nets, seeding


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters of the JAX PPO; the defaults are the SB3 engine's consultant settings
    (:data:`asrn.experiments.consultant.config.ALGORITHMS` ``["ppo"]``; SB3's defaults elsewhere)."""

    steps: int = 10240
    """Environment steps of training (a multiple of ``n_steps``)."""
    learning_rate: float = 3e-4
    n_steps: int = 256
    """Transitions per rollout."""
    batch_size: int = 64
    """Minibatch size (divides ``n_steps``)."""
    n_epochs: int = 10
    gamma: float = 0.9
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    net_width: int = 64
    net_depth: int = 2
    curve_points: int = 50
    """Stretches of equal env steps over which the logs (TD losses, episode returns) are averaged."""

    def __post_init__(self) -> None:
        for name in ("steps", "n_steps", "batch_size", "n_epochs", "net_width", "curve_points"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        check_int("net_depth", self.net_depth, minimum=0, strict=True)
        check_real("learning_rate", self.learning_rate, low=0.0, low_open=True)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("gae_lambda", self.gae_lambda, low=0.0, high=1.0)
        check_real("clip_range", self.clip_range, low=0.0, low_open=True)
        check_real("ent_coef", self.ent_coef, low=0.0)
        check_real("vf_coef", self.vf_coef, low=0.0)
        check_real("max_grad_norm", self.max_grad_norm, low=0.0, low_open=True)
        if not isinstance(self.normalize_advantage, bool):
            raise ValueError(f"normalize_advantage must be a bool, got {self.normalize_advantage!r}")
        if self.steps % self.n_steps:
            raise ValueError(f"steps must be a multiple of n_steps ({self.n_steps}), got {self.steps}")
        if self.n_steps % self.batch_size:
            raise ValueError(f"batch_size must divide n_steps ({self.n_steps}), got {self.batch_size}")
        if self.normalize_advantage and self.batch_size < 2:
            raise ValueError("batch_size must be >= 2 with normalize_advantage (a std over the minibatch)")
        if self.curve_points > self.steps:
            raise ValueError(f"curve_points must be <= steps ({self.steps}), got {self.curve_points}")

    @property
    def hidden(self) -> tuple[int, ...]:
        return (self.net_width,) * self.net_depth

    @property
    def n_rollouts(self) -> int:
        return self.steps // self.n_steps

    @property
    def n_updates(self) -> int:
        """Gradient steps of the run."""
        return self.n_rollouts * self.n_epochs * (self.n_steps // self.batch_size)

    def learned_transitions(self) -> int:
        """What ASRN's K counts over the run: rollout transitions from the second rollout on (SPEC 5)."""
        return self.steps - self.n_steps

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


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


class _Rollout(NamedTuple):
    obs: jax.Array
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    reward: jax.Array
    """The raw reward."""
    bootstrap: jax.Array
    """``gamma V(s_final)`` at a truncation, else 0 (SB3 folds it into the reward)."""
    done: jax.Array
    """f32: the episode ended (terminated or truncated) with this transition."""


class _Carry(NamedTuple):
    params: jax.Array
    """The actor-critic's parameters as one flat vector."""
    opt_state: Any
    obs: jax.Array
    env_state: Any
    scheme: Any
    logs: _nets.Logs


def actor_critic(cfg: PPOConfig, n_actions: int) -> _nets.ActorCritic:
    return _nets.ActorCritic(hidden=cfg.hidden, n_actions=n_actions)


def _n_actions_of(params: Any) -> int:
    inner = params["params"] if "params" in params else params
    heads = sorted(inner, key=lambda name: int(name.rsplit("_", 1)[1]))
    return int(inner[heads[-2]]["bias"].shape[-1])  # the policy head (the value head is last)


def greedy_actions(cfg: PPOConfig, params: Any, obs: jax.Array) -> jax.Array:
    """The deterministic action (argmax of the policy logits) of one seed's ``params`` per row of ``obs``."""
    logits, _ = actor_critic(cfg, _n_actions_of(params)).apply(params, jnp.asarray(obs, jnp.float32))
    return jnp.argmax(logits, axis=-1).astype(jnp.int32)


def gae(cfg: PPOConfig, rewards, values, dones, last_value) -> tuple[jax.Array, jax.Array]:
    """SB3's ``compute_returns_and_advantage`` for one rollout: ``(advantages, returns)``.

    ``rewards`` already hold any truncation bootstrap; ``dones[t]`` ends the episode after step t.
    """
    next_values = jnp.concatenate([values[1:], last_value[None]])
    not_done = 1.0 - dones
    deltas = rewards + cfg.gamma * next_values * not_done - values

    def back(gae_next, x):
        delta, nd = x
        g = delta + cfg.gamma * cfg.gae_lambda * nd * gae_next
        return g, g

    _, adv = jax.lax.scan(back, jnp.zeros((), jnp.float32), (deltas, not_done), reverse=True)
    return adv, adv + values


def make_train(
    cfg: PPOConfig,
    env: Any,
    env_params: Any,
    scheme: Any | None = None,
    *,
    compiler_options: dict[str, Any] | None = None,
):
    """The jitted ``train(keys [N], noise: NoiseParams with leaves f32[N]) -> TrainOutput``.

    As :func:`asrn.jax.dqn.make_train`: ``scheme`` a static ``SchemeParams`` or ``None`` (plain
    PPO), the condition the ``noise`` argument, one value per seed; ``compiler_options`` go to
    :func:`jax.jit`.
    """
    if not isinstance(cfg, PPOConfig):
        raise ValueError(f"cfg must be a PPOConfig, got {type(cfg).__name__}")
    sch = None
    if scheme is not None:
        from asrn.jax import scheme as sch

        if not isinstance(scheme, sch.SchemeParams):
            raise ValueError(f"scheme must be an asrn.jax.scheme.SchemeParams or None, got {type(scheme).__name__}")
    n_act = _nets.n_actions(env, env_params)
    obs_dim = _nets.obs_size(env, env_params)
    net = actor_critic(cfg, n_act)
    _, unravel = ravel_pytree(net.init(jax.random.key(0), jnp.zeros((obs_dim,), jnp.float32)))
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.learning_rate, eps=1e-5))
    bandit = _nets.is_deep_bandit(env)
    points, n, mb = cfg.curve_points, cfg.n_steps, cfg.batch_size
    n_minibatches = n // mb

    def forward(flat: jax.Array, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        return net.apply(unravel(flat), obs)

    def collect(carry: _Carry, k_act: jax.Array, k_env: jax.Array, u: jax.Array):
        keys_act = jax.random.split(k_act, n)
        keys_env = jax.random.split(k_env, n)
        t0 = u * n

        def step(c: _Carry, j: jax.Array):
            logits, value = forward(c.params, c.obs)
            action = jax.random.categorical(keys_act[j], logits).astype(jnp.int32)
            logp = jax.nn.log_softmax(logits)[action]
            st = _nets.env_step(env, keys_env[j], c.env_state, action, env_params)
            _, final_value = forward(c.params, st.final_obs)
            bootstrap = jnp.where(st.truncated, cfg.gamma * final_value, 0.0)
            done = st.terminated | st.truncated
            logs = _nets.log_episode(c.logs, _nets.stretch(t0 + j, cfg.steps, points), st.reward, done)
            tr = _Rollout(c.obs, action, logp, value, st.reward, bootstrap, done.astype(jnp.float32))
            return c._replace(obs=st.obs, env_state=st.state, logs=logs), tr

        carry, ro = jax.lax.scan(step, carry, jnp.arange(n))
        _, last_value = forward(carry.params, carry.obs)
        return carry, ro, last_value

    def loss_fn(flat, obs, action, old_logp, adv, ret):
        logits, value = forward(flat, obs)
        logp_all = jax.nn.log_softmax(logits)
        logp = jnp.take_along_axis(logp_all, action[:, None], axis=-1)[:, 0]
        if cfg.normalize_advantage:
            adv = (adv - jnp.mean(adv)) / (jnp.std(adv, ddof=1) + 1e-8)
        ratio = jnp.exp(logp - old_logp)
        clipped = jnp.clip(ratio, 1.0 - cfg.clip_range, 1.0 + cfg.clip_range)
        policy_loss = -jnp.mean(jnp.minimum(adv * ratio, adv * clipped))
        value_loss = jnp.mean((ret - value) ** 2)
        entropy = -jnp.mean(jnp.sum(jnp.exp(logp_all) * logp_all, axis=-1))
        return policy_loss - cfg.ent_coef * entropy + cfg.vf_coef * value_loss

    def update(carry: _Carry, ro: _Rollout, adv, ret, k_perm):
        def epoch(c: _Carry, key):
            order = jax.random.permutation(key, n).reshape(n_minibatches, mb)

            def minibatch(c: _Carry, idx):
                grads = jax.grad(loss_fn)(c.params, ro.obs[idx], ro.action[idx], ro.logp[idx], adv[idx], ret[idx])
                updates, opt_state = tx.update(grads, c.opt_state, c.params)
                return c._replace(params=optax.apply_updates(c.params, updates), opt_state=opt_state), None

            return jax.lax.scan(minibatch, c, order)[0], None

        return jax.lax.scan(epoch, carry, jax.random.split(k_perm, cfg.n_epochs))[0]

    def train_one(key: jax.Array, noise: Any) -> TrainOutput:
        k_env, k_agent, k_noise = seeding.split_streams(key)
        k_init, k_act, k_perm = jax.random.split(k_agent, 3)
        k_reset, k_env = jax.random.split(k_env)
        obs, env_state = env.reset(k_reset, env_params)
        params, _ = ravel_pytree(net.init(k_init, jnp.zeros((obs_dim,), jnp.float32)))
        carry = _Carry(
            params=params,
            opt_state=tx.init(params),
            obs=_nets.flat_obs(obs),
            env_state=env_state,
            scheme=None if sch is None else sch.init(scheme),
            logs=_nets.init_logs(points),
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
                    state, r_used = sch.apply(
                        scheme, state, jnp.abs(delta), ro.reward, jax.random.fold_in(k_noise, u), noise
                    )
                    return state, r_used - ro.reward

                # The first rollout was scored by an untrained critic: unchanged and unrecorded.
                scheme_state, noise_r = jax.lax.cond(u > 0, noised, lambda s: (s, noise_r), scheme_state)
            adv, ret = gae(cfg, folded + noise_r, ro.value, ro.done, last_value)
            k_log = _nets.stretch((u + 1) * n, cfg.steps, points)
            logs = _nets.log_td(carry.logs, k_log, jnp.abs(delta + noise_r), ro.action)
            carry = carry._replace(scheme=scheme_state, logs=logs)
            return update(carry, ro, adv, ret, jax.random.fold_in(k_perm, u)), None

        carry, _ = jax.lax.scan(rollout, carry, jnp.arange(cfg.n_rollouts))
        logs = carry.logs
        td = _nets.mean_or_nan(logs.td_sum, logs.td_count)
        if not bandit:
            td = jnp.full_like(td, jnp.nan)
        return TrainOutput(
            params=unravel(carry.params),
            scheme=carry.scheme,
            episode_returns=_nets.mean_or_nan(logs.return_sum, logs.return_count),
            td_boring=td[0],
            td_interesting=td[1],
            td_count=logs.td_count,
            n_updates=jnp.asarray(cfg.n_updates, jnp.int32),
        )

    batched = jax.jit(jax.vmap(train_one), compiler_options=compiler_options)

    def train(keys: jax.Array, noise: Any) -> TrainOutput:
        if jnp.ndim(keys) != 1:
            raise ValueError(f"keys must be a 1-D array of keys (one per seed), got shape {jnp.shape(keys)}")
        _nets.check_noise(noise, int(jnp.shape(keys)[0]))
        return batched(keys, noise)

    train.jitted = batched  # type: ignore[attr-defined]
    return train


__all__ = ["PPOConfig", "TrainOutput", "actor_critic", "gae", "greedy_actions", "make_train"]
