"""Pure-pursuit path following under the robot's limits, and planner + follower Controllers.

Pure pursuit (Coulter 1992): steer along the arc through a look-ahead point on the path,
curvature ``2 sin(alpha) / L``. When the look-ahead point is far to the side (|alpha| above
``turn_in_place``) the robot turns on the spot first, as a differential drive can. Commands are
clipped to ``v_max`` / ``w_max`` and become the env's action: the continuous action directly, or
the nearest of the discrete (v, w) levels.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from deconav.envs.core import NavCore


class PurePursuit:
    """Follows a polyline of waypoints.

    Args:
        v_max, w_max: the robot's limits.
        lookahead: distance (m) of the pursued point along the path.
        turn_in_place: heading error (rad) above which the robot stops and turns.
    """

    def __init__(
        self, v_max: float, w_max: float, lookahead: float = 0.3, turn_in_place: float = 0.35
    ):
        self.v_max, self.w_max = v_max, w_max
        self.lookahead = lookahead
        self.turn_in_place = turn_in_place
        self.path = np.zeros((0, 2))
        self._progress = 0  # index of the segment the robot is on

    def set_path(self, path: np.ndarray) -> None:
        self.path = np.asarray(path, dtype=float)
        self._progress = 0

    def _target(self, x: float, y: float) -> np.ndarray:
        """The point ``lookahead`` beyond the robot's projection on the path (never going back)."""
        p = self.path
        if len(p) < 2:
            return p[-1]
        best, best_d, best_t = self._progress, math.inf, 0.0
        for k in range(self._progress, len(p) - 1):  # the nearest segment from here on
            a, b = p[k], p[k + 1]
            ab = b - a
            t = np.clip(np.dot([x, y] - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
            d = math.dist((x, y), a + t * ab)
            if d < best_d:
                best, best_d, best_t = k, d, t
        self._progress = best
        remaining = self.lookahead
        k, t = best, best_t
        while k < len(p) - 1:
            seg = p[k + 1] - p[k]
            left = (1.0 - t) * float(np.hypot(*seg))
            if left >= remaining:
                return p[k] + (t + remaining / max(np.hypot(*seg), 1e-12)) * seg
            remaining -= left
            k, t = k + 1, 0.0
        return p[-1]

    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """``(v, w)`` for the robot at ``pose = (x, y, theta)``."""
        x, y, th = pose
        tx, ty = self._target(x, y)
        alpha = (math.atan2(ty - y, tx - x) - th + math.pi) % (2 * math.pi) - math.pi
        if abs(alpha) > self.turn_in_place:
            return 0.0, math.copysign(self.w_max, alpha)
        dist = math.hypot(tx - x, ty - y)
        v = self.v_max * (1.0 - abs(alpha) / self.turn_in_place * 0.5)
        kappa = 2.0 * math.sin(alpha) / max(dist, 1e-6)
        w = float(np.clip(v * kappa, -self.w_max, self.w_max))
        return v, w


def to_action(core: NavCore, v: float, w: float) -> Any:
    """The env action for command (v, w): continuous, or the nearest discrete level."""
    if core.action_table is None:
        return np.array([2.0 * v / core.v_max - 1.0, w / core.w_max], dtype=np.float32)
    table = core.action_table
    err = ((table[:, 0] - v) / core.v_max) ** 2 + ((table[:, 1] - w) / core.w_max) ** 2
    return int(np.argmin(err))


class PlannerController:
    """A map-based planner plus pure pursuit: plans once per episode (static scenes).

    Args:
        core: the env's NavCore (the planner reads its map and robot).
        planner: has ``plan(start_xy, goal_xy) -> waypoints or None`` and ``name``.
        lookahead: pure-pursuit look-ahead (m).
    """

    def __init__(self, core: NavCore, planner, lookahead: float = 0.3):
        self.core = core
        self.planner = planner
        self.name = planner.name
        robot = core.world.robot
        # Discrete levels cap w at 1.5 rad/s; pursue within what the action set can do.
        w_cap = robot.w_max
        if core.action_table is not None:
            w_cap = float(np.abs(core.action_table[:, 1]).max())
        self.follower = PurePursuit(robot.v_max, w_cap, lookahead)
        self.path: np.ndarray | None = None

    def reset(self, info: dict[str, Any]) -> None:
        pose, goal = info["pose"], info["goal"]
        self.path = self.planner.plan((pose[0], pose[1]), (goal[0], goal[1]))
        if self.path is not None:
            self.follower.set_path(self.path)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        if self.path is None:  # no path: stay put (the episode times out, honestly)
            return to_action(self.core, 0.0, 0.0)
        v, w = self.follower.command(info["pose"])
        return to_action(self.core, v, w)
