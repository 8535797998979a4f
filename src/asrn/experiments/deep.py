"""What the deep experiments (the consultant and the drive) share: one config base with one
naming, the reward treatments ("variants") and how each is built (its environment and its
learner), the seeds (SB3's, a sweep unit's), a sweep unit's config, and the deep extra's check.

Variants (the paper's, and the controls a reviewer would ask for):

- ``none``: raw rewards;
- ``uniform``: the paper's non-adaptive baseline, ``Normal(r, uniform_sigma^2)`` for every reward
  (default sigma 0.1), added by an environment wrapper
  (:class:`asrn.envs.wrappers.UniformRewardNoise`) with a generator of its own;
- ``uniform-matched``: the control for the *amount* of noise: ASRN's own plumbing and timing
  (calibration, then noise at replay), with every bin's noise equal to ``matched_sigma``, the RMS
  noise that ASRN added in the ASRN runs of the same experiment and budget
  (:func:`matched_sigma`; ``ASRNConfig(uniform_sigma=...)``), so that only the adaptivity differs;
- ``normalized``: Stable-Baselines3's ``VecNormalize(norm_obs=False, norm_reward=True)``, no noise:
  the common fix for reward scale, which does not equalise variance between areas;
- ``asrn``: the learner noises rewards by bin;
- ``qrdqn``: sb3-contrib's QR-DQN, no noise (a DQN-only control, distributional RL).

Seeds: a user seed is any integer in ``[0, 2^63)``; the 32-bit seed SB3 needs is derived from it
through :class:`numpy.random.SeedSequence` (:func:`sb3_seed`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from asrn._validate import check_choice, check_int, check_real, check_seed
from asrn.scheme import ASRNConfig

VARIANTS = ("none", "uniform", "uniform-matched", "normalized", "asrn", "qrdqn")
"""Every reward treatment; an experiment offers a subset (the drive has no ``qrdqn``)."""
NOISE_TIMINGS = ("replay", "store")
_SB3_STREAM = 0x5EED
_UNIFORM_STREAM = 0x0F0F


@dataclass(frozen=True)
class DeepConfig:
    """Settings every deep experiment shares (one naming for all; experiments add their own)."""

    steps: int = 20000
    """Environment steps of training."""
    uniform_sigma: float = 0.1
    """Noise std of the ``uniform`` variant (the paper's 0.1)."""
    matched_sigma: float = 0.0
    """Noise std of the ``uniform-matched`` variant: the RMS noise ASRN added in the ASRN runs of
    the same experiment (:func:`matched_sigma`); 0 means not measured yet (the variant refuses it)."""
    calibration: int = 0
    """ASRN K in learned transitions; 0: a tenth of the run's learned transitions."""
    n_bins: int = 10
    """ASRN bins."""
    noise_timing: str = "replay"
    """When ASRN draws its noise: ``"replay"`` or ``"store"`` (see :mod:`asrn.learners.dqn`)."""
    net_width: int = 64
    """Units per hidden layer."""
    net_depth: int = 2
    """Hidden layers."""
    torch_threads: int = 1
    """Torch intra-op threads per run (runs are parallelised over processes, not threads)."""

    def __post_init__(self) -> None:
        check_int("steps", self.steps, minimum=1, strict=True)
        check_real("uniform_sigma", self.uniform_sigma, low=0.0)
        check_real("matched_sigma", self.matched_sigma, low=0.0)
        check_int("n_bins", self.n_bins, minimum=1, strict=True)
        if self.calibration != 0:
            check_int("calibration", self.calibration, minimum=self.n_bins, strict=True)
        check_choice("noise_timing", self.noise_timing, NOISE_TIMINGS)
        check_int("net_width", self.net_width, minimum=1, strict=True)
        check_int("net_depth", self.net_depth, minimum=0, strict=True)
        check_int("torch_threads", self.torch_threads, minimum=1, strict=True)

    @property
    def net_arch(self) -> list[int]:
        return [self.net_width] * self.net_depth

    def learned_transitions(self) -> int:
        """Transitions the learner learns from over the run (what ASRN's K counts)."""
        return self.steps

    @property
    def asrn_calibration(self) -> int:
        """ASRN's K: ``calibration``, or a tenth of the learned transitions when it is 0."""
        if self.calibration:
            return self.calibration
        return max(self.learned_transitions() // 10, self.n_bins)


def require_deep(what: str, modules: tuple[str, ...] = ("torch", "stable_baselines3")) -> None:
    """Refuse (:class:`~asrn._io.UsageError`) to run ``what`` without the modules of the deep extra."""
    import importlib.util

    from asrn._io import UsageError

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise UsageError(f"{what} needs {', '.join(missing)}: pip install 'asrn[deep]'")


def check_variant(variant: str, config: DeepConfig, allowed: tuple[str, ...] = VARIANTS) -> str:
    """``variant`` if it is one of ``allowed`` and its settings are complete."""
    check_choice("variant", variant, allowed)
    if variant == "uniform-matched" and not config.matched_sigma > 0:
        raise ValueError(
            "variant 'uniform-matched' needs matched_sigma > 0: the RMS noise of the ASRN runs "
            "(run the asrn variant first; see asrn.experiments.deep.matched_sigma)"
        )
    return variant


def asrn_config(variant: str, config: DeepConfig) -> ASRNConfig | None:
    """The learner's ASRN settings: ASRN for ``asrn``, equal noise in every bin for
    ``uniform-matched``, ``None`` (off) for every other variant."""
    if variant == "asrn":
        return ASRNConfig(calibration=config.asrn_calibration, n_bins=config.n_bins)
    if variant == "uniform-matched":
        return ASRNConfig(calibration=config.asrn_calibration, n_bins=config.n_bins, uniform_sigma=config.matched_sigma)
    return None


def sb3_seed(seed: int | np.random.SeedSequence) -> int:
    """The 32-bit seed SB3 takes, derived from a user seed (or a sweep's SeedSequence)."""
    if not isinstance(seed, np.random.SeedSequence):
        seed = np.random.SeedSequence(check_seed(seed), spawn_key=(_SB3_STREAM,))
    return int(seed.generate_state(1)[0] & 0x7FFFFFFF)


def user_seed(seed: int | np.random.SeedSequence) -> int:
    """A run's integer seed: a bare seed as it is, a sweep's SeedSequence reduced to 63 bits."""
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(1, np.uint64)[0] >> np.uint64(1))
    return int(seed)


def config_part(params: Any, config_class: type) -> Any:
    """The ``config_class`` part of a sweep unit's parameters (a subclass of it with the unit's
    own fields added: the variant, say)."""
    return config_class(**{name: getattr(params, name) for name in config_class.__dataclass_fields__})


def stream_seed(seed: int, stream: int) -> int:
    """A 32-bit seed for one more stream of a run (an env wrapper, evaluation episodes)."""
    ss = np.random.SeedSequence(check_seed(seed), spawn_key=(check_int("stream", stream, minimum=0),))
    return int(ss.generate_state(1)[0])


def wrap_env(env: Any, variant: str, config: DeepConfig, seed: int) -> Any:
    """The training environment of ``variant``: ``uniform`` adds its noise wrapper outermost."""
    if variant != "uniform":
        return env
    from asrn.envs.wrappers import UniformRewardNoise

    return UniformRewardNoise(env, sigma=config.uniform_sigma, seed=stream_seed(seed, _UNIFORM_STREAM))


def wrap_vec_env(venv: Any, variant: str, gamma: float) -> Any:
    """The vectorised environment of ``variant``: ``normalized`` adds reward normalisation."""
    if variant != "normalized":
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=gamma)


