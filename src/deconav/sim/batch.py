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

from deconav.errors import DecoNavError
from deconav.sim import kernels
from deconav.sim.edges import EdgeIndex
from deconav.sim.slots import (
    DISC_SPECS,
    LIDAR_METHODS,
    LayoutArrays,
    SlotStacks,
    lidar_maps,
    prepare_layout,
)
from deconav.sim.world import WorldSpec

__all__ = ["LIDAR_METHODS", "BatchSim", "scan", "set_sim_threads"]


def set_sim_threads(threads: int | None) -> int:
    """Let the simulator's compiled kernels use ``threads`` threads in this process from now on
    (None: every core numba sees). Returns the previous number, to restore it.

    With one thread, simulators built afterwards step on the calling thread. Jobs that run side
    by side should each take one: numba's OpenMP workers spin while they wait for work, and two
    2-thread training runs on 2 cores were 5.5x slower than two 1-thread ones
    (docs/benchmarks-archive.md). Simulators built before the call keep their drivers.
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


# Kernel parameters that are attributes of a BatchSim under the same name.
_KERNEL_ATTRIBUTES = (
    "pose", "vel", "goal", "steps", "rng", "path_len", "min_clear", "res", "dv_max", "dw_max",
    "env_slot", "disc_pos", "disc_vel", "disc_wp_idx", "disc_active", "disc_appear", "disc_speed",
    "disc_kind", "disc_radius", "disc_wp", "disc_wp_count", "disc_turn_std", "disc_speed_lo",
    "disc_speed_hi", "disc_appear_lo", "disc_appear_hi",
    "beam_cos", "beam_sin", "ranges", "clearance", "goal_dist", "heading_err",
    "collided", "reached", "truncated",
)  # fmt: skip


#: Spec values of an unused disc row (others 0): absent, never appearing.
_UNUSED_DISC = {"disc_kind": kernels.ABSENT, "disc_wp_count": 1, "disc_appear_lo": -1,
                "disc_appear_hi": -1}  # fmt: skip

#: What every layout of one batch must share (the kernels take them as scalars).
_SHARED_RULES = {
    "robot": ("collision_radius", "v_max", "w_max", "accel_max", "alpha_max"),
    "lidar": ("beams", "range_min", "range_max", "noise_std", "dropout"),
    "episode": ("dt", "max_steps", "goal_tolerance", "min_goal_distance", "spawn_clearance"),
}


def _rules(spec, what: str) -> tuple:
    return tuple(getattr(spec, f) for f in _SHARED_RULES[what])


class BatchSim:
    """``num_envs`` copies of ``world``, each with its own random stream; or, with ``layouts``,
    environment ``i`` on a world of its own (:meth:`set_layout` replaces it between episodes).

    Args:
        world: the scenario's map, robot, lidar, episode rules and moving obstacles.
        num_envs: number of environments stepped together.
        seed: environment ``i`` is seeded with ``seed + i``; None draws fresh entropy.
        lidar_method: ``"edges"`` intersects beams exactly with the map's boundary edges,
            ``"march"`` sphere-traces the grid (within 1/8 cell, rarely a cell corner further);
            ``"auto"`` takes edges unless the map has so many that the march is cheaper.
        layouts: one world (or its :func:`~deconav.sim.slots.prepare_layout`) per environment,
            ``num_envs`` of them, all with ``world``'s robot, lidar, episode rules and map
            resolution; ``world`` then gives only those. None: every environment on ``world``.
        max_discs: moving discs the batch holds per environment (None: the most of any initial
            layout); a layout with fewer leaves the rest unused (``kernels.ABSENT``).
    """

    def __init__(
        self,
        world: WorldSpec,
        num_envs: int,
        seed: int | None = None,
        lidar_method: str = "auto",
        layouts: Sequence[WorldSpec | LayoutArrays] | None = None,
        max_discs: int | None = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.world = world
        self.num_envs = n = int(num_envs)
        self.lidar_method_requested = lidar_method
        robot, lidar, ep = world.robot, world.lidar, world.episode
        self.res = float(world.grid.resolution)
        if layouts is None:
            prepared = [prepare_layout(world, lidar_method)]
            self.env_slot = np.zeros(n, dtype=np.int64)
        else:
            if len(layouts) != n:
                raise ValueError(f"expected {n} layouts (one per environment), got {len(layouts)}")
            done: dict[int, LayoutArrays] = {}  # a world given for several envs: prepared once
            for w in layouts:
                if id(w) not in done:
                    done[id(w)] = self._prepared(w)
            prepared = [done[id(w)] for w in layouts]
            self.env_slot = np.arange(n, dtype=np.int64)
        self.slots = SlotStacks(prepared[0], len(prepared), fit=prepared)  # slot s: prepared[s]
        self.beam_cos = np.cos(lidar.offsets)
        self.beam_sin = np.sin(lidar.offsets)
        m = max(lay.num_discs for lay in prepared) if max_discs is None else int(max_discs)
        self._allocate_discs(m, max(lay.discs["disc_wp"].shape[1] for lay in prepared))
        for i in range(n):
            self._write_discs(i, prepared[self.env_slot[i]])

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

    def _prepared(self, layout: WorldSpec | LayoutArrays) -> LayoutArrays:
        """``layout`` prepared for a slot, after checking it fits the batch's shared rules."""
        lay = layout if isinstance(layout, LayoutArrays) else None
        w = lay.world if lay is not None else layout
        base = self.world
        for what in ("robot", "lidar", "episode"):
            if _rules(getattr(w, what), what) != _rules(getattr(base, what), what):
                raise ValueError(f"a layout's {what} differs from the batch's: one per batch")
        if float(w.grid.resolution) != self.res:
            raise ValueError(
                f"a layout's map resolution {w.grid.resolution} differs from the batch's {self.res}"
            )
        return lay if lay is not None else prepare_layout(w, self.lidar_method_requested)

    def _allocate_discs(self, m: int, w: int) -> None:
        """Per-environment disc specs (unused rows ``ABSENT``) and state for ``m`` discs."""
        n = self.num_envs
        self.disc_kind = np.full((n, m), kernels.ABSENT, dtype=np.int64)
        self.disc_radius = np.zeros((n, m))
        self.disc_speed_lo = np.zeros((n, m))
        self.disc_speed_hi = np.zeros((n, m))
        self.disc_turn_std = np.zeros((n, m))
        self.disc_appear_lo = np.full((n, m), -1, dtype=np.int64)
        self.disc_appear_hi = np.full((n, m), -1, dtype=np.int64)
        self.disc_wp = np.zeros((n, m, max(w, 1), 2))
        self.disc_wp_count = np.ones((n, m), dtype=np.int64)
        self.disc_pos = np.zeros((n, m, 2))
        self.disc_vel = np.zeros((n, m, 2))
        self.disc_speed = np.zeros((n, m))
        self.disc_wp_idx = np.zeros((n, m), dtype=np.int64)
        self.disc_active = np.zeros((n, m), dtype=bool)
        self.disc_appear = np.full((n, m), -1, dtype=np.int64)

    def _write_discs(self, i: int, layout: LayoutArrays) -> None:
        """Environment ``i``'s disc specs from ``layout`` (the rest of its rows unused)."""
        k, m = layout.num_discs, self.disc_kind.shape[1]
        if k > m:
            raise ValueError(f"a layout has {k} moving discs; this batch holds {m} (max_discs)")
        wp = layout.discs["disc_wp"]
        if wp.shape[1] > self.disc_wp.shape[2]:  # longer routes: more waypoint room for all
            grown = np.zeros((*self.disc_wp.shape[:2], wp.shape[1], 2))
            grown[:, :, : self.disc_wp.shape[2]] = self.disc_wp
            self.disc_wp = grown
        for name in DISC_SPECS:
            row, value = getattr(self, name)[i], layout.discs[name]
            row[k:] = _UNUSED_DISC.get(name, 0)
            if name == "disc_wp":
                row[:k] = 0.0
                row[:k, : value.shape[1]] = value
            else:
                row[:k] = value

    def set_layout(self, i: int, layout: WorldSpec | LayoutArrays) -> None:
        """Put environment ``i`` on ``layout`` from its next :meth:`reset` on (call that next:
        stepping before it continues the episode on the new map). Only for a batch built with
        ``layouts``; the other environments are untouched."""
        if self.slots.num_slots != self.num_envs:
            raise DecoNavError("this simulator shares one map: build it with layouts= to set one")
        lay = self._prepared(layout)
        self._write_discs(i, lay)
        if self.slots.write(int(self.env_slot[i]), lay):
            self.__dict__.pop("_kernel_arg_tuples", None)

    def layout(self, i: int = 0) -> LayoutArrays:
        """The static arrays environment ``i`` steps on (its world: ``.world``)."""
        return self.slots.layouts[int(self.env_slot[i])]

    def _single(self) -> LayoutArrays:
        if self.slots.num_slots != 1:
            raise DecoNavError(
                "this simulator holds one map per environment: use sim.layout(i) for one"
            )
        return self.slots.layouts[0]

    @property
    def clear_field(self) -> np.ndarray:
        """Clearance field of the framed map (a single-map batch)."""
        return self._single().clear

    @property
    def march_field(self) -> np.ndarray:
        return self._single().march

    @property
    def edge_index(self) -> EdgeIndex:
        return self._single().edges

    @property
    def origin(self) -> np.ndarray:
        """``(x, y)`` of the framed map's corner (a single-map batch)."""
        return self._single().origin

    @property
    def reachable(self) -> np.ndarray:
        return self._single().reachable

    def _cands(self, kind: int) -> np.ndarray:
        lay = self._single()
        lo, hi = lay.cand_range[kind]
        return lay.cands[lo:hi]

    @property
    def start_cands(self) -> np.ndarray:
        """Cell centres where episodes may start (a single-map batch)."""
        return self._cands(0)

    @property
    def goal_cands(self) -> np.ndarray:
        return self._cands(1)

    @property
    def disc_cands(self) -> np.ndarray:
        return self._cands(2)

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
        rows = self._every if mask is None else np.flatnonzero(mask)
        if len(rows) == 0:
            return
        # A few resets (the usual autoreset) are cheaper on this thread than on the pool.
        serial = len(rows) < 16 or self._serial
        reset = kernels.reset_kernel_serial if serial else kernels.reset_kernel
        reset(1 if serial else _chunks(len(rows)), rows, *self._kernel_args()[1])

    def step(self, cmd: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Apply ``cmd[i] = (v, w)`` (m/s, rad/s; clipped to the robot's limits) for one period.

        Afterwards ``collided``, ``reached`` and ``truncated`` tell how each episode stands; the
        caller decides when to :meth:`reset`. Stepping a finished episode keeps simulating it.
        ``rows``: step only these environments (indices); the others stand still, time and
        all (an evaluation's finished episodes). Each environment's step reads only its own
        state, so the stepped ones advance bitwise as in a full step.
        """
        cmd = np.ascontiguousarray(cmd, dtype=np.float64)
        if rows is None:
            step = kernels.step_kernel_serial if self._serial else kernels.step_kernel
            chunks = 1 if self._serial else _chunks(len(self.pose))
            step(chunks, cmd, *self._kernel_args()[0])
            return
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        chunks = 1 if self._serial or len(rows) < 16 else _chunks(len(rows))
        kernels.step_rows_kernel(chunks, rows, cmd, *self._kernel_args()[0])

    # -- kernel arguments ----------------------------------------------------------------------

    def __setattr__(self, name: str, value) -> None:
        # Rebinding an attribute (not writing into an array) must reach the next kernel call.
        self.__dict__.pop("_kernel_arg_tuples", None)
        object.__setattr__(self, name, value)

    def _kernel_args(self) -> tuple[tuple, tuple]:
        """The step kernel's arguments after ``cmd`` and the reset kernel's after ``rows``
        (:data:`kernels.STEP_ARGS`, :data:`kernels.RESET_ARGS`), built by name once and kept
        until an attribute is rebound. The world's settings are read then: change them before
        building the simulator, not after."""
        args = self.__dict__.get("_kernel_arg_tuples")
        if args is None:
            values = self._kernel_values()
            step = kernels.kernel_args(kernels.STEP_ARGS[1:], values)  # cmd comes per call
            args = step, kernels.kernel_args(kernels.RESET_ARGS, values)
            self.__dict__["_kernel_arg_tuples"] = args
        return args

    def _kernel_values(self) -> dict[str, object]:
        """Every value the step and reset kernels read, under its parameter name."""
        r, lid, ep = self.world.robot, self.world.lidar, self.world.episode
        values = {name: getattr(self, name) for name in _KERNEL_ATTRIBUTES}
        sl = self.slots
        values.update(
            clear=sl.clear, march=sl.march, tile_edges=sl.tile_edges, tile_split=sl.tile_split,
            tile_start=sl.tile_start, tile_geom=sl.tile_geom, origin=sl.origin, cands=sl.cands,
            cand_range=sl.cand_range, inv_res=1.0 / self.res,
            v_max=r.v_max, w_max=r.w_max, collision_radius=r.collision_radius, dt=ep.dt,
            goal_tol=ep.goal_tolerance, max_steps=ep.max_steps,
            min_goal_dist=ep.min_goal_distance, spawn_clearance=ep.spawn_clearance,
            range_min=lid.range_min, range_max=lid.range_max, noise_std=lid.noise_std,
            dropout=lid.dropout, work=self._work, act=self._act,
        )  # fmt: skip
        return values

    def static_clearance(self, x: np.ndarray, y: np.ndarray, env: int = 0) -> np.ndarray:
        """Distance (m) from world points ``(x, y)`` (arrays of one shape) to the nearest
        obstacle of environment ``env``'s static map, read from the field the collision check
        reads (so a point clear here is clear to the simulator)."""
        xs = np.ascontiguousarray(x, dtype=np.float64)
        ys = np.ascontiguousarray(y, dtype=np.float64)
        lay = self.layout(env)
        ox, oy = lay.origin
        d = kernels.clearance_many(lay.clear, ox, oy, 1.0 / self.res, xs.ravel(), ys.ravel())
        return d.reshape(xs.shape)

    @property
    def lidar_method(self) -> str:
        """``"edges"`` (exact tests against the map's boundary edges) or ``"march"`` (grid), of
        environment 0's map."""
        return "edges" if len(self.layout(0).edges.edges) else "march"

    def scan(
        self,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        discs: np.ndarray | None = None,
        beam_offsets: np.ndarray | None = None,
        env: int = 0,
    ) -> np.ndarray:
        """Noise-free ranges from arbitrary poses (no range_min clip, misses give range_max).

        Args:
            x, y, theta: pose arrays of equal length.
            discs: optional ``(M, 3)`` array of ``(x, y, radius)`` fixed discs to include.
            beam_offsets: beam angles relative to theta; defaults to the scenario's lidar.
            env: whose static map (a batch with a layout per environment).
        """
        offsets = self.world.lidar.offsets if beam_offsets is None else beam_offsets
        lay = self.layout(env)
        return _scan(
            lay.origin, self.res, lay.march, lay.edges, self.world.lidar.range_max,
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
    march, e = lidar_maps(grid, world.lidar.range_max, lidar_method)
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
