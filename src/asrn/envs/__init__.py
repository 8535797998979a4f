"""Environments: the two-armed bandit (tabular), the deep bandits, and their Gymnasium ids.

Importing :mod:`asrn` (or this package) registers every id in :data:`ENV_IDS` under the ``asrn/``
namespace, as ``ale_py`` and ``highway_env`` do; entry points are strings, so no environment
module beyond the tabular bandit is imported until ``gymnasium.make`` asks for it::

    import gymnasium as gym
    import asrn

    gym.register_envs(asrn)  # a no-op that tells linters the import is used
    env = gym.make("asrn/BrokenArmedBandit-v0")
"""

from gymnasium.envs.registration import register, registry

from asrn.envs.bandit import FIG2, LEFT, RIGHT, BanditArms, TwoArmedBanditEnv, VectorBandit

ENV_IDS: list[str] = []
"""Every Gymnasium id this package registers (each is run through ``check_env`` in the tests)."""


def _register(env_id: str, entry_point: str, **kwargs) -> None:
    ENV_IDS.append(env_id)
    if env_id not in registry:
        register(id=env_id, entry_point=entry_point, kwargs=kwargs)


_register("asrn/TwoArmedBandit-v0", "asrn.envs.bandit:TwoArmedBanditEnv", sigma_left=0.5, sigma_right=7.0)
_register(
    "asrn/BrokenArmedBandit-v0",
    "asrn.envs.bandit:TwoArmedBanditEnv",
    mu_left=FIG2.mu_left,
    sigma_left=FIG2.sigma_left,
    mu_right=FIG2.mu_right,
    sigma_right=FIG2.sigma_right,
)
_register("asrn/DeepBandit-v0", "asrn.envs.deep_bandit:DeepBanditEnv")
_register("asrn/ContinuousDeepBandit-v0", "asrn.envs.deep_bandit:ContinuousDeepBanditEnv")
_register("asrn/KArmedBandit-v0", "asrn.envs.karmed:KArmedBanditEnv")

__all__ = ["ENV_IDS", "LEFT", "RIGHT", "BanditArms", "TwoArmedBanditEnv", "VectorBandit"]
