"""Environments: the two-armed bandit (tabular) and its registered Gymnasium ids."""

from gymnasium.envs.registration import register, registry

from asrn.envs.bandit import LEFT, RIGHT, BanditArms, TwoArmedBanditEnv, VectorBandit

ENV_IDS: list[str] = []
"""Every Gymnasium id this package registers (each is run through ``check_env`` in the tests)."""


def _register(env_id: str, entry_point: str, **kwargs) -> None:
    ENV_IDS.append(env_id)
    if env_id not in registry:
        register(id=env_id, entry_point=entry_point, kwargs=kwargs)


_register("asrn/TwoArmedBandit-v0", "asrn.envs.bandit:TwoArmedBanditEnv", sigma_left=0.5, sigma_right=7.0)
_register("asrn/BrokenArmedBandit-v0", "asrn.envs.bandit:TwoArmedBanditEnv", sigma_left=0.0, sigma_right=10.0)
_register("asrn/DeepBandit-v0", "asrn.envs.deep_bandit:DeepBanditEnv")
_register("asrn/ContinuousDeepBandit-v0", "asrn.envs.deep_bandit:ContinuousDeepBanditEnv")

__all__ = ["ENV_IDS", "LEFT", "RIGHT", "BanditArms", "TwoArmedBanditEnv", "VectorBandit"]
