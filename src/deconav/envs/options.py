"""The environment's options, and the observation layout they give, in one place.

:class:`EnvOptions` are the keyword options of :class:`~deconav.envs.nav_env.DecoNavEnv` and
:class:`~deconav.envs.vector_env.DecoNavVectorEnv` (besides the reward), and the ``env`` part of
every trainer's config. :class:`ObservationLayout` derives from them where each value sits in an
observation: the env fills its frames by it, the docs print it (:meth:`ObservationLayout.table`)
and a navigator on a real robot builds its observation by it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deconav.errors import ConfigError


@dataclass
class EnvOptions:
    """How the agent sees and drives the robot."""

    action_type: str = "discrete"
    """``discrete``: ``Discrete(len(linear) * len(angular))``, index = i_v * len(angular) + i_w;
    ``continuous``: ``Box(-1, 1, (2,))`` mapped to v = (a0 + 1) / 2 * v_max, w = a1 * w_max."""
    linear_levels: Sequence[float] = (0.0, 0.11, 0.22)
    """Discrete linear velocities (m/s)."""
    angular_levels: Sequence[float] = (-1.5, -0.75, 0.0, 0.75, 1.5)
    """Discrete angular velocities (rad/s)."""
    frame_stack: int = 1
    """Observation = the last k frames, oldest first (1 = no stacking)."""
    beams: int | None = None
    """Override the scenario's lidar beam count (None keeps it; 24 in the built-in scenarios)."""
    path_hint: bool = False
    """Append the direction of the shortest drivable path to the goal (the downhill direction of
    the geodesic distance on the known plan, relative to the heading, / pi): what a global
    planner on the building's plan gives a local one. On a site scenario the plan has no
    clutter, so the hint leads through doors and past columns, not round pallets. Not the
    paper's observation; off by default."""
    map_pose: bool = False
    """Append the robot's pose on the map, as a localiser (AMCL) on the known floor plan gives
    it: ``[x, y]`` relative to the map's centre over its half-size, and ``cos, sin`` of the
    heading, each in [-1, 1]. Lets a policy learn where things happen in its scene (where the
    workers turn, which passages they cross); not the paper's observation; off by default."""
    obstacle_tracks: int = 0
    """Append the k nearest moving obstacles as a people/cart tracker reports them, nearest
    first: ``[seen, x / range_max, y / range_max, vx / track_speed, vy / track_speed]`` each, in
    the robot frame (x ahead, y left), velocity over ground rotated into that frame, position of
    the disc's centre; ``seen`` = 1 for an active disc whose surface is within the lidar's range,
    else the row is zeros. Occlusion is ignored (a tracker that keeps a track behind another
    obstacle). A velocity cue a single lidar frame lacks; not the paper's observation; 0 = off."""
    action_lookahead: int = 0
    """Append, for every discrete action, for how long it could be held without a collision:
    ``survived steps / H`` over the next H steps, the robot on the held action's arc and the
    tracked discs (as ``obstacle_tracks``) at constant velocity (:mod:`deconav.envs.lookahead`,
    a dynamic window's check). A map-based cue like ``path_hint``, not the paper's observation;
    discrete actions only; 0 = off. The static map it checks is the known plan: on a site
    scenario the structure without the clutter (which the robot sees only by its lidar)."""
    obstacle_source: str = "truth"
    """Where ``obstacle_tracks`` and ``action_lookahead`` read the moving obstacles: ``truth``,
    the simulator's disc states (every active disc within range, occlusion ignored); or
    ``tracker``, what a lidar tracker estimates from each environment's own scan
    (:class:`~deconav.envs.tracking.TrackerBatch`: returns the static map does not explain,
    clustered, constant-velocity Kalman tracks, radius the scenario's largest disc's), the
    navigator's tracker on a robot (:mod:`deconav.deploy.navigator`): train on what the robot
    will see. On a site scenario each environment's tracker knows its floor's plan, not the
    clutter, and leaves out the clusters of returns that no disc fits (a pallet's face)."""
    lookahead_switch: bool = False
    """With ``action_lookahead``: after each action's first step, the best of all actions may be
    held for the rest of the horizon (is there a way out after this action?), instead of the
    same action throughout."""
    lookahead_turnback: bool = False
    """With ``action_lookahead``: append a second value per action, the same survival if every
    tracked disc may turn back at any moment of the horizon (anywhere between ``p - u t`` and
    ``p + u t``): the caution a constant-velocity prediction lacks where workers reverse."""
    lookahead_reflect: bool = False
    """With ``action_lookahead``: predict each tracked disc bouncing off the static map (the
    simulator's own reflection) instead of passing through walls at constant velocity."""
    lookahead_scan: bool = False
    """With ``action_lookahead``: the current scan's returns that neither the static map nor a
    tracked disc explains are obstacles too, so on a site the lookahead sees the clutter the
    known plan lacks, as a robot's lidar does (:mod:`deconav.envs.lookahead`)."""
    goal_scale: float | None = None
    """Goal distances enter the observation as ``min(d / goal_scale, 1)`` (m). None: the map's
    diagonal, as in the paper, so the same distance reads differently on another map; on a site
    scenario the diagonal of the largest floor it draws. A policy meant for many maps (the
    generalist) wants a number here, fixed with the model."""
    layout_episodes: int = 10
    """On a site scenario in training: episodes an environment drives on one generated floor
    (new start, goal and movers each time) before it takes the next floor. Evaluation gives
    every episode its own floor."""
    lidar_scale: str = "linear"
    """How ranges enter the observation: ``linear`` (r / range_max) or ``log``
    (log(r / range_min) / log(range_max / range_min), finer resolution near obstacles, where it
    matters); both in [0, 1]."""

    @property
    def num_actions(self) -> int:
        """Discrete actions (``len(linear_levels) * len(angular_levels)``); 2 values if
        continuous."""
        if self.action_type != "discrete":
            return 2
        return len(self.linear_levels) * len(self.angular_levels)