def make_vec_env(make: Callable[[], Any], variant: str, config: DeepConfig, seed: int, gamma: float) -> Any:
    """The one training environment of ``variant``: ``make()``'s environment with the variant's
    wrapper (:func:`wrap_env`) in a ``DummyVecEnv``, and its vectorised wrapper
    (:func:`wrap_vec_env`, discounting with ``gamma``) around that."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    return wrap_vec_env(DummyVecEnv([lambda: wrap_env(make(), variant, config, seed)]), variant, gamma)


def vec_normalize_state(venv: Any) -> dict[str, Any] | None:
    """Plain-data state of a ``VecNormalize`` (reward statistics) for a JSON checkpoint; else None."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(venv, VecNormalize):
        return None
    rms = venv.ret_rms
    return {
        "mean": np.asarray(rms.mean).tolist(),
        "var": np.asarray(rms.var).tolist(),
        "count": float(rms.count),
        "returns": np.asarray(venv.returns).tolist(),
    }


def set_vec_normalize_state(venv: Any, state: Mapping[str, Any] | None) -> None:
    """Restore what :func:`vec_normalize_state` saved (a no-op for ``None``)."""
    if state is None:
        return
    rms = venv.ret_rms
    rms.mean = np.asarray(state["mean"], dtype=np.float64).reshape(np.shape(rms.mean))
    rms.var = np.asarray(state["var"], dtype=np.float64).reshape(np.shape(rms.var))
    rms.count = check_real("count", state["count"], low=0.0)
    venv.returns = np.asarray(state["returns"], dtype=np.float64).reshape(np.shape(venv.returns))


