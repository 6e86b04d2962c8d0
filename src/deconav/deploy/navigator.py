"""Drive a robot with a trained deconav model from the messages a real robot has.

>>> nav = Navigator("models/env1-static/ppo-sca")          # a run dir, model file or .onnx
>>> v, w = nav.command(scan, odometry, goal=(1.5, -0.5))   # once per control period
>>> nav.status                                             # "driving", "goal_reached", ...

``scan`` is a :class:`~deconav.deploy.scan.LaserScan` (ROS conventions, any beam count and field
of view that covers the model's beams; resampled conservatively, see :mod:`deconav.deploy.scan`),
``odometry`` an :class:`Odometry` (pose and velocity), ``goal`` a point in the odometry's frame.
The observation is built by :meth:`deconav.envs.core.NavCore.sense_frame`, the code the
simulator's environments use, so a model sees on the robot what it saw in training. Between calls
the navigator keeps what the model needs: the frame stack, the previous command and, for models
that read moving obstacles, the lidar tracker's tracks (:mod:`deconav.envs.tracking`).

Frames: the model's lidar is at the robot's centre with beam 0 straight ahead; a scanner mounted
elsewhere is described by ``laser_pose`` in the base frame. Models with map cues (``path_hint``,
``action_lookahead``) need the pose on the known map (e.g. AMCL's ``map`` frame) and the map of
the scenario they were trained on (or ``scenario=`` for another floor). Call :meth:`command` once
per control period of the model (``period``, 0.2 s for the shipped scenarios): the frame stack and
the previous command are per period, as in training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from deconav.deploy.backends import load_backend
from deconav.deploy.scan import InvalidScan, LaserScan, ScanResampler
from deconav.envs.core import NavCore
from deconav.errors import DecoNavError

__all__ = ["DRIVING", "GOAL_REACHED", "INVALID", "STALE", "LaserScan", "Navigator", "Odometry"]

#: :attr:`Navigator.status` values.
DRIVING, GOAL_REACHED, STALE, INVALID = "driving", "goal_reached", "stale", "invalid"


@dataclass
class Odometry:
    """The robot's pose and velocity (``nav_msgs/Odometry``, the twist in the base frame).

    Args:
        x, y: position (m) in the frame of the goal.
        theta: heading (rad, counter-clockwise from the frame's x axis).
        v: forward speed (m/s).
        w: turn rate (rad/s, counter-clockwise).
        stamp: time of the estimate (s) for the staleness check, or None not to check.
    """

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    stamp: float | None = None


class Navigator:
    """One robot driven by a trained policy from scan, odometry and goal.

    Args:
        model: a run directory or model file (torch), or an exported ``.onnx`` graph
            (onnxruntime, torch not imported).
        scenario: the scenario whose map and scales the observation uses (name or YAML); the
            model's own training scenario by default.
        backend: ``auto`` (by the file's suffix), ``torch`` or ``onnx``.
        laser_pose: ``(x, y, yaw)`` of the scanner in the base frame (m, rad).
        max_age: a scan or odometry older than this (s) at ``now`` stops the robot.
        tracker: for models that read moving obstacles: track them from the scan
            (:class:`~deconav.envs.tracking.LidarTracker`) when :meth:`command` is given none.
    """

    def __init__(
        self,
        model: str | Path,
        scenario: str | None = None,
        backend: str = "auto",
        laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        max_age: float = 0.5,
        tracker: bool = True,
    ):
        self.policy = load_backend(model, backend)
        options = self.policy.env_options()
        self.core = NavCore(scenario or self.policy.scenario, 1, seed=0, **options)
        if self.core.obs_dim != self.policy.obs_dim:
            raise DecoNavError(
                f"{self.policy.path}: obs_dim: the model reads {self.policy.obs_dim} values, "
                f"its env options on {scenario or self.policy.scenario} give {self.core.obs_dim}"
            )
        world = self.core.world
        lidar = world.lidar
        self.resampler = ScanResampler(lidar.beams, lidar.range_min, lidar.range_max, laser_pose)
        self.period = world.episode.dt
        self.goal_tolerance = world.episode.goal_tolerance
        self.max_age = float(max_age)
        cfg = self.core.config
        self.reads_obstacles = bool(cfg.obstacle_tracks or cfg.action_lookahead)
        self.tracker = None
        if self.reads_obstacles and tracker:
            from deconav.envs.tracking import LidarTracker

            self.tracker = LidarTracker(
                self.core.world, self.period, sensor=laser_pose[:2], **self.core.tracker_options()
            )
            self.tracker.set_map(*self.core.tracker_map(0))
        self.status = DRIVING
        self.reason = ""
        self.reset()

    def reset(self) -> None:
        """Forget the episode: frame stack, previous command, goal and tracks."""
        self._stack: np.ndarray | None = None
        self._goal: np.ndarray | None = None
        self.prev_cmd = np.zeros(2)
        self.action: Any = None
        if self.tracker is not None:
            self.tracker.reset()

    def warm_up(self) -> None:
        """Run one command on a made-up scan and forget it, so that the first real command
        does not pay for loading compiled kernels and the policy's first call."""
        b = self.resampler.beams
        free = LaserScan(np.full(b, np.inf), 0.0, 2 * math.pi / b, 0.0, self.resampler.range_max)
        sim = self.core.sim  # a free start and goal of the map (a goal in a wall has no path)
        (x, y), goal = sim.start_cands[0], sim.goal_cands[len(sim.goal_cands) // 2]
        self.command(free, Odometry(float(x), float(y), 0.0), goal)
        self.reset()

    @property
    def goal_reached(self) -> bool:
        """Whether the last command found the robot within the goal tolerance."""
        return self.status == GOAL_REACHED

    def command(
        self,
        scan: LaserScan,
        odometry: Odometry,
        goal: tuple[float, float] | np.ndarray,
        now: float | None = None,
        obstacles: np.ndarray | None = None,
    ) -> tuple[float, float]:
        """The velocity command ``(v, w)`` (m/s, rad/s) for this control period.

        Zero, with :attr:`status` and :attr:`reason` saying why, when the goal is reached
        (``goal_reached``), the scan or odometry is older than ``max_age`` at ``now`` (``stale``)
        or unusable (``invalid``); else the policy's command (``driving``). A new goal starts a
        new episode, as in training: the frame stack and the previous command are cleared.

        Args:
            scan: the latest scan.
            odometry: the latest pose and velocity.
            goal: ``(x, y)`` in the odometry's frame.
            now: the current time (s), for the staleness check; None: not checked.
            obstacles: ``(k, 5)`` moving obstacles ``(x, y, vx, vy, radius)`` in the same frame,
                for models that read them (from a people tracker or a simulator's true state);
                None: the lidar tracker's, if the model reads them.
        """
        goal = np.asarray(goal, dtype=np.float64).reshape(-1)
        if goal.shape != (2,) or not np.isfinite(goal).all():
            raise DecoNavError(f"goal {goal.tolist()}: expected two finite numbers x, y")
        if self._goal is None or not np.array_equal(goal, self._goal):
            self._stack, self.prev_cmd = None, np.zeros(2)
            self._goal = goal.copy()
        pose = np.array([odometry.x, odometry.y, odometry.theta], dtype=np.float64)
        vel = np.array([odometry.v, odometry.w], dtype=np.float64)
        if now is not None:
            for what, stamp in (("scan", scan.stamp), ("odometry", odometry.stamp)):
                if stamp is not None and now - stamp > self.max_age:
                    return self._stop(STALE, f"{what} is {now - stamp:.3f} s old")
        if not (np.isfinite(pose).all() and np.isfinite(vel).all()):
            return self._stop(INVALID, "odometry is not finite")
        try:
            ranges = self.resampler(scan)
        except InvalidScan as exc:
            return self._stop(INVALID, str(exc))
        tracks = self._obstacles(scan, pose, obstacles, now)
        if math.hypot(*(goal - pose[:2])) < self.goal_tolerance:
            return self._stop(GOAL_REACHED, "within the goal tolerance")
        try:
            frame = self.core.sense_frame(ranges, pose, vel, goal, self.prev_cmd, tracks)
        except ValueError as exc:  # the path hint's geodesic map of a goal inside an obstacle
            raise DecoNavError(
                f"goal {goal.tolist()}: not in the free space of the map of "
                f"{self.core.scenario.name} ({exc})"
            ) from None
        k = self.core.config.frame_stack
        if self._stack is None:
            self._stack = np.tile(frame, (k, 1))
        else:
            self._stack = np.concatenate([self._stack[1:], frame[None]])
        self.action = self.policy.act(self._stack.reshape(-1))
        self.prev_cmd = self.core.commands(np.asarray(self.action)[None])[0].copy()
        self.status, self.reason = DRIVING, ""
        return float(self.prev_cmd[0]), float(self.prev_cmd[1])

    @property
    def observation(self) -> np.ndarray | None:
        """The model's last observation ``(obs_dim,)`` (None before the first)."""
        return None if self._stack is None else self._stack.reshape(-1)

    def _obstacles(self, scan, pose, obstacles, now) -> np.ndarray | None:
        if not self.reads_obstacles:
            return None
        if obstacles is not None:
            return np.asarray(obstacles, dtype=np.float64).reshape(-1, 5)
        if self.tracker is None:
            return None
        stamp = scan.stamp if scan.stamp is not None else now
        return self.tracker.update(self.resampler.points(scan), pose, stamp)

    def _stop(self, status: str, reason: str) -> tuple[float, float]:
        self.status, self.reason = status, reason
        self.prev_cmd = np.zeros(2)
        self.action = None
        return 0.0, 0.0
