"""What a consultant run on the JAX engine is: its settings, its conditions, its table's columns.

Everything here is plain data and imports no JAX: the command line checks a run's settings with
it before anything is created or compiled.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from asrn._io import UsageError
from asrn._validate import check_choice, check_int, check_real

ALGOS = ("dqn", "ppo")
VARIANTS = ("none", "uniform", "uniform-matched", "asrn")
"""The variants the consultant command runs on the JAX engine: a condition each, as numbers."""
ALLOCATIONS = ("inverted", "oracle-boring")
"""The allocation controls, at asrn's noise RMS (the dose-response study's ``--conditions``):
``inverted``, ASRN's per-bin noise in reverse bin order (most where ``|TD|`` is large);
``oracle-boring``, one sigma on the boring choice's learned transitions and none on the others."""
PROBES = {"inverted": "inverted-probe", "oracle-boring": "oracle-boring-probe"}
"""Each allocation control's probe: the same allocation at a known scale (inverted: ASRN's own
``N_b`` reversed; oracle-boring: sigma_matched on the boring choice), run at amount 1 on every
seed before it, so that the control's scale is the one that gives asrn's pooled noise RMS."""
ALL_VARIANTS = (*VARIANTS, *ALLOCATIONS, *PROBES.values())
REFUSED = {
    "normalized": "the JAX engine has no reward normalisation (VecNormalize); run it with --engine sb3",
    "qrdqn": "the JAX engine has no QR-DQN; run it with --engine sb3",
}
MATCHED = "uniform-matched"
SEED_LIMIT = 2**32
"""Seeds of the JAX engine are in ``[0, 2**32)`` (:data:`asrn.jax.seeding.SEED_LIMIT`)."""
JAX_DIR = "jax"
MATCHED_FILE = "matched_sigma.json"
OUTPUTS = ("run.json", "seeds.csv", "curves.npz", "summary.json", "consultant.png", "consultant-seeds.png")
ROW_COLUMNS = (
    "seed",
    "variant",
    "amount",
    "score",
    "success",
    "n_success",
    "n_runs",
    "td_boring_final",
    "td_interesting_final",
    "interesting_share_final",
    "asrn_calibrated",
    "asrn_noised",
    "asrn_noise_var_sum",
    "asrn_noise_rms",
    "reward_scale",
    "noise_asrn_scale",
    "noise_uniform_sigma",
    "noise_always_sigma",
    "noise_inverted",
    "noise_marked_only",
    "learned_boring",
    "learned_interesting",
    "noise_rms_boring",
    "noise_rms_interesting",
)
"""The columns of a run's row: the SB3 engine's (seed .. reward_scale), then the condition's numbers,
then where the noise went: the learned transitions with each choice (what ASRN's ``K`` counts) and
the RMS of the noise on each choice's rewards over them (``sqrt(sum (r' - r)^2 / learned)``, the
first ``K`` passing unchanged; nan for a choice never learned from)."""


