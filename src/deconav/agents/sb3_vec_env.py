"""Our batched vector env behind Stable-Baselines3's ``VecEnv`` interface.

SB3 gets the same fast simulator we train on, so a comparison of learners is not a comparison of
simulators. Truncation is reported the SB3 way (``infos[i]["TimeLimit.truncated"]`` and
``"terminal_observation"``), so SB3 bootstraps the step limit just as our PPO does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from deconav.envs.vector_env import DecoNavVectorEnv


class SB3VecEnv(VecEnv):
    """Wraps a :class:`~deconav.envs.DecoNavVectorEnv` for SB3 algorithms (PPO, DDPG, ...).

    Args:
        venv: the batched env.
        seed: seeds the first reset (environment i gets seed + i).
        reward_scale: rewards are multiplied by this (as our PPO's ``reward_scale``); episode
            returns in ``infos`` stay unscaled.
    """

    def __init__(self, venv: DecoNavVectorEnv, seed: int | None = None, reward_scale: float = 1.0):
        self.venv = venv
        self.reward_scale = reward_scale
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._first_seed = seed
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._first_seed)
        self._first_seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            ep = info["episode"]
            for i in np.flatnonzero(dones):
                infos[i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                    "episode": {"r": float(ep["r"][i]), "l": int(ep["l"][i])},
                    "is_success": bool(ep["outcome"][i] == 1),
                    "outcome": int(ep["outcome"][i]),
                }
        return obs, (reward * self.reward_scale).astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self.venv, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