def check_options(options: EnvOptions, source: str | Path | None = None, prefix: str = "") -> None:
    """Refuse options that cannot work (one :class:`ConfigError` naming ``source`` and the
    field, ``prefix`` + its name)."""
    o = options
    whole = lambda v: isinstance(v, int) and not isinstance(v, bool)  # noqa: E731
    checks = [
        (o.action_type in ("discrete", "continuous"), "action_type", "use 'discrete' or 'continuous'"),
        (whole(o.frame_stack) and o.frame_stack >= 1, "frame_stack", "must be at least 1"),
        (o.beams is None or (whole(o.beams) and o.beams >= 1), "beams", "must be at least 1"),
        (whole(o.obstacle_tracks) and o.obstacle_tracks >= 0, "obstacle_tracks",
         "must be a whole number >= 0"),
        (whole(o.action_lookahead) and o.action_lookahead >= 0, "action_lookahead",
         "must be a whole number of steps >= 0"),
        (not o.action_lookahead or o.action_type == "discrete", "action_lookahead",
         "needs discrete actions (action_type)"),
        (o.action_lookahead or not o.lookahead_turnback, "lookahead_turnback",
         "needs action_lookahead > 0"),
        (o.action_lookahead or not o.lookahead_reflect, "lookahead_reflect",
         "needs action_lookahead > 0"),
        (o.action_lookahead or not o.lookahead_scan, "lookahead_scan",
         "needs action_lookahead > 0"),
        (o.obstacle_source in ("truth", "tracker"), "obstacle_source",
         "use 'truth' or 'tracker'"),
        (o.obstacle_source == "truth" or o.obstacle_tracks or o.action_lookahead,
         "obstacle_source", "'tracker' needs obstacle_tracks or action_lookahead > 0"),
        (o.lidar_scale in ("linear", "log"), "lidar_scale", "use 'linear' or 'log'"),
        (o.goal_scale is None or (isinstance(o.goal_scale, (int, float)) and not isinstance(
            o.goal_scale, bool) and 0 < o.goal_scale < float("inf")), "goal_scale",
         "must be a distance > 0 (m), or null for the map's diagonal"),
        (whole(o.layout_episodes) and o.layout_episodes >= 1, "layout_episodes",
         "must be a whole number >= 1"),
        (len(o.linear_levels) >= 1, "linear_levels", "needs at least one velocity"),
        (len(o.angular_levels) >= 1, "angular_levels", "needs at least one velocity"),
    ]  # fmt: skip
    for ok, name, problem in checks:
        if not ok:
            raise ConfigError(source, prefix + name, problem)


