"""A batch of N independent worlds of one scenario, stepped in one compiled call.

>>> sim = BatchSim(world, num_envs=256, seed=0)
>>> sim.reset()                       # new episodes everywhere
>>> sim.step(np.tile([0.22, 0.0], (256, 1)))   # (v, w) per environment
>>> sim.ranges.shape, sim.collided.sum()

All state lives in NumPy arrays on the object (``pose``, ``ranges``, ``collided``, ...); step and
reset overwrite them in place. The simulator knows nothing about rewards or observations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from scipy import ndimage

from deconav.errors import DecoNavError
from deconav.sim import kernels
from deconav.sim.edges import MAX_EDGES_PER_TILE, EdgeIndex, boundary_edges, tile_index
from deconav.sim.grid import OccupancyGrid, close_diagonal_gaps
from deconav.sim.world import MOTIONS, WorldSpec

LIDAR_METHODS = ("auto", "edges", "march")


def _lidar_maps(
    framed: OccupancyGrid, range_max: float, method: str = "auto"
) -> tuple[np.ndarray, EdgeIndex]:
    """The lidar's view of a framed grid, with corner-only gaps closed: the march steps, and the
    boundary edges per tile (empty for the march: on ``"auto"`` when the map has too many edges
    for them to pay)."""
    if method not in LIDAR_METHODS:
        raise ValueError(f"lidar method must be one of {LIDAR_METHODS}, got {method!r}")
    occupied = close_diagonal_gaps(framed.occupied)
    closed = OccupancyGrid(occupied, framed.resolution, framed.origin)
    march = kernels.march_field(closed.clearance, framed.resolution)
    if method == "march":
        return march, EdgeIndex.empty()
    edges, axis = boundary_edges(occupied, framed.resolution, framed.origin)
    x0, x1, y0, y1 = framed.extent
    index = tile_index(edges, axis, (x0, y0, x1, y1), range_max)
    if len(edges) == 0 or (method == "auto" and index.mean_per_tile > MAX_EDGES_PER_TILE):
        index = EdgeIndex.empty()
    return march, index


def set_sim_threads(threads: int | None) -> int:
    """Let the simulator's compiled kernels use ``threads`` threads in this process from now on
    (None: every core numba sees). Returns the previous number, to restore it.

    With one thread, simulators built afterwards step on the calling thread. Jobs that run side
    by side should each take one: numba's OpenMP workers spin while they wait for work, and two
    2-thread training runs on 2 cores were 5.5x slower than two 1-thread ones
    (docs/benchmarks.md). Simulators built before the call keep their drivers.
    """
    limit = numba.config.NUMBA_NUM_THREADS
    n = limit if threads is None else int(threads)
    if n < 1:
        raise DecoNavError(f"sim_threads {threads}: must be at least 1")
    previous = numba.get_num_threads()
    numba.set_num_threads(min(n, limit))
    return previous


def _chunks(n: int) -> int:
    """How many ranges a batch of ``n`` is split into on the thread pool: a few per thread, so
    that one slow range (long scans) does not leave the other threads idle."""
    return max(1, min(n, 4 * numba.get_num_threads()))


def _seed_states(seeds: Sequence[int] | np.ndarray) -> np.ndarray:
    """One well-mixed 64-bit state per seed (neighbouring seeds give unrelated streams)."""
    return np.array(
        [np.random.SeedSequence(int(s)).generate_state(1, np.uint64)[0] for s in seeds],
        dtype=np.uint64,
    )


class BatchSim:
    """``num_envs`` copies of ``world``, each with its own random stream.

    Args:
        world: the scenario's map, robot, lidar, episode rules and moving obstacles.
        num_envs: number of environments stepped together.
        seed: environment ``i`` is seeded with ``seed + i``; None draws fresh entropy.
        lidar_method: ``"edges"`` intersects beams exactly with the map's boundary edges,
            ``"march"`` sphere-traces the grid (within 1/8 cell, rarely a cell corner further);
            ``"auto"`` takes edges unless the map has so many that the march is cheaper.
    """

    def __init__(
        self,
        world: WorldSpec,
        num_envs: int,
        seed: int | None = None,
        lidar_method: str = "auto",
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.world = world
        self.num_envs = n = int(num_envs)
        grid = world.grid
        robot, lidar, ep = world.robot, world.lidar, world.episode
        framed = grid.framed()
        self.clear_field = framed.clearance
        self.origin = framed.origin
        self.res = float(grid.resolution)
        self.march_field, self.edge_index = _lidar_maps(framed, lidar.range_max, lidar_method)
        self._edge_args = self.edge_index.kernel_args
        self.beam_cos = np.cos(lidar.offsets)
        self.beam_sin = np.sin(lidar.offsets)

        self._prepare_candidates()
        self._prepare_discs()

        b = lidar.beams
        self.pose = np.zeros((n, 3))
        self.vel = np.zeros((n, 2))
        self.goal = np.zeros((n, 2))
        self.steps = np.zeros(n, dtype=np.int64)
        self.rng = np.zeros(n, dtype=np.uint64)
        self.path_len = np.zeros(n)
        self.min_clear = np.zeros(n)
        self.ranges = np.zeros((n, b), dtype=np.float32)
        self.clearance = np.zeros(n)
        self.goal_dist = np.zeros(n)
        self.heading_err = np.zeros(n)
        self.collided = np.zeros(n, dtype=bool)
        self.reached = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        self._every = np.arange(n)
        # Below this many envs, launching threads costs more than it saves (4x at N = 1); with
        # one thread (set_sim_threads) the pool has nothing to add.
        self._serial = n < 16 or numba.get_num_threads() == 1
        # Lidar scratch (directions, march state): each chunk of environments uses the row of
        # its first one (see kernels._sense), so the rows in use stay in cache.
        self._work = np.zeros((n, 6, b))
        self._act = np.zeros((n, b), dtype=np.int64)

        dt = ep.dt
        self.dv_max = robot.accel_max * dt if math.isfinite(robot.accel_max) else 1e9
        self.dw_max = robot.alpha_max * dt if math.isfinite(robot.alpha_max) else 1e9
        self.seed(seed)

    # -- setup ---------------------------------------------------------------------------------

    def _prepare_candidates(self) -> None:
        """Cells where starts, goals and discs may be placed: the reachable free space."""
        grid, world = self.world.grid, self.world
        ep = world.episode
        clear = grid.clearance
        drivable = clear >= world.robot.collision_radius
        labels, count = ndimage.label(drivable)
        if count == 0:
            raise DecoNavError("the map has no free space wide enough for the robot")
        sizes = ndimage.sum_labels(drivable, labels, index=np.arange(1, count + 1))
        reachable = labels == (1 + int(np.argmax(sizes)))
        X, Y = grid.cell_centers()
        self.reachable = reachable

        def cells(regions, what: str) -> np.ndarray:
            ok = reachable & (clear >= ep.spawn_clearance)
            if regions:
                inside = np.zeros_like(ok)
                for x0, y0, x1, y1 in regions:
                    inside |= (x0 <= X) & (x1 >= X) & (y0 <= Y) & (y1 >= Y)
                ok &= inside
            if not ok.any():
                raise DecoNavError(
                    f"no {what} position is free, reachable and {ep.spawn_clearance} m from "
                    "obstacles; enlarge the region or lower spawn_clearance"
                )
            return np.ascontiguousarray(np.c_[X[ok], Y[ok]])

        self.start_cands = cells(ep.start_regions, "start")
        self.goal_cands = cells(ep.goal_regions, "goal")
        r_max = max((d.radius for d in world.discs), default=0.0)
        disc_ok = reachable & (clear >= r_max + 0.5 * grid.resolution)
        if not disc_ok.any():
            disc_ok = reachable
        self.disc_cands = np.ascontiguousarray(np.c_[X[disc_ok], Y[disc_ok]])

    def _prepare_discs(self) -> None:
        specs = [d for d in self.world.discs for _ in range(d.count)]
        m = len(specs)
        n = self.num_envs
        self.disc_kind = np.array([MOTIONS.index(d.motion) for d in specs], dtype=np.int64)
        self.disc_radius = np.array([d.radius for d in specs], dtype=np.float64)
        self.disc_speed_lo = np.array([d.speed[0] for d in specs], dtype=np.float64)
        self.disc_speed_hi = np.array([d.speed[1] for d in specs], dtype=np.float64)
        self.disc_turn_std = np.array([d.turn_std for d in specs], dtype=np.float64)
        self.disc_appear_lo = np.array([d.appear[0] if d.appear else -1 for d in specs], np.int64)
        self.disc_appear_hi = np.array([d.appear[1] if d.appear else -1 for d in specs], np.int64)
        w = max((len(d.waypoints) for d in specs), default=1) or 1
        self.disc_wp = np.zeros((m, w, 2))
        self.disc_wp_count = np.ones(m, dtype=np.int64)
        for j, d in enumerate(specs):
            if d.waypoints:
                self.disc_wp[j, : len(d.waypoints)] = d.waypoints
                self.disc_wp_count[j] = len(d.waypoints)
        self.disc_pos = np.zeros((n, m, 2))
        self.disc_vel = np.zeros((n, m, 2))
        self.disc_speed = np.zeros((n, m))
        self.disc_wp_idx = np.zeros((n, m), dtype=np.int64)
        self.disc_active = np.zeros((n, m), dtype=bool)
        self.disc_appear = np.full((n, m), -1, dtype=np.int64)

    # -- API -----------------------------------------------------------------------------------

    def seed(self, seed: int | Sequence[int] | None) -> None:
        """Seed every environment: an int gives ``seed + i``; a sequence gives one per env."""
        if seed is None:
            seeds = np.random.SeedSequence().generate_state(self.num_envs, np.uint64)
            self.rng[:] = seeds
            return
        if np.isscalar(seed):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        self.rng[:] = _seed_states(seeds)

    def seed_env(self, i: int, seed: int) -> None:
        """Seed environment ``i`` alone."""
        self.rng[i] = _seed_states([seed])[0]

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start new episodes where ``mask`` is True (everywhere if None)."""
        w, lid, ep = self.world, self.world.lidar, self.world.episode
        ox, oy = self.origin
        rows = self._every if mask is None else np.flatnonzero(mask)
        if len(rows) == 0:
            return
        # A few resets (the usual autoreset) are cheaper on this thread than on the pool.
        serial = len(rows) < 16 or self._serial
        reset = kernels.reset_kernel_serial if serial else kernels.reset_kernel
        reset(1 if serial else _chunks(len(rows)), rows,
            self.pose, self.vel, self.goal, self.steps, self.rng, self.path_len, self.min_clear,
            self.clear_field, self.march_field, *self._edge_args, ox, oy, self.res, 1.0 / self.res,
            self.start_cands, self.goal_cands, self.disc_cands,
            ep.min_goal_distance, ep.spawn_clearance, ep.goal_tolerance, w.robot.collision_radius,
            self.disc_pos, self.disc_vel, self.disc_wp_idx, self.disc_active, self.disc_appear,
            self.disc_speed, self.disc_kind, self.disc_radius, self.disc_wp, self.disc_wp_count,
            self.disc_speed_lo, self.disc_speed_hi, self.disc_appear_lo, self.disc_appear_hi,
            self.beam_cos, self.beam_sin, lid.range_min, lid.range_max, lid.noise_std, lid.dropout, self._work, self._act,
            self.ranges, self.clearance, self.goal_dist, self.heading_err,
            self.collided, self.reached, self.truncated,
        )  # fmt: skip

    def step(self, cmd: np.ndarray) -> None:
        """Apply ``cmd[i] = (v, w)`` (m/s, rad/s; clipped to the robot's limits) for one period.

        Afterwards ``collided``, ``reached`` and ``truncated`` tell how each episode stands; the
        caller decides when to :meth:`reset`. Stepping a finished episode keeps simulating it.
        """
        r, lid, ep = self.world.robot, self.world.lidar, self.world.episode
        ox, oy = self.origin
        step = kernels.step_kernel_serial if self._serial else kernels.step_kernel
        step(
            1 if self._serial else _chunks(len(self.pose)), np.ascontiguousarray(cmd, dtype=np.float64),
            self.pose, self.vel, self.goal, self.steps, self.rng, self.path_len, self.min_clear,
            self.clear_field, self.march_field, *self._edge_args, ox, oy, self.res, 1.0 / self.res,
            r.v_max, r.w_max, self.dv_max, self.dw_max, ep.dt, r.collision_radius, ep.goal_tolerance,
            ep.max_steps,
            self.disc_pos, self.disc_vel, self.disc_wp_idx, self.disc_active, self.disc_appear,
            self.disc_speed, self.disc_kind, self.disc_radius, self.disc_wp, self.disc_wp_count,
            self.disc_turn_std,
            self.beam_cos, self.beam_sin, lid.range_min, lid.range_max, lid.noise_std, lid.dropout, self._work, self._act,
            self.ranges, self.clearance, self.goal_dist, self.heading_err,
            self.collided, self.reached, self.truncated,
        )  # fmt: skip

    @property
    def lidar_method(self) -> str:
        """``"edges"`` (exact tests against the map's boundary edges) or ``"march"`` (grid)."""
        return "edges" if len(self.edge_index.edges) else "march"

    def scan(
        self,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        discs: np.ndarray | None = None,
        beam_offsets: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noise-free ranges from arbitrary poses (no range_min clip, misses give range_max).

        Args:
            x, y, theta: pose arrays of equal length.
            discs: optional ``(M, 3)`` array of ``(x, y, radius)`` fixed discs to include.
            beam_offsets: beam angles relative to theta; defaults to the scenario's lidar.
        """
        offsets = self.world.lidar.offsets if beam_offsets is None else beam_offsets
        return _scan(
            self.origin, self.res, self.march_field, self.edge_index, self.world.lidar.range_max,
            offsets, x, y, theta, discs,
        )  # fmt: skip


def scan(
    world: WorldSpec,
    x: np.ndarray | Sequence[float],
    y: np.ndarray | Sequence[float],
    theta: np.ndarray | Sequence[float],
    discs: np.ndarray | None = None,
    beam_offsets: np.ndarray | None = None,
    lidar_method: str = "auto",
) -> np.ndarray:
    """Noise-free lidar ranges of ``world`` from arbitrary poses; see :meth:`BatchSim.scan`
    (and :class:`BatchSim` for ``lidar_method``)."""
    grid = world.grid.framed()
    march, e = _lidar_maps(grid, world.lidar.range_max, lidar_method)
    offsets = world.lidar.offsets if beam_offsets is None else beam_offsets
    return _scan(
        grid.origin, float(grid.resolution), march, e, world.lidar.range_max, offsets,
        x, y, theta, discs,
    )  # fmt: skip


def _scan(origin, res, march, e: EdgeIndex, range_max, offsets, x, y, theta, discs) -> np.ndarray:
    """:func:`scan` with the lidar maps already built (a :class:`BatchSim` holds its own)."""
    xs = np.ascontiguousarray(np.atleast_1d(x), dtype=np.float64)
    ys = np.ascontiguousarray(np.atleast_1d(y), dtype=np.float64)
    ths = np.ascontiguousarray(np.atleast_1d(theta), dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    d = np.zeros((0, 3)) if discs is None else np.asarray(discs, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((xs.shape[0], offsets.shape[0]))
    work = np.zeros((xs.shape[0], 6, offsets.shape[0]))
    act = np.zeros((xs.shape[0], offsets.shape[0]), dtype=np.int64)
    kernels.scan_kernel(
        xs, ys, ths, march, *e.kernel_args,
        origin[0], origin[1], res, 1.0 / res,
        np.ascontiguousarray(d[:, :2]), np.ascontiguousarray(d[:, 2]),
        np.cos(offsets), np.sin(offsets), range_max, work, act, out,
    )  # fmt: skip
    return out