@dataclass(frozen=True)
class JaxConsultantConfig:
    """One consultant run on the JAX engine. The environment, budget and ASRN fields mean what they
    mean in :class:`asrn.experiments.consultant.ConsultantConfig`; every field is a plain scalar, so
    that a sweep can set it."""

    algo: str = "dqn"
    """``"dqn"`` or ``"ppo"``."""
    steps: int = 0
    """Environment steps of training; 0: the SB3 engine's (6000 for DQN, 10240 for PPO)."""
    smoke: bool = False
    """A seconds-long run of the same code path: the SB3 engine's smoke budget and settings."""
    n_features: int = 8
    mu_boring: float = 0.0
    mu_interesting: float = 1.0
    sigma_interesting: float = 10.0
    episode_length: int = 100
    gamma: float = 0.9
    calibration: int = 0
    """ASRN K in learned transitions; 0: a tenth of the run's learned transitions (the SB3 engine's rule)."""
    n_bins: int = 10
    noise_timing: str = "replay"
    """DQN: when ASRN draws its noise (``"replay"`` or ``"store"``); PPO noises each rollout reward."""
    uniform_sigma: float = 0.1
    """Noise std of the paper's ``uniform`` variant (every reward, from the start)."""
    curve_points: int = 50
    """Points of the TD-loss curves."""
    eval_observations: int = 1000
    """Fresh observations on which the final greedy policy is judged."""
    chunk: int = 50
    """Seeds per compiled batch (and per file written): a killed run loses at most one chunk."""
    loss: str = "huber"
    """DQN's TD loss: ``"huber"`` (SB3's) or ``"mse"`` (the squared error); PPO takes only the default."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(
                f"algo must be one of {', '.join(ALGOS)} on the JAX engine, got {self.algo!r} "
                "(a2c, sac and td3 run with --engine sb3)"
            )
        check_int("steps", self.steps, minimum=0, strict=True)
        if not isinstance(self.smoke, bool):
            raise ValueError(f"smoke must be a bool, got {self.smoke!r}")
        if self.steps == 0:
            object.__setattr__(self, "steps", self._sb3().steps)
        if self.smoke:
            object.__setattr__(self, "curve_points", min(self.curve_points, 8))
            object.__setattr__(self, "eval_observations", min(self.eval_observations, 64))
        for name in ("n_features", "episode_length", "n_bins", "curve_points", "eval_observations", "chunk"):
            check_int(name, getattr(self, name), minimum=1, strict=True)
        if self.calibration != 0:
            check_int("calibration", self.calibration, minimum=self.n_bins, strict=True)
        check_real("mu_boring", self.mu_boring)
        check_real("mu_interesting", self.mu_interesting)
        check_real("sigma_interesting", self.sigma_interesting, low=0.0)
        check_real("gamma", self.gamma, low=0.0, high=1.0)
        check_real("uniform_sigma", self.uniform_sigma, low=0.0)
        check_choice("noise_timing", self.noise_timing, ("replay", "store"))
        check_choice("loss", self.loss, ("huber", "mse"))
        if self.algo != "dqn" and self.loss != "huber":
            raise ValueError(f"loss {self.loss!r} is a setting of DQN; PPO has no TD loss to change")
        if self.curve_points > self.steps:
            raise ValueError(
                f"--steps must be at least {self.curve_points} (curve_points: the points of the TD-loss curves), "
                f"got {self.steps}"
            )

    def _sb3(self) -> Any:
        """The SB3 engine's config of the same run (its budget, smoke settings and K rule)."""
        from asrn.experiments.consultant.config import ConsultantConfig

        return ConsultantConfig(
            algo=self.algo, steps=self.steps, smoke=self.smoke, calibration=self.calibration, n_bins=self.n_bins
        )

    def sb3_hyper(self) -> dict[str, Any]:
        """The SB3 engine's hyper-parameters of this run (``gamma`` included): what the JAX agent takes."""
        return {**self._sb3().hyper(), "gamma": self.gamma}

    @property
    def net_width(self) -> int:
        return 16 if self.smoke else 64

    def env_kwargs(self) -> dict[str, Any]:
        return {
            "n_features": self.n_features,
            "mu_boring": self.mu_boring,
            "mu_interesting": self.mu_interesting,
            "sigma_interesting": self.sigma_interesting,
            "episode_length": self.episode_length,
        }


@dataclass(frozen=True)
class Condition:
    """A variant at an amount of noise: its ``NoiseParams`` numbers (``asrn_scale``,
    ``uniform_sigma``, ``always_sigma``, ``inverted``, ``marked_only``; see :mod:`asrn.jax.scheme`)."""

    variant: str
    amount: float = 1.0

    def __post_init__(self) -> None:
        if self.variant in REFUSED:
            raise UsageError(f"variant {self.variant!r}: {REFUSED[self.variant]}")
        check_choice("variant", self.variant, ALL_VARIANTS)
        check_real("amount", self.amount, low=0.0)
        if self.variant in PROBES.values() and self.amount != 1.0:
            raise ValueError(f"{self.variant} runs at amount 1 only, got {self.amount}")

    @property
    def label(self) -> str:
        return self.variant if self.amount == 1.0 else f"{self.variant}@{self.amount:g}"

    def noise(self, config: JaxConsultantConfig, matched: float | dict[str, Any] | None) -> tuple[float, ...]:
        """The condition's five numbers. ``matched``: uniform-matched's sigma, or a matched-sigma
        record (:func:`asrn.experiments.consultant_jax.chunks.matched_record`) whose ``factors``
        scale the allocation controls to asrn's RMS (measured on their probes)."""
        c = float(self.amount)
        if self.variant == "none":
            return (0.0, 0.0, 0.0, 0.0, 0.0)
        if self.variant == "asrn":
            return (c, 0.0, 0.0, 0.0, 0.0)
        if self.variant == "uniform":
            return (0.0, 0.0, c * config.uniform_sigma, 0.0, 0.0)
        if self.variant == "inverted-probe":
            return (c, 0.0, 0.0, 1.0, 0.0)
        record = matched if isinstance(matched, dict) else {"matched_sigma": matched}
        if self.variant == "inverted":
            return (c * _factor(record, self.variant), 0.0, 0.0, 1.0, 0.0)
        sigma = record.get("matched_sigma")
        if sigma is None or not sigma > 0:
            raise ValueError(f"{self.variant} needs sigma_matched > 0, measured from the asrn runs")
        if self.variant == "oracle-boring-probe":
            return (0.0, c * sigma, 0.0, 0.0, 1.0)
        if self.variant == "oracle-boring":
            return (0.0, c * sigma * _factor(record, self.variant), 0.0, 0.0, 1.0)
        return (0.0, c * sigma, 0.0, 0.0, 0.0)


