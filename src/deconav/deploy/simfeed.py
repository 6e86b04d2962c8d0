"""The simulator as a robot's sensors: scans, odometry and moving obstacles of a running
:class:`~deconav.envs.core.NavCore` as a real robot reports them, and seeded episodes driven
through a :class:`~deconav.deploy.navigator.Navigator` fed only with those.

This is how the navigator is checked against ``deconav eval`` (the same actions on the same
episodes) and against other scanners (a 360-ray TurtleBot3 scan), and what ``deconav ros-sim``
publishes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from deconav.deploy.navigator import Navigator, Odometry
from deconav.deploy.scan import LaserScan
from deconav.envs.core import RUNNING, NavCore


def sim_scan(core: NavCore, i: int, stamp: float | None = None) -> LaserScan:
    """Environment ``i``'s scan as a ROS driver publishes it: no return is ``+inf``."""
    lidar = core.world.lidar
    r = core.sim.ranges[i].astype(np.float64)
    r[r >= lidar.range_max] = math.inf
    return LaserScan(r, 0.0, 2.0 * math.pi / lidar.beams, lidar.range_min, lidar.range_max, stamp)


def sim_odometry(core: NavCore, i: int, stamp: float | None = None) -> Odometry:
    """Environment ``i``'s pose and velocity."""
    (x, y, th), (v, w) = core.sim.pose[i], core.sim.vel[i]
    return Odometry(float(x), float(y), float(th), float(v), float(w), stamp)


def sim_obstacles(core: NavCore, i: int) -> np.ndarray:
    """The true ``(k, 5)`` states ``(x, y, vx, vy, radius)`` of environment ``i``'s active discs."""
    s = core.sim
    on = s.disc_active[i]
    return np.c_[s.disc_pos[i, on], s.disc_vel[i, on], s.disc_radius[i, on]]


@dataclass
class TurtleBotScan:
    """A 360-ray scan like a TurtleBot3's LDS-01: 1 deg rays, 0.12-3.5 m, Gaussian range noise
    of ``noise`` times the range, and ``dropout`` of the rays reading ``inf``.

    Args:
        rays: rays over the full circle.
        range_min, range_max: the scanner's limits (m).
        noise: relative Gaussian noise (0.01 = 1 % of the range).
        dropout: probability that a ray returns nothing (``inf``).
        seed: seeds the noise.
    """

    rays: int = 360
    range_min: float = 0.12
    range_max: float = 3.5
    noise: float = 0.01
    dropout: float = 0.01
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def prepare(self, core: NavCore) -> None:
        """Cast every environment's rays in one call when no disc is active (static scenes):
        a call per robot costs a kernel launch each."""
        s = core.sim
        self._cached = None
        if not s.disc_active.any():
            inc = 2.0 * math.pi / self.rays
            self._cached = s.scan(s.pose[:, 0], s.pose[:, 1], s.pose[:, 2], None,
                                  np.arange(self.rays) * inc)  # fmt: skip

    def __call__(self, core: NavCore, i: int, stamp: float | None = None) -> LaserScan:
        s = core.sim
        inc = 2.0 * math.pi / self.rays
        if getattr(self, "_cached", None) is not None:
            r = self._cached[i]
        else:
            on = s.disc_active[i]
            discs = np.c_[s.disc_pos[i, on], s.disc_radius[i, on]]
            x, y, th = s.pose[i]
            r = s.scan([x], [y], [th], discs, np.arange(self.rays) * inc)[0]
        miss = r >= self.range_max  # the simulator reports no return as its range_max
        r = r * (1.0 + self.noise * self.rng.standard_normal(self.rays))
        r[miss | (r > self.range_max) | (self.rng.random(self.rays) < self.dropout)] = math.inf
        r[np.isfinite(r)] = np.maximum(r[np.isfinite(r)], self.range_min)
        return LaserScan(r, 0.0, inc, self.range_min, self.range_max, stamp)


