"""Observations, actions and rewards over a :class:`~deconav.sim.BatchSim`, for N environments.

Shared by the single :class:`~deconav.envs.nav_env.DecoNavEnv` and the batched
:class:`~deconav.envs.vector_env.DecoNavVectorEnv`, so both give identical numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from deconav.envs.layouts import SiteFloor, SiteLayouts, max_discs, with_beams
from deconav.envs.lookahead import ACTION_SURVIVAL_ARGS, action_survival
from deconav.envs.observe import (
    COLLISION,
    OBSERVE_ARGS,
    RUNNING,
    SUCCESS,
    TIMEOUT,
    observe,
    step_rewards,
)
from deconav.envs.options import TRACK_VALUES, EnvOptions, ObservationLayout, check_options
from deconav.envs.reward import RewardConfig, reward_config
from deconav.envs.scenario import Scenario, load_scenario
from deconav.envs.tracking import TrackerBatch
from deconav.errors import ConfigError, DecoNavError
from deconav.sim import BatchSim
from deconav.sim.geodesic import GeodesicBank, GeodesicField
from deconav.sim.kernels import kernel_args, wrap_angle

__all__ = [
    "COLLISION", "RUNNING", "SUCCESS", "TIMEOUT", "EnvConfig", "EnvOptions", "NavCore",
    "ObservationLayout", "env_config",
]  # fmt: skip


@dataclass
class EnvConfig(EnvOptions):
    """:class:`~deconav.envs.options.EnvOptions` resolved for one env: with its reward terms."""

    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward terms; see :mod:`deconav.envs.reward`."""


def env_config(
    scenario: Scenario, overrides: Mapping[str, Any] | None = None, reward: Any = None
) -> EnvConfig:
    """The scenario's settings with ``overrides`` (keyword arguments of the env) applied."""
    values = dict(overrides or {})
    unknown = set(values) - set(EnvConfig.__dataclass_fields__)
    if unknown:
        raise ConfigError(None, sorted(unknown)[0], "unknown environment option")
    rcfg = (
        reward_config(scenario.reward, scenario.source)
        if reward is None
        else reward_config(reward, "reward options")
    )
    values.pop("reward", None)
    cfg = EnvConfig(reward=rcfg, **values)
    check_options(cfg)
    return cfg


