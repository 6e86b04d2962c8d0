"""Plain descriptions of a world: robot, lidar, episode rules and moving obstacles.

These are numbers only (no RL, no YAML): :mod:`deconav.envs.scenario` builds them from files.
Defaults are a TurtleBot3 Burger (design section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deconav.errors import ConfigError
from deconav.sim.grid import OccupancyGrid
from deconav.sim.limits import MAX_BEAMS, check_at_most

MOTIONS = ("bounce", "patrol", "wander")


@dataclass
class RobotSpec:
    """Differential-drive base, unicycle model.

    Args:
        collision_radius: a collision is any obstacle closer than this to the robot centre (m).
        v_max: top linear speed (m/s); the robot never reverses (v in [0, v_max]).
        w_max: top angular speed (rad/s), w in [-w_max, w_max].
        accel_max: linear acceleration limit (m/s^2); ``inf`` means velocity changes at once.
        alpha_max: angular acceleration limit (rad/s^2); ``inf`` means none.
    """

    collision_radius: float = 0.2
    v_max: float = 0.22
    w_max: float = 2.84
    accel_max: float = math.inf
    alpha_max: float = math.inf


@dataclass
class LidarSpec:
    """A 360-degree planar scanner at the robot centre.

    Args:
        beams: number of beams, evenly spaced, beam 0 straight ahead, counter-clockwise.
        range_min: shorter readings are reported as ``range_min`` (m).
        range_max: beams that hit nothing report ``range_max`` (m).
        noise_std: standard deviation of additive Gaussian range noise (m), 0 for none.
        dropout: probability that a beam returns nothing (reported as ``range_max``).
    """

    beams: int = 24
    range_min: float = 0.12
    range_max: float = 3.5
    noise_std: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        # Here, not in the scenario loader: an env option (``beams=``) replaces the count too.
        beams = self.beams
        if isinstance(beams, bool) or not isinstance(beams, (int, np.integer)) or beams < 1:
            raise ConfigError(None, "lidar.beams", f"expected a whole number >= 1, got {beams!r}")
        check_at_most(int(beams), MAX_BEAMS, None, "lidar.beams", "beams")

    @property
    def offsets(self) -> np.ndarray:
        """Beam angles relative to the robot heading (rad)."""
        return np.arange(self.beams) * (2.0 * math.pi / self.beams)


@dataclass
class EpisodeSpec:
    """How episodes start and end.

    Args:
        dt: control period (s).
        max_steps: the episode is truncated after this many steps.
        goal_tolerance: the goal is reached when the robot centre is closer than this (m).
        min_goal_distance: start and goal are at least this far apart (m, straight line).
        spawn_clearance: start and goal are at least this far from any obstacle (m).
        start_regions: rectangles ``(xmin, ymin, xmax, ymax)`` or polygons ``((x, y), ...)``
            (a room's outline) for the start, or None for anywhere.
        goal_regions: the same for the goal.
    """

    dt: float = 0.2
    max_steps: int = 500
    goal_tolerance: float = 0.25
    min_goal_distance: float = 1.5
    spawn_clearance: float = 0.3
    start_regions: list[tuple] | None = None
    goal_regions: list[tuple] | None = None


@dataclass
class DiscSpec:
    """A group of moving (or appearing) disc obstacles: workers, carts, dropped material.

    Args:
        motion: ``bounce`` (constant velocity, reflects off walls), ``patrol`` (loops over
            ``waypoints``) or ``wander`` (random turns of ``turn_std`` rad/sqrt(s), reflects off walls).
        radius: disc radius (m).
        speed: ``(low, high)``; each episode draws the speed uniformly (m/s). 0 for a static disc.
        count: how many such discs.
        waypoints: the patrol loop, ``[(x, y), ...]``, at least two points.
        turn_std: heading diffusion of a wandering disc.
        appear: ``(first, last)`` step between which the disc appears (uniform), or None if it is
            there from the start. It never appears within reach of the robot or on the goal.
    """

    motion: str = "bounce"
    radius: float = 0.15
    speed: tuple[float, float] = (0.1, 0.3)
    count: int = 1
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    turn_std: float = 1.0
    appear: tuple[int, int] | None = None


@dataclass
class WorldSpec:
    """Everything the simulator needs to know about one scenario."""

    grid: OccupancyGrid
    robot: RobotSpec = field(default_factory=RobotSpec)
    lidar: LidarSpec = field(default_factory=LidarSpec)
    episode: EpisodeSpec = field(default_factory=EpisodeSpec)
    discs: list[DiscSpec] = field(default_factory=list)

    @property
    def num_discs(self) -> int:
        return sum(d.count for d in self.discs)
