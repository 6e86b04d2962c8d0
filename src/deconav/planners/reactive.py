"""A scripted reactive controller: head for the goal, steer away from what the lidar sees.

No map, no learning: a sanity baseline and the default demo before any policy is trained. It
turns toward the goal, slows and swerves toward the more open side when something is close
ahead, and so solves open rooms but gets stuck behind walls (no planning).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from deconav.envs.core import NavCore


class GoalSeeker:
    """Reactive goal seeking with lidar avoidance.

    Args:
        core: the env's core (for the action table, lidar geometry and speed limits).
        safe_distance: obstacles nearer than this ahead make it slow down and swerve (m).
    """

    name = "goal-seeker"

    def __init__(self, core: NavCore, safe_distance: float = 0.45):
        self.core = core
        self.safe = safe_distance
        lidar = core.world.lidar
        self.angles = np.arctan2(np.sin(lidar.offsets), np.cos(lidar.offsets))
        self.range_max = lidar.range_max

    def reset(self, info: dict[str, Any]) -> None:  # stateless
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        beams = len(self.angles)
        frame = obs[-self.core.frame_dim :]
        ranges = frame[:beams] * self.range_max
        heading = float(frame[beams + 1]) * np.pi
        front = np.abs(self.angles) < np.radians(40)
        w = 2.0 * heading
        v = self.core.v_max * max(0.0, np.cos(heading))
        nearest_front = ranges[front].min()
        if nearest_front < self.safe:
            left = ranges[(self.angles > 0) & (self.angles < np.radians(100))].mean()
            right = ranges[(self.angles < 0) & (self.angles > -np.radians(100))].mean()
            w = 1.5 if left >= right else -1.5
            v = 0.0 if nearest_front < 0.3 else 0.5 * v
        return self._to_action(v, w)

    def _to_action(self, v: float, w: float) -> Any:
        core = self.core
        if core.action_table is None:
            return np.array([2.0 * v / core.v_max - 1.0, w / core.w_max], dtype=np.float32)
        # Nearest of the discrete levels, distance measured relative to each axis' range.
        d = ((core.action_table[:, 0] - v) / core.v_max) ** 2 + (
            (core.action_table[:, 1] - w) / core.w_max
        ) ** 2
        return int(np.argmin(d))
