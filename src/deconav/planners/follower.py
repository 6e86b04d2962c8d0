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
from deconav.planners.lidar import ScanObstacles, believed_map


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

    def target(self, x: float, y: float) -> np.ndarray:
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
        tx, ty = self.target(x, y)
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


def arc_points(pose: np.ndarray, cmds: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions ``(len(cmds), len(times), 2)`` of a unicycle holding each command ``(v, w)``."""
    x, y, th = pose
    v, w = cmds[:, :1], cmds[:, 1:2]
    t = times[None, :]
    straight = np.abs(w) < 1e-9
    w_safe = np.where(straight, 1.0, w)
    # Exact arcs; the straight-line limit where w is zero.
    dx = np.where(straight, v * t * np.cos(th), v / w_safe * (np.sin(th + w * t) - np.sin(th)))
    dy = np.where(straight, v * t * np.sin(th), -v / w_safe * (np.cos(th + w * t) - np.cos(th)))
    return np.stack([x + dx, y + dy], axis=-1)


class SafeTracker:
    """Pure pursuit behind a collision check of the next control period, as Nav2's controllers
    check their trajectories: the pursued command is used if the arc it drives keeps clear,
    otherwise the nearest command (of the discrete levels, or of a grid over the limits) that does.

    Args:
        core: the env's NavCore (map, robot, action levels, control period).
        lookahead: pure-pursuit look-ahead (m).
        safety: clearance (m) kept beyond the collision radius along the checked arc.
        horizon: how far ahead (s) each command's arc is checked.
    """

    def __init__(
        self, core: NavCore, lookahead: float = 0.3, safety: float = 0.0005, horizon: float = 0.6
    ):
        self.core = core
        robot = core.world.robot
        self.collision_radius = robot.collision_radius
        self.min_clearance = robot.collision_radius + safety
        dt = core.world.episode.dt
        self.times = np.linspace(dt / 4, horizon, max(4, int(round(4 * horizon / dt))))
        self.dt = dt
        self._one_period = int(np.searchsorted(self.times, dt + 1e-9))
        if core.action_table is not None:
            self.candidates = core.action_table.astype(float)
            # Discrete levels cap w; pursue within what the action set can do.
            w_cap = float(np.abs(self.candidates[:, 1]).max())
        else:
            w_cap = robot.w_max
            vv, ww = np.meshgrid(np.linspace(0, robot.v_max, 5), np.linspace(-w_cap, w_cap, 9))
            self.candidates = np.c_[vv.ravel(), ww.ravel()]
        self.scale = np.array([robot.v_max, w_cap])
        self.pursuit = PurePursuit(robot.v_max, w_cap, lookahead)
        self.obstacles = np.zeros((0, 2))
        """Extra obstacle points (m), e.g. lidar hits of moving obstacles, checked with the map."""
        self.obstacle_velocity = np.zeros((0, 2))
        """Their estimated velocities (m/s): arcs are checked against where they will be."""
        self.obstacle_margin: float | np.ndarray = 0.0
        """How far (m) an obstacle may reach beyond each of its points (one, or one per point)."""
        self.static_map = core.sim
        """What the arcs are checked against as static (``static_clearance(x, y)``): the
        simulator's own map, or a :class:`~deconav.planners.lidar.StaticMap` of the known plan."""

    def clearance_at(self, pts: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
        """Distance to the nearest static obstacle or extra obstacle point, for points ``(..., 2)``,
        read from the believed map's clearance field (on the simulator's own map, "safe" here is
        safe there; on the known plan, clutter is only among the extra points). With
        ``times`` (arcs ``(n, len(times), 2)``), extra obstacles move on at their velocities."""
        d = self.static_map.static_clearance(pts[..., 0], pts[..., 1])
        if len(self.obstacles):
            if times is None:
                diff = pts[..., None, :] - self.obstacles
            else:
                moved = self.obstacles + self.obstacle_velocity * times[:, None, None]
                diff = pts[:, :, None, :] - moved[None]
            d = np.minimum(d, (np.sqrt((diff**2).sum(-1)) - self.obstacle_margin).min(-1))
        return d

    def _executable(self, v: float, w: float) -> np.ndarray:
        """The command the env will execute for ``(v, w)``: itself, or the nearest level."""
        if self.core.action_table is None:
            return np.array([v, w])
        return self.candidates[to_action(self.core, v, w)]

    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """A safe ``(v, w)`` toward the path; turning on the spot when no arc is safe."""
        here = self.clearance_at(np.asarray(pose[:2])[None])[0]
        # An arc is safe if it keeps the clearance or, when already too close, does not lose any.
        floor = min(self.min_clearance, here)
        want = self._executable(*self.pursuit.command(pose))
        target = self.pursuit.target(pose[0], pose[1])
        cmds = np.vstack([want, self.candidates])
        clear = self.clearance_at(arc_points(pose, cmds, self.times), self.times)
        now = math.dist(pose[:2], target)
        # Safe over the whole horizon first (it keeps out of dead ends); then over the next
        # control period only, which is all that safety needs without acceleration limits (it
        # threads gaps barely wider than the robot).
        hard_floor = min(self.collision_radius + 1e-4, here)
        for checked, least in ((len(self.times), floor), (self._one_period, hard_floor)):
            safe = clear[:, :checked].min(axis=1) >= least
            if safe[0]:
                return float(want[0]), float(want[1])
            # The safe arc that ends nearest the pursued point, if it gets nearer at all.
            ends = arc_points(pose, cmds, self.times[checked - 1 : checked])[:, 0]
            gap = np.where(safe, np.hypot(*(ends - target).T), np.inf)
            k = int(np.argmin(gap))
            if gap[k] < now - 1e-3:
                return float(cmds[k, 0]), float(cmds[k, 1])
        alpha = math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        # Turning on the spot is safe; no faster than lines the robot up within one period, but
        # never not at all (standing still would repeat this same choice forever).
        turn = self._executable(0.0, float(np.clip(alpha / self.dt, -self.scale[1], self.scale[1])))
        if turn[1] == 0.0:
            w = self.candidates[:, 1]
            spins = w[(self.candidates[:, 0] == 0) & (w * alpha > 0)]
            turn = (0.0, spins[np.argmin(np.abs(spins))] if len(spins) else 0.0)
        if not len(self.obstacles):
            return 0.0, float(turn[1])
        # Something is moving in: turning on the spot may not be safe; take the arc that keeps
        # the most clearance over the next period (evade, as best one can without reversing).
        spot = clear[:, : self._one_period].min(axis=1)
        if self.clearance_at(arc_points(pose, np.array([turn]), self.times), self.times)[
            0, : self._one_period
        ].min() >= min(spot.max(), hard_floor):
            return 0.0, float(turn[1])
        k = int(np.argmax(spot))
        return float(cmds[k, 0]), float(cmds[k, 1])


class PlannerController:
    """A map-based planner plus the safe pure-pursuit tracker: plans once per episode.

    If the robot makes no headway for ``stuck_steps`` steps (wedged in a gap its discrete
    turns cannot line up with), it replans from where it is with the planner's widest margin,
    as Nav2's recovery behaviours do.

    On the true map (``known_plan=False``, today's ``astar``) the tracker checks its arcs
    against the simulator's map only: it knows every static obstacle and is blind to movers.
    On the known plan (``astar-known-plan``) the planner's grid is the plan (walls, columns,
    doors), the tracker checks its arcs against the plan and against the lidar returns the plan
    does not explain (clutter, people; :class:`~deconav.planners.lidar.ScanObstacles`), and the
    recovery replan marks those returns as obstacles (else it would plan the same path into the
    same pallet).

    Args:
        core: the env's NavCore (the planner reads its map and robot).
        planner: a :class:`~deconav.planners.base.PathPlanner`; on the known plan one that
            takes ``obstacles`` and ``obstacle_radius`` (``AStarPlanner``), built on
            ``core.scenario.known_plan``.
        lookahead: pure-pursuit look-ahead (m).
        stuck_steps: steps without 1 cm of motion before the recovery replan (more than a
            half turn on the spot takes).
        known_plan: whether the controller believes the known plan (True) or the true map.
        obstacle_radius: how far beyond a lidar return an obstacle is assumed to reach (m): a
            moving disc is seen by few beams, so its surface between them is nearer than the
            returns.
        near_radius: on the known plan, the reach of a return close by: a return's reach is
            half the gap between beams at its range, from ``near_radius`` up to
            ``obstacle_radius`` (clutter seen close up is seen by many beams, and the moving
            obstacles' reach would close the site's 0.7 m passages; on the true map every
            return is a moving obstacle's and reaches ``obstacle_radius``).
    """

    def __init__(
        self,
        core: NavCore,
        planner,
        lookahead: float = 0.3,
        stuck_steps: int = 25,
        known_plan: bool = False,
        obstacle_radius: float = 0.2,
        near_radius: float = 0.1,
    ):
        self.core = core
        self.planner = planner
        self.name = f"{planner.name}-known-plan" if known_plan else planner.name
        self.tracker = SafeTracker(core, lookahead)
        self.tracker.static_map = believed_map(core, known_plan)
        self.follower = self.tracker.pursuit
        self.stuck_steps = stuck_steps
        self.known_plan = known_plan
        self.obstacle_radius = obstacle_radius
        self.near_radius = near_radius
        offsets = core.world.lidar.offsets
        self._beam_gap = float(abs(offsets[1] - offsets[0])) if len(offsets) > 1 else math.pi
        self.reach = np.zeros(0)
        """How far (m) each of this step's obstacle points reaches."""
        self.scan = ScanObstacles(core, self.tracker.static_map) if known_plan else None
        """The lidar returns off the believed map, when the controller looks at them."""
        self.path: np.ndarray | None = None
        self.paths: list[np.ndarray] = []
        """Every path of the episode: the first plan and each replan (for pictures)."""
        self.replans = 0
        self._goal = np.zeros(2)
        self._anchor = np.zeros(2)
        self._still = 0

    def reset(self, info: dict[str, Any]) -> None:
        pose, goal = info["pose"], info["goal"]
        self._goal = np.asarray(goal[:2], dtype=float)
        self._anchor, self._still, self.replans = np.asarray(pose[:2], dtype=float), 0, 0
        self.paths = []
        if self.scan is not None:
            self.scan.reset()
        self._see(np.zeros((0, 2)), pose)
        self._set_path(self.planner.plan((pose[0], pose[1]), (goal[0], goal[1])))

    def _see(self, obstacles: np.ndarray, pose: np.ndarray) -> None:
        """Give the tracker this step's obstacle points, their velocities and reach."""
        vel = self.scan.velocities(obstacles) if self.scan is not None else np.zeros_like(obstacles)
        self.reach = np.full(len(obstacles), self.obstacle_radius)
        if self.known_plan:
            gap = self._beam_gap * np.hypot(*(obstacles - pose[:2]).T)
            self.reach = np.clip(0.5 * gap, self.near_radius, self.obstacle_radius)
        self.tracker.obstacles, self.tracker.obstacle_velocity = obstacles, vel
        # The tracker keeps its arcs clear of the hits, less half the reach they stand for (a
        # mover's hits move on with it); on the plan, less all of it: the corner of a bucket
        # that the robot passes may lie between two beams as far as the reach.
        self.tracker.obstacle_margin = self.reach if self.known_plan else 0.5 * self.reach

    def _set_path(self, path: np.ndarray | None) -> None:
        self.path = path
        if path is not None:
            self.follower.set_path(path)
            self.paths.append(path)

    def _recover(self, pose: np.ndarray) -> None:
        start, goal = (pose[0], pose[1]), (self._goal[0], self._goal[1])
        if not self.known_plan:
            path = self.planner.plan(start, goal, detour_tolerance=math.inf)
        else:
            path = self.planner.plan(start, goal, detour_tolerance=math.inf,
                                     obstacles=self.tracker.obstacles,
                                     obstacle_radius=self.reach)  # fmt: skip
        if path is not None:
            self.replans += 1
            self._set_path(path)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        if self.scan is not None:
            self._see(self.scan.hits(info["pose"]), info["pose"])
        return self._steer(info["pose"])

    def _steer(self, pose: np.ndarray) -> Any:
        """The tracker's action along the path (a recovery replan first if stuck)."""
        if self.path is None:  # no path: stay put (the episode times out, honestly)
            return to_action(self.core, 0.0, 0.0)
        if math.dist(pose[:2], self._anchor) > 0.01:
            self._anchor, self._still = np.asarray(pose[:2], dtype=float), 0
        else:
            self._still += 1
            if self._still >= self.stuck_steps:
                self._still = 0
                self._recover(pose)
        v, w = self.tracker.command(pose)
        return to_action(self.core, v, w)
