"""One navigation task as a Gymnasium ``Env``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from deconav.envs.actions import checked_actions
from deconav.envs.core import NavCore
from deconav.envs.scenario import Scenario, load_scenario
from deconav.envs.sites import HELD_OUT_SEED, episode_scenario


class DecoNavEnv(gym.Env):
    """A TurtleBot3-class robot drives to a goal in a room under construction.

    **Observation** (``Box``, float32, ``frame_stack`` frames, oldest first; the layout is
    :class:`~deconav.envs.options.ObservationLayout`, ``env.core.layout``): per frame the lidar
    ranges / range_max in [0, 1] (``lidar_scale="log"``: log-scaled); goal distance / map
    diagonal in [0, 1]; heading error to the goal / pi in [-1, 1]; current v / v_max in [0, 1]
    and w / w_max in [-1, 1]; the previous command, normalised the same way (``beams + 6``
    values). Options append, in this order: the direction of the shortest path (``path_hint``,
    1 value), the robot's pose on the map (``map_pose``: x, y, cos, sin), the nearest moving
    obstacles' positions and velocities (``obstacle_tracks``: 5 per track) and how long each
    action could be held without a collision (``action_lookahead``: 1 per action; with
    ``lookahead_turnback`` a second per action, if the discs may turn back; with
    ``lookahead_switch`` the best action may follow the first step; with ``lookahead_reflect``
    the predicted discs bounce off walls; with ``lookahead_scan`` the scan's returns the plan
    and the tracks do not explain are obstacles too); see :class:`~deconav.envs.options.EnvOptions`.

    **Action**: ``Discrete(15)`` by default, index = i_v * 5 + i_w over v in {0, 0.11, 0.22} m/s
    and w in {-1.5, -0.75, 0, 0.75, 1.5} rad/s; or with ``action_type="continuous"`` a
    ``Box(-1, 1, (2,))`` mapped to v = (a0 + 1) / 2 * v_max and w = a1 * w_max. Continuous
    actions outside [-1, 1] are clipped; NaN actions, non-integral discrete ones (3.7) and
    wrong shapes raise ``ValueError``.

    **Reward**: eq. 10 of the paper (+60 goal, -30 collision, -0.15 per step) plus the
    potential-based shaping of eq. 11-14 (see :mod:`deconav.envs.reward`); ``info`` carries each
    term: ``reward_base``, ``reward_progress``, ``reward_heading``, ``reward_clearance``.

    **Termination**: the goal is reached (centre within 0.25 m) or a collision (an obstacle
    within 0.2 m of the centre); ``info["outcome"]`` is 1 for success, 2 for collision.
    **Truncation**: the scenario's step limit (``outcome`` 3). No bonus either way.

    Args:
        scenario: a built-in scenario name, a scenario / map_server YAML path, or a Scenario.
            On a site scenario (a layout per episode seed) each reset draws the seed's layout;
            a reset without a seed draws a training seed (below the held-out range).
        render_mode: ``"rgb_array"`` to get frames from :meth:`render`.
        reward: a reward preset name (``default``, ``eq10``, ``base``), mapping or RewardConfig;
            None takes the scenario's.
        **options: :class:`~deconav.envs.options.EnvOptions` fields: ``action_type``,
            ``linear_levels``, ``angular_levels``, ``frame_stack``, ``beams``, ``path_hint``,
            ``map_pose``, ``obstacle_tracks``, ``action_lookahead``, ``obstacle_source``
            (the moving discs' true states or a lidar tracker's), ``lookahead_switch``,
            ``lookahead_turnback``, ``lookahead_reflect``, ``lookahead_scan`` (the lookahead
            keeps clear of the scan's unexplained returns), ``goal_scale`` (one goal-distance
            scale for every map), ``layout_episodes`` (training on a site scenario: episodes
            per floor), ``lidar_scale``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str | Scenario = "env1-static",
        render_mode: str | None = None,
        reward: Any = None,
        **options: Any,
    ):
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self._options = dict(options, reward=reward)
        #: The layout seed of the current core, on a site scenario (a layout per episode).
        self.layout_seed: int | None = None
        first = self.scenario
        if first.site is not None:
            first, self.layout_seed = episode_scenario(first, 0), 0
        self.core = NavCore(first, 1, seed=None, **self._options)
        self.observation_space = self.core.single_observation_space
        self.action_space = self.core.single_action_space
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._trail: list[tuple[float, float]] = []
        self._needs_reset = True
        self._seeded = False

    @property
    def sim(self):
        """The underlying one-environment :class:`~deconav.sim.BatchSim`."""
        return self.core.sim

    def load_layout(self, seed: int) -> None:
        """On a site scenario, make episode ``seed``'s layout the current one (a new core;
        controllers built on the old core must be rebuilt). Nothing on a fixed scenario."""
        if self.scenario.site is None or seed == self.layout_seed:
            return
        self.core = NavCore(episode_scenario(self.scenario, seed), 1, seed=None, **self._options)
        self.layout_seed = seed

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.scenario.site is not None:
            # A new floor each episode: the seed's, or a training seed drawn here.
            if seed is None:
                seed = int(self.np_random.integers(HELD_OUT_SEED))
            self.load_layout(seed)
        if seed is not None:
            self.core.sim.seed_env(0, seed)
        elif not self._seeded:
            # No seed ever given: draw one from Gymnasium's generator so runs still differ.
            self.core.sim.seed_env(0, int(self.np_random.integers(2**63)))
        self._seeded = True
        self.core.reset()
        self._needs_reset = False
        self._trail = [tuple(self.core.sim.pose[0, :2])]
        return self.core.obs[0].copy(), self._info()

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        discrete = self.core.action_table is not None
        a = np.asarray(action)
        if discrete and a.shape == (1,):  # tolerate a one-element array for a scalar index
            a = a.reshape(())
        a = checked_actions(a, discrete, () if discrete else (2,))
        out = self.core.step(a[None])  # a batch of one
        terminated = bool(out["terminated"][0])
        truncated = bool(out["truncated"][0])
        self._needs_reset = terminated or truncated
        self._trail.append(tuple(self.core.sim.pose[0, :2]))
        info = self._info()
        for k in ("reward_base", "reward_progress", "reward_heading", "reward_clearance"):
            info[k] = float(out[k][0])
        info["outcome"] = int(out["outcome"][0])
        return self.core.obs[0].copy(), float(out["reward"][0]), terminated, truncated, info

    def _info(self) -> dict[str, Any]:
        s = self.core.sim
        return {
            "pose": s.pose[0].copy(),
            "goal": s.goal[0].copy(),
            "goal_distance": float(s.goal_dist[0]),
            "clearance": float(s.clearance[0]),
            "path_length": float(s.path_len[0]),
            "steps": int(s.steps[0]),
        }

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from deconav.envs.render import draw_frame

        return draw_frame(self.core, 0, self._trail)