def _factor(record: dict[str, Any], variant: str) -> float:
    factor = (record.get("factors") or {}).get(variant)
    if factor is None or not factor > 0:
        raise ValueError(f"{variant} needs its scale factor > 0, measured from its probe's runs ({PROBES[variant]})")
    return float(factor)


def check_variants(variants: Sequence[str]) -> list[str]:
    """The variants in order without repeats; refused: an empty list, one the JAX engine lacks,
    uniform-matched without asrn."""
    out = list(dict.fromkeys(variants))
    if not out:
        raise UsageError("name at least one variant")
    for v in out:
        if v in ALLOCATIONS or v in PROBES.values():
            raise UsageError(
                f"variant {v!r} is an allocation control of the dose-response study: "
                "asrn consultant --engine jax --dose-response dqn --conditions asrn uniform inverted oracle-boring"
            )
        Condition(v)
    if MATCHED in out and "asrn" not in out:
        raise UsageError("variant uniform-matched needs the asrn variant in the same run (its sigma comes from it)")
    return out


def check_seeds(seeds: int, seed_start: int, option: str = "--seeds") -> tuple[int, int]:
    """``(seeds, seed_start)`` checked: a count >= 1 from a start, every seed in ``[0, 2**32)``
    (the range the JAX engine takes: :data:`SEED_LIMIT`)."""
    seeds = check_int(option, seeds, minimum=1)
    if isinstance(seed_start, bool) or not isinstance(seed_start, numbers.Integral) or not 0 <= seed_start < SEED_LIMIT:
        shown = repr(seed_start) if len(repr(seed_start)) <= 40 else repr(seed_start)[:37] + "..."
        raise ValueError(f"--seed-start must be an integer in [0, 2**32) (the seeds the JAX engine takes), got {shown}")
    start = int(seed_start)
    last = start + seeds - 1
    if last >= SEED_LIMIT:
        raise UsageError(f"the JAX engine takes seeds in [0, 2**32), got up to {last} (--seed-start + --seeds - 1)")
    return seeds, start


def asrn_fields(numbers: Sequence[float], calibrated: bool, noised: int, var_sum: float) -> dict[str, Any]:
    """The row's ASRN fields as the SB3 engine writes them: a condition with ASRN's noise off
    (``none``, the paper's ``uniform``, any amount 0) has no scheme there (``False, 0, 0.0, nan``);
    otherwise what the scheme did, its noise RMS ``sqrt(var_sum / noised)`` (nan before any)."""
    asrn_scale, uniform_sigma = numbers[0], numbers[1]
    if asrn_scale == 0.0 and uniform_sigma == 0.0:
        return {"asrn_calibrated": False, "asrn_noised": 0, "asrn_noise_var_sum": 0.0, "asrn_noise_rms": math.nan}
    rms = math.sqrt(var_sum / noised) if noised else math.nan
    return {
        "asrn_calibrated": bool(calibrated),
        "asrn_noised": int(noised),
        "asrn_noise_var_sum": float(var_sum),
        "asrn_noise_rms": rms,
    }


__all__ = [
    "ALGOS",
    "ALLOCATIONS",
    "ALL_VARIANTS",
    "PROBES",
    "MATCHED",
    "OUTPUTS",
    "ROW_COLUMNS",
    "SEED_LIMIT",
    "VARIANTS",
    "Condition",
    "JaxConsultantConfig",
    "asrn_fields",
    "check_seeds",
    "check_variants",
]