def noise_record(model: Any) -> dict[str, float | int]:
    """What a run reports of the noise its learner added (for :func:`matched_sigma`)."""
    scheme = getattr(model, "asrn_scheme", None)
    if scheme is None:
        return {"asrn_noised": 0, "asrn_noise_var_sum": 0.0, "asrn_noise_rms": float("nan")}
    return {
        "asrn_noised": scheme.noised,
        "asrn_noise_var_sum": scheme.noise_var_sum,
        "asrn_noise_rms": scheme.noise_rms,
    }


def matched_sigma(records: Iterable[Mapping[str, Any]]) -> float:
    """The ``uniform-matched`` sigma: the RMS of ``N_b`` over every reward noised in the given ASRN
    runs, pooled (``sqrt(sum of N_b^2 / number noised)``), from each run's :func:`noise_record`."""
    noised, var_sum = 0, 0.0
    for rec in records:
        noised += int(rec["asrn_noised"])
        var_sum += float(rec["asrn_noise_var_sum"])
    if noised == 0:
        raise ValueError("no noised rewards in the given ASRN runs: cannot match their noise")
    return float(np.sqrt(var_sum / noised))


def make_model(
    algo: type,
    variant: str,
    env: Any,
    config: DeepConfig,
    seed: int | np.random.SeedSequence,
    **algo_kwargs: Any,
) -> Any:
    """The learner of ``variant``: ``algo`` (an asrn SB3 class) with its ASRN settings, or QR-DQN.

    ``algo_kwargs`` are the algorithm's own hyper-parameters; the policy's net is ``config.net_arch``
    and the SB3 seed is derived from ``seed`` (:func:`sb3_seed`).
    """
    common = {
        "policy_kwargs": {"net_arch": config.net_arch},
        "seed": sb3_seed(seed),
        "device": "cpu",
        "verbose": 0,
        **algo_kwargs,
    }
    if variant == "qrdqn":
        from sb3_contrib import QRDQN

        from asrn.learners._sb3 import quiet_logger

        model = QRDQN("MlpPolicy", env, **common)
        model.set_logger(quiet_logger(model.verbose))  # SB3's default logger leaves a folder in $TMPDIR
        return model
    if config.calibration:  # K the user chose: warned of if it fits within the first gradient steps
        return algo("MlpPolicy", env, asrn=asrn_config(variant, config), **common)
    import warnings

    from asrn.learners.calibration import EarlyFitWarning

    with warnings.catch_warnings():  # K is a tenth of the run by rule: early only in a run too short to matter
        warnings.simplefilter("ignore", EarlyFitWarning)
        return algo("MlpPolicy", env, asrn=asrn_config(variant, config), **common)


__all__ = [
    "NOISE_TIMINGS",
    "VARIANTS",
    "DeepConfig",
    "asrn_config",
    "check_seed",
    "check_variant",
    "config_part",
    "make_model",
    "make_vec_env",
    "matched_sigma",
    "noise_record",
    "require_deep",
    "sb3_seed",
    "set_vec_normalize_state",
    "stream_seed",
    "user_seed",
    "vec_normalize_state",
    "wrap_env",
    "wrap_vec_env",
]
