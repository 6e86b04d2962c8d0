"""N navigation tasks as one native Gymnasium ``VectorEnv``, stepped in one compiled call."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from deconav.envs.actions import checked_actions
from deconav.envs.core import NavCore
from deconav.envs.scenario import Scenario


class DecoNavVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~deconav.envs.nav_env.DecoNavEnv`, batched natively.

    Same observations, actions and rewards as the single env. Autoreset is *same-step*
    (``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``): when an episode ends, ``step``
    returns the first observation of the next one, with the last observation of the finished
    episode in ``info["final_obs"]`` (rows where ``info["_final_obs"]`` is True) and its summary in
    ``info["episode"]`` (``r`` return, ``l`` length, ``outcome`` 1/2/3 for
    success/collision/timeout, ``path_length``, ``min_clearance``; mask ``info["_episode"]``).
    Every step's ``info`` also has the reward terms ``reward_base``, ``reward_progress``,
    ``reward_heading``, ``reward_clearance`` and ``outcome`` as arrays.

    Args:
        scenario: a built-in scenario name, a scenario / map_server YAML path, or a Scenario.
        num_envs: number of environments.
        seed: environment i is seeded with seed + i (also settable in ``reset(seed=...)``).
        reward: reward preset name, mapping or RewardConfig; None takes the scenario's.
        **options: :class:`~deconav.envs.options.EnvOptions` fields, as for
            :class:`~deconav.envs.nav_env.DecoNavEnv` (whose docstring gives the observation).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        scenario: str | Scenario = "env1-static",
        num_envs: int = 64,
        seed: int | None = None,
        reward: Any = None,
        **options: Any,
    ):
        self.core = NavCore(scenario, num_envs, seed=seed, reward=reward, **options)
        self.num_envs = num_envs
        self.single_observation_space = self.core.single_observation_space
        self.single_action_space = self.core.single_action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._started = False

    @property
    def sim(self):
        """The underlying :class:`~deconav.sim.BatchSim`."""
        return self.core.sim

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is not None:
            self.core.sim.seed(seed)
        self.core.reset()
        self._started = True
        return self.core.obs.copy(), {}

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        core = self.core
        discrete = core.action_table is not None
        shape = (self.num_envs,) if discrete else (self.num_envs, 2)
        out = core.step(checked_actions(actions, discrete, shape))
        done = out["terminated"] | out["truncated"]
        info: dict[str, Any] = {
            k: out[k]
            for k in ("reward_base", "reward_progress", "reward_heading", "reward_clearance",
                      "outcome")
        }  # fmt: skip
        if done.any():
            rows = np.flatnonzero(done)
            final_obs = np.zeros_like(core.obs)
            final_obs[rows] = core.obs[rows]
            stats = core.episode_stats(rows, out["outcome"])
            episode = {k: np.zeros(self.num_envs, dtype=v.dtype) for k, v in stats.items()}
            for k, v in stats.items():
                episode[k][rows] = v
            info.update(final_obs=final_obs, _final_obs=done, episode=episode, _episode=done)
            core.reset(done)
        return core.obs.copy(), out["reward"], out["terminated"], out["truncated"], info
