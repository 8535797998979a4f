"""One consultant run: train a learner of one variant on the deep bandit, record its TD losses on
boring and interesting transitions, and judge its final greedy policy on fresh observations.

The TD loss of a learned transition is ``|y' - Q(s,a)|`` (``|delta_t|`` on-policy) with the reward
the learner actually learned from (the noised one under ASRN), as the paper's fig 3 records the
loss of the update made; it comes from the learner's own record of each batch
(``record_td=True``, :class:`asrn.learners.TDBatch`). QR-DQN has no such record: its TD error is
that of the mean of the quantiles, ``|mean_j y_j - mean_j theta_j(s,a)|``, computed after each of
its gradient steps on a batch drawn from its replay buffer with a generator of the run's own (the
same distribution as the batch it learned from; the learner's own random streams are untouched).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asrn.experiments.consultant.config import CHOICES, ConsultantConfig, curve_columns, interesting_choices
from asrn.experiments.deep import make_model, noise_record, stream_seed, user_seed
from asrn.experiments.deep import make_vec_env as _one_env

_EVAL_STREAM = 0xE7A1
_PROBE_STREAM = 0x9D0B


def make_vec_env(config: ConsultantConfig, variant: str, seed: int) -> Any:
    """The training env of ``variant``: the deep bandit (discrete or continuous), one copy."""
    from asrn.envs.deep_bandit import ContinuousDeepBanditEnv, DeepBanditEnv

    env_cls = ContinuousDeepBanditEnv if config.algorithm.env == "continuous" else DeepBanditEnv
    return _one_env(lambda: env_cls(**config.env_kwargs()), variant, config, seed, config.gamma)


def build_model(config: ConsultantConfig, variant: str, seed: int) -> Any:
    import asrn.learners

    env = make_vec_env(config, variant, seed)
    kwargs = config.hyper()
    extra = config.algorithm.variant_policy.get(variant)
    if extra:
        kwargs["policy_kwargs"] = {"net_arch": config.net_arch, **extra}
    if variant != "qrdqn":
        kwargs["record_td"] = True
        if not config.algorithm.on_policy:
            kwargs["noise_timing"] = config.noise_timing
    learner = getattr(asrn.learners, config.algorithm.learner)
    return make_model(learner, variant, env, config, seed, **kwargs)


def greedy_score(model: Any, config: ConsultantConfig, seed: int) -> float:
    """Fraction of fresh observations on which the final deterministic policy picks the interesting choice."""
    rng = np.random.default_rng(stream_seed(seed, _EVAL_STREAM))
    obs = rng.uniform(-1.0, 1.0, size=(config.eval_observations, config.n_features)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    return float(interesting_choices(actions, config.algorithm.env == "continuous").mean())


def run_unit(config: ConsultantConfig, variant: str, seed: int | np.random.SeedSequence) -> dict[str, Any]:
    """One run: its scalar results, the TD-loss curves as ``td_<choice>_<k>`` columns included."""
    import torch as th

    from asrn.experiments.consultant.recorder import TDCurveRecorder

    config.check_variant(variant)
    seed = user_seed(seed)
    th.set_num_threads(config.torch_threads)
    model = build_model(config, variant, seed)
    recorder = TDCurveRecorder(
        config.steps,
        config.curve_points,
        continuous=config.algorithm.env == "continuous",
        probe_seed=stream_seed(seed, _PROBE_STREAM) if variant == "qrdqn" else None,
    )
    model.learn(config.steps, callback=recorder)
    score = greedy_score(model, config, seed)
    curves = recorder.curves()
    tail = max(1, config.curve_points // 10)
    scheme = getattr(model, "asrn_scheme", None)
    out: dict[str, Any] = {
        "score": score,
        "success": bool(score > 0.5),
        "n_success": int(score > 0.5),
        "n_runs": 1,
        "td_boring_final": _nanmean(curves[0, -tail:]),
        "td_interesting_final": _nanmean(curves[1, -tail:]),
        "interesting_share_final": recorder.interesting_share(tail),
        "asrn_calibrated": bool(scheme is not None and scheme.calibrated),
        **noise_record(model),
        "reward_scale": _reward_scale(model),
    }
    out.update(zip(curve_columns(config.curve_points), curves.reshape(-1).tolist(), strict=True))
    return out


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _reward_scale(model: Any) -> float:
    """``normalized``: the std the rewards were divided by at the end (TD losses are in those units); else 1."""
    venv = model.get_vec_normalize_env()
    if venv is None:
        return 1.0
    return float(np.sqrt(venv.ret_rms.var + venv.epsilon))


__all__ = ["CHOICES", "curve_columns", "greedy_score", "interesting_choices", "run_unit", "user_seed"]