@dataclass
class DrivenEpisodes:
    """Seeded episodes driven by a navigator."""

    seeds: np.ndarray
    outcome: np.ndarray
    """1 success, 2 collision, 3 timeout (as ``deconav eval``)."""
    steps: np.ndarray
    commands: int
    """Navigator commands issued."""
    mismatches: int
    """Commands whose action differed from the model's on the simulator's own observation
    (``deconav eval``'s action), when compared."""
    max_action_diff: float
    """Largest difference of a continuous action from eval's (0 for discrete actions)."""


def drive_episodes(
    model: str,
    seeds: Sequence[int],
    scenario: str | None = None,
    obstacles: str | None = None,
    scan: Callable[[NavCore, int, float | None], LaserScan] = sim_scan,
    compare: bool = True,
    backend: str = "auto",
) -> DrivenEpisodes:
    """Drive one episode per seed with a navigator per episode, fed only sensor messages.

    The simulator runs batched as ``deconav eval`` runs it (one environment per seed, the
    same env options), so with ``compare`` the model's action on the simulator's own
    observation (eval's action) is known at every step and counted against the navigator's.

    Args:
        model: run directory, model file or ``.onnx`` graph.
        seeds: episode seeds (``deconav eval --seed S`` runs seeds ``S, S+1, ...``).
        scenario: the scenario (default: the model's).
        obstacles: for models that read moving obstacles: ``truth`` (the simulator's disc
            states) or ``tracker`` (the navigator's lidar tracker); None: what the model was
            trained on (its ``obstacle_source``), so that eval's actions are the reference.
        scan: builds a scan of environment ``i`` (default: the simulator's own beams).
        compare: count the navigator's actions against eval's.
        backend: the navigator's backend (``auto``, ``torch``, ``onnx``).
    """
    seeds = np.asarray(list(seeds), dtype=np.int64)
    n = len(seeds)
    navs = [Navigator(model, scenario, backend=backend) for _ in range(n)]
    nav0 = navs[0]
    if obstacles is None:
        obstacles = nav0.core.config.obstacle_source
    if obstacles not in ("truth", "tracker"):
        raise ValueError(f"obstacles {obstacles!r}: use 'truth' or 'tracker'")
    core = NavCore(
        scenario or nav0.policy.scenario, n, seed=[int(s) for s in seeds],
        **nav0.policy.env_options(),
    )  # fmt: skip
    reference = None
    if compare:
        from deconav.deploy.backends import TorchPolicy

        reference = nav0.policy if isinstance(nav0.policy, TorchPolicy) else TorchPolicy(model)
    core.reset()
    dt = core.world.episode.dt
    outcome = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=bool)
    commands = mismatches = 0
    max_diff = 0.0
    while running.any():
        ref = reference.controller.act_batch(core.obs) if reference is not None else None
        actions = [_zero_action(core)] * n  # finished episodes: stepped on, not counted
        if hasattr(scan, "prepare"):
            scan.prepare(core)
        for i in np.flatnonzero(running):
            t = float(core.sim.steps[i]) * dt
            truth = sim_obstacles(core, i) if obstacles == "truth" else None
            navs[i].command(
                scan(core, i, t), sim_odometry(core, i, t), core.sim.goal[i], now=t,
                obstacles=truth,
            )  # fmt: skip
            a = navs[i].action
            if a is None:  # stopped (an invalid scan): the sim gets the zero command
                a = _zero_action(core)
            commands += 1
            if ref is not None:
                if core.action_table is not None:
                    mismatches += int(a != ref[i])
                else:
                    diff = float(np.max(np.abs(np.asarray(a) - ref[i])))
                    max_diff = max(max_diff, diff)
                    mismatches += int(diff > 0)
            actions[i] = a
        out = core.step(np.asarray(actions))
        ended = running & (out["outcome"] != RUNNING)
        outcome[ended] = out["outcome"][ended]
        steps[ended] = core.sim.steps[ended]
        running &= ~ended
    return DrivenEpisodes(seeds, outcome, steps, commands, mismatches, max_diff)


def _zero_action(core: NavCore):
    """The action that commands (0, 0)."""
    if core.action_table is None:
        return np.array([-1.0, 0.0], dtype=np.float32)
    return int(np.flatnonzero((core.action_table == 0.0).all(axis=1))[0])