#: Values per obstacle track: seen, x, y, vx, vy.
TRACK_VALUES = 5


@dataclass(frozen=True)
class Part:
    """One named run of values in a frame: ``frame[start:stop]``, each in [low, 1]."""

    name: str
    start: int
    stop: int
    low: tuple[float, ...]
    meaning: str

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def size(self) -> int:
        return self.stop - self.start


class ObservationLayout:
    """Where each value of an observation sits, derived from :class:`EnvOptions` and the beams.

    A frame is the parts below in this order (switched-off options have size 0); the observation
    is ``frame_stack`` frames, oldest first. All values are float32 in [low, 1].

    Args:
        options: the env's options.
        beams: lidar beams (the scenario's, or ``options.beams``).
    """

    def __init__(self, options: EnvOptions, beams: int):
        o = options
        lookahead = o.num_actions * (1 + int(o.lookahead_turnback)) if o.action_lookahead else 0
        track_low = (0.0, -1.0, -1.0, -1.0, -1.0)  # seen, x, y, vx, vy
        spec = [
            ("lidar", beams, (0.0,), "ranges / range_max (or log-scaled, lidar_scale)"),
            ("goal_distance", 1, (0.0,), "goal distance / map diagonal, at most 1"),
            ("heading_error", 1, (-1.0,), "heading error to the goal / pi"),
            ("v", 1, (0.0,), "linear velocity / v_max"),
            ("w", 1, (-1.0,), "angular velocity / w_max"),
            ("previous_v", 1, (0.0,), "previous commanded v / v_max"),
            ("previous_w", 1, (-1.0,), "previous commanded w / w_max"),
            ("path_hint", int(o.path_hint), (-1.0,), "shortest-path direction / pi (path_hint)"),
            ("map_pose", 4 * int(o.map_pose), (-1.0,), "x, y over the map's half-size, cos, sin"),
            ("obstacle_tracks", TRACK_VALUES * o.obstacle_tracks, track_low,
             "per track: seen, x, y / range_max, vx, vy / track_speed (obstacle_tracks)"),
            ("action_lookahead", lookahead, (0.0,),
             "per action: survived steps / H (a second block with lookahead_turnback)"),
        ]  # fmt: skip
        self.parts: dict[str, Part] = {}
        start = 0
        for name, size, low, meaning in spec:
            self.parts[name] = Part(name, start, start + size, low, meaning)
            start += size
        self.beams = beams
        self.frame_stack = o.frame_stack
        self.frame_dim = start
        self.obs_dim = start * o.frame_stack

    def __getitem__(self, name: str) -> slice:
        """The slice of part ``name`` within a frame."""
        return self.parts[name].slice

    def low(self) -> np.ndarray:
        """Lower bounds of one frame's values (the upper bounds are all 1)."""
        low = np.zeros(self.frame_dim, dtype=np.float32)
        for p in self.parts.values():
            if p.size:
                low[p.slice] = np.resize(np.asarray(p.low, dtype=np.float32), p.size)
        return low

    def table(self) -> str:
        """The layout as a reStructuredText/Markdown-friendly table, for docs and ``--help``."""
        rows = [f"{'values':>9}  {'part':<17} meaning"]
        for p in self.parts.values():
            if p.size:
                rows.append(f"{p.start:>4}-{p.stop - 1:<4}  {p.name:<17} {p.meaning}")
        return "\n".join(rows)
