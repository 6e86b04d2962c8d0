"""Gymnasium environments over the simulator: observations, actions, rewards, scenarios.

Registered ids (on ``import deconav``): ``deconav/<scenario>-v0`` for every built-in scenario, e.g.
``gymnasium.make("deconav/env1-static-v0")`` or
``gymnasium.make_vec("deconav/env2-dynamic-v0", num_envs=64, vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from deconav import register_envs  # re-exported: registered on `import deconav`
from deconav.envs.core import COLLISION, RUNNING, SUCCESS, TIMEOUT, EnvConfig, NavCore
from deconav.envs.nav_env import DecoNavEnv
from deconav.envs.reward import RewardConfig, reward_config
from deconav.envs.scenario import Scenario, builtin_names, load_scenario
from deconav.envs.vector_env import DecoNavVectorEnv

__all__ = [
    "COLLISION",
    "RUNNING",
    "SUCCESS",
    "TIMEOUT",
    "DecoNavEnv",
    "DecoNavVectorEnv",
    "EnvConfig",
    "NavCore",
    "RewardConfig",
    "Scenario",
    "builtin_names",
    "load_scenario",
    "register_envs",
    "reward_config",
]