class NavCore:
    """N navigation tasks on one scenario: the parts of an env that are not Gymnasium plumbing.

    On a site scenario (a floor per episode seed) every environment drives a floor of its own
    (:mod:`deconav.envs.layouts`): ``layout_seeds`` gives each environment the floor of that
    seed (evaluation: one episode each); without it the run's seed starts a stream of training
    floors, each driven for ``layout_episodes`` episodes.

    The observation of one environment is laid out by :attr:`layout`, an
    :class:`~deconav.envs.options.ObservationLayout` of the options: ``frame_stack`` frames,
    oldest first, each ``[lidar (B), goal distance, heading error, v, w, previous v, previous
    w]``, then the path hint (1 value), the map pose (4), the obstacle tracks (5 per track) and
    the action lookahead (1 or 2 per action) when switched on; all float32 in [low, 1].
    """

    #: Values per obstacle track: seen, x, y, vx, vy.
    TRACK_VALUES = TRACK_VALUES
    #: ``lookahead_scan``: a return this far (m) beyond a tracked disc's radius is still that
    #: disc's (a tracker's centre is off by a few centimetres).
    SCAN_TOLERANCE = 0.1
    #: A site's tracker: a cluster of returns off the plan that no disc fits within this RMS
    #: misfit (m) is clutter, not a mover (:class:`~deconav.envs.tracking.LidarTracker`).
    CLUTTER_RMS = 0.05

    def __init__(
        self,
        scenario: str | Scenario,
        num_envs: int,
        seed: int | None = None,
        reward: Any = None,
        layout_seeds: Any = None,
        **options: Any,
    ):
        self.scenario = sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.config = cfg = env_config(sc, options, reward)
        self.world = world = with_beams(sc.world, cfg.beams)
        self.num_envs = num_envs
        self.site_layouts = None
        if sc.site is not None:
            run_seed = seed if seed is None or np.isscalar(seed) else None
            seeds = None if layout_seeds is None else [int(s) for s in layout_seeds]
            self.site_layouts = SiteLayouts(
                sc, num_envs, run_seed, seeds, cfg.layout_episodes, cfg.beams
            )
            layouts = [f.arrays for f in self.site_layouts.floors]
            self.sim = BatchSim(world, num_envs, seed, layouts=layouts, max_discs=max_discs(sc))
        elif layout_seeds is not None:
            raise DecoNavError(f"{sc.name}: layout_seeds is for site scenarios (docs/sites.md)")
        else:
            self.sim = BatchSim(world, num_envs, seed)
        robot = world.robot
        self.v_max, self.w_max = robot.v_max, robot.w_max
        self.layout = layout = ObservationLayout(cfg, world.lidar.beams)
        self.pose_offset = layout["map_pose"].start
        self.track_offset = layout["obstacle_tracks"].start
        self.lookahead_offset = layout["action_lookahead"].start
        #: Lookahead values per frame: one per action, twice with the turn-back values.
        self.lookahead_values = layout.parts["action_lookahead"].size
        self.frame_dim = layout.frame_dim
        # Velocities in the tracks are divided by this: the fastest disc, at least v_max.
        self.track_speed = max([robot.v_max, *_disc_speeds(sc)])
        self.obs_dim = layout.obs_dim
        self.goal_scale = cfg.goal_scale if cfg.goal_scale is not None else _diagonal(sc)
        # The map pose's frame, per environment (each its own floor on a site scenario).
        self.map_centre = np.zeros((num_envs, 2))
        self.map_half_size = np.zeros((num_envs, 2))
        for i in range(num_envs):
            self._set_map_frame(i, self.sim.layout(i).world.grid)

        if cfg.action_type == "discrete":
            lv = np.asarray(cfg.linear_levels, dtype=np.float64)
            av = np.asarray(cfg.angular_levels, dtype=np.float64)
            self.action_table = np.stack(np.meshgrid(lv, av, indexing="ij"), -1).reshape(-1, 2)
            self.single_action_space: spaces.Space = spaces.Discrete(len(self.action_table))
        else:
            self.action_table = None
            self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        low = layout.low()
        high = np.ones(self.frame_dim, dtype=np.float32)
        self.single_observation_space = spaces.Box(
            np.tile(low, cfg.frame_stack), np.tile(high, cfg.frame_stack), dtype=np.float32
        )

        n = num_envs
        self._reward_geodesic = cfg.reward.shaping and cfg.reward.progress_metric == "geodesic"
        self._fields: dict[int, tuple[Any, GeodesicField]] = {}  # by grid: (grid, field)
        self.reward_fields = self.hint_fields = None
        if self._reward_geodesic:  # on the true map (the clutter too): a training signal
            self.reward_fields = GeodesicBank([self._field(i, None) for i in range(n)])
        if cfg.path_hint:  # on the known plan: what the robot may know
            plans = [self._plan(i) for i in range(n)]
            if self.reward_fields is not None and all(
                p is self.sim.layout(i).world.grid for i, p in enumerate(plans)
            ):
                self.hint_fields = self.reward_fields  # one map: one field
            else:
                self.hint_fields = GeodesicBank([self._field(i, p) for i, p in enumerate(plans)])
        # The lookahead's static map: the known plan (a site's clutter is seen by the lidar only).
        self.plan_clear = None
        own_plan = any(self._plan(i) is not self.sim.layout(i).world.grid for i in range(n))
        if own_plan and cfg.action_lookahead:
            first = self.sim.layout(0).clear
            self.plan_clear = np.zeros((n, *first.shape), dtype=np.float32)
            for i in range(n):
                self._set_plan_clear(i)
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._every = np.arange(n)
        self.prev_cmd = np.zeros((n, 2))
        self.phi = np.zeros((n, 3))  # potentials of the current state, by term
        self.ep_return = np.zeros(n)
        self.ep_length = np.zeros(n, dtype=np.int64)
        #: Where the observation reads the moving discs (``disc_pos``, ``disc_vel``,
        #: ``disc_radius``, ``disc_active``): the simulator, or a tracker per environment on its
        #: own scan (``obstacle_source``).
        self.obstacle_states: Any = self.sim
        self.trackers = None
        if cfg.obstacle_source == "tracker":
            # On a site the tracker knows the plan, as the robot does: the clutter's returns
            # are not the plan's, and only those that look like a disc are tracked.
            self.trackers = TrackerBatch(world, n, world.episode.dt, **self.tracker_options())
            if self.site_layouts is not None:
                for i in range(n):
                    self._set_tracker_map(i)
            self.obstacle_states = self.trackers

    # -- maps ----------------------------------------------------------------------------------

    def _plan(self, i: int):
        """Environment ``i``'s known plan: its floor's, or the scenario's."""
        if self.site_layouts is not None:
            return self.site_layouts.floors[i].plan
        return self.scenario.known_plan

    def _field(self, i: int, grid) -> GeodesicField:
        """A distance field on ``grid`` (None: environment ``i``'s true map), one per grid (on
        a site scenario the floor's own, perhaps built ahead by a worker)."""
        res = self.config.reward.geodesic_resolution
        if self.site_layouts is not None:
            floor = self.site_layouts.floors[i]
            which = "map" if grid is None else "plan"
            return floor.field(which, self.world.robot.collision_radius, res)
        grid = self.sim.layout(i).world.grid if grid is None else grid
        held = self._fields.get(id(grid))
        if held is None or held[0] is not grid:  # (an id is reused once its grid is gone)
            if len(self._fields) > 4 * self.num_envs:  # floors long replaced
                self._fields.clear()
            field = GeodesicField(grid, self.world.robot.collision_radius, res)
            held = self._fields[id(grid)] = (grid, field)
        return held[1]

    def _set_map_frame(self, i: int, grid) -> None:
        x0, x1, y0, y1 = grid.extent
        self.map_centre[i] = (x0 + x1) / 2, (y0 + y1) / 2
        self.map_half_size[i] = (x1 - x0) / 2, (y1 - y0) / 2

    def seed_layouts(self, seed: int | None) -> None:
        """Training on a site scenario: start the floor sequence of run seed ``seed`` (it is a
        function of the seed alone); nothing on a fixed scenario or a fixed set of floors."""
        if self.site_layouts is not None and not self.site_layouts.fixed:
            for i, floor in self.site_layouts.restart(seed):
                self._put_floor(i, floor)

    def _set_plan_clear(self, i: int) -> None:
        """Environment ``i``'s known plan as the lookahead's clearance field (the plan has its
        floor's cells, so it lies in the floor's slot frame)."""
        if self.site_layouts is not None:
            field = self.site_layouts.floors[i].plan_clearance()
        else:
            field = self._plan(i).framed().clearance
        h, w = field.shape
        if h > self.plan_clear.shape[1] or w > self.plan_clear.shape[2]:
            grown = np.zeros((self.num_envs, max(h, self.plan_clear.shape[1]),
                              max(w, self.plan_clear.shape[2])), dtype=np.float32)  # fmt: skip
            grown[:, : self.plan_clear.shape[1], : self.plan_clear.shape[2]] = self.plan_clear
            self.plan_clear = grown
        self.plan_clear[i] = 0.0
        self.plan_clear[i, :h, :w] = field

    def tracker_options(self) -> dict[str, Any]:
        """The :class:`~deconav.envs.tracking.LidarTracker` settings of this scenario (the
        navigator's too): the largest mover's radius; on a site, whose known plan lacks the
        clutter, ``clutter_rms``."""
        site = self.site_layouts is not None
        return dict(radius=_disc_radius(self.scenario),
                    clutter_rms=self.CLUTTER_RMS if site else None)  # fmt: skip

    def tracker_map(self, i: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Environment ``i``'s known plan as a tracker's static map (``LidarTracker.set_map``):
        its clearance, origin and cell size."""
        if self.site_layouts is None:
            return self.sim.clear_field, self.sim.origin, self.sim.res
        floor = self.site_layouts.floors[i]
        return floor.plan_clearance(), floor.arrays.origin, self.sim.res

    def _set_tracker_map(self, i: int) -> None:
        self.trackers.set_map(i, *self.tracker_map(i))

    def _put_floor(self, i: int, floor: SiteFloor) -> None:
        """Environment ``i`` on ``floor`` from its next episode on."""
        self.sim.set_layout(i, floor.arrays)
        self._set_map_frame(i, floor.arrays.world.grid)
        if self.plan_clear is not None:
            self._set_plan_clear(i)
        if self.trackers is not None:
            self._set_tracker_map(i)
        if self.reward_fields is not None:
            self.reward_fields.set_field(i, self._field(i, None))
        if self.hint_fields is not None and self.hint_fields is not self.reward_fields:
            self.hint_fields.set_field(i, self._field(i, floor.plan))

    # -- actions -------------------------------------------------------------------------------

    def commands(self, actions: Any) -> np.ndarray:
        """Velocity commands ``(N, 2)`` from a batch of actions; out-of-range values are clipped."""
        a = np.asarray(actions)
        if self.action_table is not None:
            a = a.reshape(self.num_envs)
            if a.dtype.kind == "f" and np.isnan(a).any():
                raise ValueError("action contains NaN; expected action indices")
            a = a.astype(np.int64, copy=False)
            if ((a < 0) | (a >= len(self.action_table))).any():
                raise ValueError(f"discrete action out of range 0..{len(self.action_table) - 1}")
            return self.action_table[a]
        a = a.astype(np.float64, copy=False).reshape(self.num_envs, 2)
        if not np.isfinite(a).all():
            raise ValueError("action contains NaN or inf; expected values in [-1, 1]")
        a = np.clip(a, -1.0, 1.0)
        return np.stack([(a[:, 0] + 1.0) * 0.5 * self.v_max, a[:, 1] * self.w_max], axis=1)

    # -- observations --------------------------------------------------------------------------

    def _observe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The current frame ``(len(rows), frame_dim)`` and potentials ``(len(rows), 3)``."""
        sim, cfg, lid, r = self.sim, self.config, self.world.lidar, self.config.reward
        frame = np.empty((len(rows), self.frame_dim), dtype=np.float32)
        phi = np.empty((len(rows), 3))
        if self._reward_geodesic:
            dist, by_row = self.goal_distance_for_reward(rows), True
        else:
            dist, by_row = sim.goal_dist, False
        values = dict(
            rows=rows, ranges=sim.ranges, goal_dist=sim.goal_dist, heading_err=sim.heading_err,
            vel=sim.vel, prev_cmd=self.prev_cmd, clearance=sim.clearance, dist=dist,
            dist_by_row=by_row, log_scale=cfg.lidar_scale == "log", range_min=lid.range_min,
            range_max=lid.range_max, goal_scale=self.goal_scale, v_max=self.v_max,
            w_max=self.w_max, shaping=r.shaping, c_progress=r.c_progress, c_heading=r.c_heading,
            c_clearance=r.c_clearance, heading_deadband=r.heading_deadband,
            clearance_window=r.clearance_window, frame=frame, phi=phi,
        )  # fmt: skip
        observe(*kernel_args(OBSERVE_ARGS, values))
        if cfg.path_hint:
            frame[:, self.layout["path_hint"].start] = self.path_heading(rows) / math.pi
        if cfg.map_pose:
            pose = sim.pose[rows]
            j = self.pose_offset
            frame[:, j : j + 2] = np.clip(
                (pose[:, :2] - self.map_centre[rows]) / self.map_half_size[rows], -1, 1
            )
            frame[:, j + 2] = np.cos(pose[:, 2])
            frame[:, j + 3] = np.sin(pose[:, 2])
        tracked = self.tracked_discs(rows) if cfg.obstacle_tracks or cfg.action_lookahead else None
        if cfg.obstacle_tracks:
            frame[:, self.track_offset : self.lookahead_offset] = self.obstacle_tracks(
                rows, tracked
            )
        if cfg.action_lookahead:
            frame[:, self.lookahead_offset :] = self.action_survival(rows, tracked[1])
        return frame, phi

    def path_heading(self, rows: np.ndarray | slice) -> np.ndarray:
        """Angle from the heading to the downhill direction of the geodesic distance on the
        known plan."""
        s, g = self.sim, self.hint_fields
        which = np.arange(self.num_envs)[rows]
        x, y, th = s.pose[rows, 0], s.pose[rows, 1], s.pose[rows, 2]
        h = g.res
        look = g.lookup
        dx = look(which, x + h, y) - look(which, x - h, y)
        dy = look(which, x, y + h) - look(which, x, y - h)
        ang = np.arctan2(-dy, -dx) - th
        return (ang + math.pi) % (2 * math.pi) - math.pi

    def tracked_discs(self, rows: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
        """``(surface distance, seen)`` of every moving disc, ``(n, m)`` each: seen = active and
        its surface within the lidar's range (what a tracker reports; occlusion ignored), of
        :attr:`obstacle_states`."""
        s = self.obstacle_states
        rel = s.disc_pos[rows] - self.sim.pose[rows, None, :2]
        surface = np.hypot(rel[..., 0], rel[..., 1]) - s.disc_radius[rows]
        return surface, s.disc_active[rows] & (surface <= self.world.lidar.range_max)

    def obstacle_tracks(
        self, rows: np.ndarray | slice, tracked: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray:
        """The ``(n, 5 k)`` track values of :attr:`EnvConfig.obstacle_tracks`, nearest first;
        ``tracked`` is :meth:`tracked_discs` of ``rows`` if already at hand."""
        k = self.config.obstacle_tracks
        s = self.obstacle_states
        pose = self.sim.pose[rows]
        n = len(pose)
        out = np.zeros((n, k, self.TRACK_VALUES), dtype=np.float32)
        if s.disc_pos.shape[1] == 0:
            return out.reshape(n, k * self.TRACK_VALUES)
        th = pose[:, 2:3]
        c, sn = np.cos(th), np.sin(th)
        rel = s.disc_pos[rows] - pose[:, None, :2]
        vel = s.disc_vel[rows]
        # World frame to robot frame: rotate by -theta.
        x, y = c * rel[..., 0] + sn * rel[..., 1], -sn * rel[..., 0] + c * rel[..., 1]
        vx, vy = c * vel[..., 0] + sn * vel[..., 1], -sn * vel[..., 0] + c * vel[..., 1]
        surface, seen = self.tracked_discs(rows) if tracked is None else tracked
        order = np.argsort(np.where(seen, surface, np.inf), axis=1, kind="stable")[:, :k]
        m = order.shape[1]
        pick = np.take_along_axis
        r_max, v_scale = self.world.lidar.range_max, self.track_speed
        fields = (seen, x / r_max, y / r_max, vx / v_scale, vy / v_scale)
        for f, values in enumerate(fields):
            out[:, :m, f] = pick(values, order, axis=1)
        out[:, :m] *= out[:, :m, :1]  # rows of unseen discs are all zeros
        np.clip(out, -1.0, 1.0, out=out)
        return out.reshape(n, k * self.TRACK_VALUES)

    def action_survival(self, rows: np.ndarray, seen: np.ndarray | None = None) -> np.ndarray:
        """``(len(rows), A)``: the share of the :attr:`EnvConfig.action_lookahead` steps the
        robot stays clear after each discrete action (:mod:`deconav.envs.lookahead`), then as
        many again if discs may turn back (``lookahead_turnback``); ``seen`` is the tracker's
        flags of ``rows`` (:meth:`tracked_discs`) if already at hand."""
        s, o, robot, cfg = self.sim, self.obstacle_states, self.world.robot, self.config
        out = np.empty((len(rows), self.lookahead_values), dtype=np.float32)
        if seen is None:
            seen = self.tracked_discs(rows)[1]
        values = dict(
            rows=rows, pose=s.pose, vel=s.vel, actions=self.action_table,
            horizon=cfg.action_lookahead, switch=cfg.lookahead_switch,
            turnback=cfg.lookahead_turnback, reflect=cfg.lookahead_reflect,
            dt=self.world.episode.dt, v_max=robot.v_max, w_max=robot.w_max, dv_max=s.dv_max,
            dw_max=s.dw_max, env_slot=s.env_slot,
            clear=s.slots.clear if self.plan_clear is None else self.plan_clear,
            origin=s.slots.origin, res=s.res,
            inv_res=1.0 / s.res, collision_radius=robot.collision_radius, disc_pos=o.disc_pos,
            disc_vel=o.disc_vel, disc_radius=o.disc_radius, seen=seen, scan=cfg.lookahead_scan,
            ranges=s.ranges, beam_cos=s.beam_cos, beam_sin=s.beam_sin,
            range_max=self.world.lidar.range_max, scan_tolerance=self.SCAN_TOLERANCE, out=out,
        )  # fmt: skip
        action_survival(*kernel_args(ACTION_SURVIVAL_ARGS, values))
        return out

    def sense_frame(
        self,
        ranges: np.ndarray,
        pose: np.ndarray,
        vel: np.ndarray,
        goal: np.ndarray,
        prev_cmd: np.ndarray,
        discs: np.ndarray | None = None,
    ) -> np.ndarray:
        """The current frame ``(frame_dim,)`` of a robot known from its sensors, not simulated:
        what :mod:`deconav.deploy` drives a real robot with, through the same code as the
        simulator's observations. The values are written into environment 0, so a core used
        this way (one environment) is an observation builder and is not to be stepped.

        Args:
            ranges: ``(beams,)`` lidar ranges (m), already in ``[range_min, range_max]``, beam 0
                ahead, counter-clockwise.
            pose: ``(x, y, theta)`` on the map (the frame of the goal and of ``discs``).
            vel: ``(v, w)`` as measured (odometry).
            goal: ``(x, y)``; a new goal recomputes the geodesic map of ``path_hint``.
            prev_cmd: ``(v, w)`` last commanded.
            discs: ``(k, 5)`` moving obstacles ``(x, y, vx, vy, radius)`` as a tracker reports
                them (for ``obstacle_tracks`` and ``action_lookahead``); None: none.
        """
        s = self.sim
        s.ranges[0] = ranges
        s.pose[0], s.vel[0] = pose, vel
        sensed = getattr(self, "_sensed_goal", None)  # the goal of the maps of environment 0
        if not (sensed is not None and np.array_equal(sensed, goal)):
            for bank in self._banks():
                bank.compute(0, *goal)
            self._sensed_goal = np.array(goal, dtype=np.float64)
        s.goal[0] = goal
        dx, dy = s.goal[0] - s.pose[0, :2]
        s.goal_dist[0] = math.hypot(dx, dy)
        s.heading_err[0] = wrap_angle(math.atan2(dy, dx) - s.pose[0, 2])
        s.clearance[0] = float(np.min(ranges))  # the reward's potentials only, not the frame
        self.prev_cmd[0] = prev_cmd
        d = np.zeros((0, 5)) if discs is None else np.asarray(discs, dtype=np.float64)
        o = self.obstacle_states  # the navigator's own tracker gives the discs
        o.disc_pos, o.disc_vel = d[None, :, 0:2].copy(), d[None, :, 2:4].copy()
        o.disc_radius, o.disc_active = d[None, :, 4].copy(), np.ones((1, len(d)), dtype=bool)
        return self._observe(self._every[:1])[0][0]

    def _potentials(self, rows: np.ndarray | slice) -> np.ndarray:
        """``(Phi_r, Phi_g, Phi_d)`` of the current state of ``rows``, ``(len(rows), 3)``."""
        return self._observe(self._every[rows])[1]

    def _push_frame(self, frame: np.ndarray) -> None:
        f = self.frame_dim
        if self.config.frame_stack > 1:
            self.obs[:, :-f] = self.obs[:, f:]
        self.obs[:, -f:] = frame

    # -- episodes ------------------------------------------------------------------------------

    def reset(self, mask: np.ndarray | None = None) -> None:
        """New episodes where ``mask`` (all if None); their observations are refreshed."""
        rows = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        if self.site_layouts is not None:
            for i, floor in self.site_layouts.due(rows):
                self._put_floor(i, floor)
        self.sim.reset(mask)
        self._track(rows, new_episode=True)
        self.prev_cmd[rows] = 0.0
        for bank in self._banks():
            for i in rows:
                bank.compute(i, *self.sim.goal[i])
        self.ep_return[rows] = 0.0
        self.ep_length[rows] = 0
        frame, self.phi[rows] = self._observe(rows)
        self.obs[rows] = np.tile(frame, self.config.frame_stack)

    def start_episodes(self, seeds: Any) -> None:
        """Evaluation: environments ``0 .. len(seeds) - 1`` start the episodes of ``seeds``,
        bitwise as a new core built with ``seed=seeds`` (and ``layout_seeds=seeds`` on a
        site scenario) would; the other environments are left alone. One batch runs every
        chunk of an evaluation: its arrays (a few hundred MB of floors) are allocated once."""
        seeds = [int(s) for s in seeds]
        if len(seeds) > self.num_envs:
            raise ValueError(f"{len(seeds)} episodes for a batch of {self.num_envs}")
        if self.site_layouts is not None:
            for i, floor in self.site_layouts.assign(seeds):
                self._put_floor(i, floor)
        for i, s in enumerate(seeds):
            self.sim.seed_env(i, s)
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[: len(seeds)] = True
        self.reset(mask)

    def _track(self, rows: np.ndarray, new_episode: bool = False) -> None:
        """Fold the current scans of ``rows`` into their trackers (``obstacle_source:
        tracker``; new episodes start with no tracks). Once per control period, not per
        observation: a tracker's filter advances with every scan."""
        if self.trackers is not None:
            if new_episode:
                self.trackers.reset(rows)
            s = self.sim
            self.trackers.update(rows, s.ranges, s.pose, s.steps)

    def goal_distance_for_reward(self, rows: np.ndarray | slice) -> np.ndarray:
        """The distance in the progress potential: straight-line, or geodesic if configured."""
        s = self.sim
        if not self._reward_geodesic:
            return s.goal_dist[rows]
        which = np.arange(self.num_envs)[rows]
        return self.reward_fields.lookup(which, s.pose[rows, 0], s.pose[rows, 1]).astype(np.float64)

    def step(self, actions: Any, active: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Advance all environments (no reset). Returns reward, terminated, truncated, terms.

        ``active``: a mask of the environments to advance (None: all): an evaluation's
        finished episodes, which otherwise cost a full step and observation (the scan and the
        lookahead above all) until the batch's last one ends. The others stand as they are:
        not simulated, their observation kept, their reward that of a standing potential
        (their actions are not read)."""
        cmd = self.commands(actions)
        sim = self.sim
        rows = self._every if active is None else np.flatnonzero(active)
        sim.step(cmd, None if active is None else rows)
        self._track(rows)
        self.prev_cmd[:] = cmd
        cfg = self.config.reward
        frame, phi_next = self._observe(rows)
        if active is not None:  # the rows not observed keep their frame and potential
            frame_all, phi_all = self.obs[:, -self.frame_dim :].copy(), self.phi.copy()
            frame_all[rows], phi_all[rows] = frame, phi_next
            frame, phi_next = frame_all, phi_all
        n = self.num_envs
        reward, base, shaping = np.empty(n), np.empty(n), np.empty((n, 3))
        outcome, terminated = np.empty(n, dtype=np.int64), np.empty(n, dtype=bool)
        step_rewards(
            sim.collided, sim.reached, sim.truncated, self.phi, phi_next, cfg.gamma,
            cfg.terminal_potential_zero, cfg.goal_reward, cfg.collision_penalty, cfg.step_penalty,
            reward, base, shaping, outcome, terminated, self.ep_return, self.ep_length,
        )  # fmt: skip
        if not (np.isfinite(reward).all() and np.isfinite(frame).all()):
            self._refuse_non_finite(reward, frame)
        self._push_frame(frame)
        return {
            "reward": reward,
            "terminated": terminated,
            "truncated": sim.truncated.copy(),
            "reward_base": base,
            "reward_progress": shaping[:, 0],
            "reward_heading": shaping[:, 1],
            "reward_clearance": shaping[:, 2],
            "outcome": outcome,
        }

    def _refuse_non_finite(self, reward: np.ndarray, frame: np.ndarray) -> None:
        """Stop before a NaN reaches a learner (its weights, and every later checkpoint)."""
        i = int(np.flatnonzero(~(np.isfinite(reward) & np.isfinite(frame).all(axis=1)))[0])
        x, y, th = self.sim.pose[i]
        what = "reward" if not np.isfinite(reward[i]) else "observation"
        raise DecoNavError(
            f"{self.scenario.name}: environment {i}: a non-finite {what} at pose "
            f"({x:.3f}, {y:.3f}, {th:.3f}); this is a bug in deconav, please report it with the "
            "scenario and seed"
        )

    # -- state for checkpoints -----------------------------------------------------------------

    _CORE_STATE = ("obs", "prev_cmd", "phi", "ep_return", "ep_length")
    _SIM_STATE = (
        "pose", "vel", "goal", "steps", "rng", "path_len", "min_clear", "ranges", "clearance",
        "goal_dist", "heading_err", "collided", "reached", "truncated", "disc_pos", "disc_vel",
        "disc_speed", "disc_wp_idx", "disc_active", "disc_appear",
    )  # fmt: skip

    def _banks(self) -> list[GeodesicBank]:
        """The distance maps kept per environment: the reward's, the path hint's (one if
        shared)."""
        banks = [self.reward_fields, self.hint_fields]
        return [b for j, b in enumerate(banks) if b is not None and b not in banks[:j]]

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of every array that changes while stepping (restore with :meth:`set_state`)."""
        state = {f"core.{k}": getattr(self, k).copy() for k in self._CORE_STATE}
        for name, bank in zip(("geodesic_maps", "hint_maps"), self._banks(), strict=False):
            state[f"core.{name}"] = bank.maps.copy()
        state.update({f"sim.{k}": getattr(self.sim, k).copy() for k in self._SIM_STATE})
        if self.site_layouts is not None:
            state.update({f"floors.{k}": v for k, v in self.site_layouts.get_state().items()})
        if self.trackers is not None:  # tracks vary in number: restored by the trackers
            state.update({f"tracker.{k}": v for k, v in self.trackers.get_state().items()})
        return state

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Continue exactly where :meth:`get_state` was taken (same scenario and num_envs)."""
        tracker = {k.partition(".")[2]: v for k, v in state.items() if k.startswith("tracker.")}
        if tracker and self.trackers is None:
            raise ValueError("state has tracker.* arrays; this core's obstacle_source is truth")
        if self.site_layouts is not None:
            floors = {k.partition(".")[2]: v for k, v in state.items() if k.startswith("floors.")}
            for i, floor in self.site_layouts.set_state(floors):
                self._put_floor(i, floor)
        banks = dict(zip(("geodesic_maps", "hint_maps"), self._banks(), strict=False))
        for key, value in state.items():
            owner, _, name = key.partition(".")
            if owner in ("floors", "tracker"):
                continue
            value = np.asarray(value)
            if owner == "core" and name in banks:  # maps padded to the floors of their time
                banks[name].resize(value.shape[1:])
                banks[name].maps[...] = 0.0
                banks[name].maps[:, : value.shape[1], : value.shape[2]] = value
                continue
            target = self if owner == "core" else self.sim
            current = getattr(target, name)
            if value.shape != current.shape:
                raise ValueError(f"state {key}: shape {value.shape}, expected {current.shape}")
            current[...] = value.view(current.dtype) if value.dtype != current.dtype else value
        if self.trackers is not None:
            if not tracker:
                raise ValueError("state has no tracker.* arrays; obstacle_source is tracker")
            self.trackers.set_state(tracker)

    def episode_stats(self, rows: np.ndarray, outcome: np.ndarray) -> dict[str, np.ndarray]:
        """Summary of the episodes ending in ``rows`` (call before resetting them)."""
        s = self.sim
        return {
            "r": self.ep_return[rows].copy(),
            "l": self.ep_length[rows].copy(),
            "outcome": outcome[rows].copy(),
            "path_length": s.path_len[rows].copy(),
            "min_clearance": s.min_clear[rows].copy(),
        }


def _disc_speeds(scenario: Scenario) -> list[float]:
    """Top speeds of the scenario's moving obstacles (a site's workers and carts included; an
    episode of a site has the site's)."""
    scenario = scenario.drawn_from or scenario
    speeds = [d.speed[1] for d in scenario.world.discs]
    crowd = scenario.site.crowd if scenario.site is not None else None
    if crowd is not None:
        speeds += [crowd.worker_speed[1], crowd.cart_speed[1]]
    return speeds


def _disc_radius(scenario: Scenario) -> float | None:
    """The radius a tracker reports for every track: the largest moving obstacle's (a site's
    workers, carts and dropped material included); None: the tracker's default."""
    scenario = scenario.drawn_from or scenario
    radii = [d.radius for d in scenario.world.discs]
    crowd = scenario.site.crowd if scenario.site is not None else None
    if crowd is not None:
        radii += [crowd.worker_radius, crowd.cart_radius, crowd.drop_radius[1]]
    return max(radii, default=None)


def _diagonal(scenario: Scenario) -> float:
    """The default goal-distance scale: the map's diagonal; on generated floors the diagonal of
    the largest floor the scenario draws (one scale for every floor; an episode of a site has
    the site's)."""
    scenario = scenario.drawn_from or scenario
    floor = scenario.site.floor if scenario.site is not None else None
    if floor is not None:
        side = floor.size[1] + 2 * floor.outer_wall
        return math.hypot(side, side)
    x0, x1, y0, y1 = scenario.world.grid.extent
    return math.hypot(x1 - x0, y1 - y0)
