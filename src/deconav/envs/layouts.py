"""Which floor each environment of a site scenario drives: a floor per environment, replaced
from a stream prepared ahead in worker processes (issue 23 item 4, docs/sites.md).

Training draws floor number ``c`` (0, 1, 2, ... in the order environments ask for one) from
layout seed ``(base + c) mod HELD_OUT_SEED``, ``base`` a hash of the run's seed, so a training
run never draws a held-out floor and the sequence is a function of the seed alone: ``--resume``
rebuilds the same floors from the counter. An environment keeps its floor for
``layout_episodes`` episodes (new starts, goals and movers each time), then takes the next one.
Evaluation gives every environment the floor of its own episode seed instead, the next
chunk's floors prepared in the background while a chunk runs (:class:`FloorStream` over the
episode seeds, :func:`floors_at_hand`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import multiprocessing
import os
import pickle
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zstandard

from deconav.envs.scenario import Scenario
from deconav.envs.sites import HELD_OUT_SEED, episode_scenario
from deconav.errors import DecoNavError
from deconav.sim.geodesic import GeodesicField
from deconav.sim.grid import OccupancyGrid
from deconav.sim.slots import LayoutArrays, prepare_layout
from deconav.sim.world import WorldSpec


def optimal_length(field: GeodesicField, start, goal, tolerance: float) -> float:
    """L* of one episode: the geodesic distance on ``field`` (the true map at its own
    resolution, obstacles inflated by the collision radius) from ``start`` to ``goal``, less
    the goal's ``tolerance`` (:func:`~deconav.envs.episodes.optimal_lengths`)."""
    d = field.compute(float(goal[0]), float(goal[1]))
    along = field.lookup(d, np.array([float(start[0])]), np.array([float(start[1])]))[0]
    return max(float(along) - tolerance, 1e-6)


@dataclass
class SiteFloor:
    """One floor, ready for a slot of the batch."""

    seed: int
    arrays: LayoutArrays
    """What the simulator steps on (``arrays.world``: map with clutter, discs)."""
    plan: OccupancyGrid
    """The known plan: what ``path_hint`` plans on."""
    fields: dict[tuple, GeodesicField] = dataclasses.field(default_factory=dict, repr=False)
    """Distance fields on this floor by ``(grid, clearance, resolution)``, built on first
    use (:meth:`field`); an evaluation's worker builds them ahead (:func:`keep_first_episode`)."""
    plan_clear: np.ndarray | None = dataclasses.field(default=None, repr=False)
    """The framed plan's clearance (the lookahead's static map), once asked for."""
    optimal: dict[tuple, float] = dataclasses.field(default_factory=dict, repr=False)
    """L* by ``(start x, start y, goal x, goal y)``, computed ahead (:meth:`optimal_length`)."""

    def field(self, grid: str, clearance: float, resolution: float | None) -> GeodesicField:
        """The distance field on the true map (``grid="map"``) or the plan (``"plan"``)."""
        key = (grid, float(clearance), float(resolution or 0.0))
        made = self.fields.get(key)
        if made is None:
            on = {"map": self.arrays.world.grid, "plan": self.plan}[grid]
            made = self.fields[key] = GeodesicField(on, clearance, resolution or None)
        return made

    def optimal_length(self, start, goal, clearance: float, tolerance: float, keep=False):
        """L* from ``start`` to within ``tolerance`` of ``goal`` on the true map, at its own
        resolution (:func:`~deconav.envs.episodes.optimal_lengths`); ``keep``: remember it."""
        key = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]))
        if key in self.optimal:
            return self.optimal[key]
        field = GeodesicField(self.arrays.world.grid, clearance)
        value = optimal_length(field, key[:2], key[2:], tolerance)
        if keep:
            self.optimal[key] = value
        return value

    def plan_clearance(self) -> np.ndarray:
        """The clearance of the plan framed as the simulator's map is (float32)."""
        if self.plan_clear is None:
            self.plan_clear = self.plan.framed().clearance
        return self.plan_clear


@dataclass(frozen=True)
class FirstEpisode:
    """What an evaluation's floor worker computes ahead for the episode of the floor's own seed
    (the one an evaluation drives on it), so that the stepping process finds it done: the
    fields and distance-to-goal maps that :class:`~deconav.envs.NavCore` asks for at reset
    (on ``grids``, at ``resolution``), the map of L* (the true map at its own resolution) and
    the plan's clearance. A different request simply computes again: the values are the same.

    Args:
        resolution: the reward's ``geodesic_resolution`` (0: the map's).
        grids: ``"map"`` (a geodesic reward), ``"plan"`` (the path hint).
        plan_clear: the action lookahead reads the plan's clearance.
    """

    resolution: float
    grids: tuple[str, ...]
    plan_clear: bool


def keep_first_episode(
    floor: SiteFloor, scenario: Scenario, beams: int | None, first: FirstEpisode
) -> SiteFloor:
    """``floor`` (prepared with the env's ``beams``) with :class:`FirstEpisode`'s fields and
    maps computed (kept in it)."""
    from deconav.sim import BatchSim

    world = with_beams(scenario.world, beams)
    sim = BatchSim(world, 1, [floor.seed], layouts=[floor.arrays], max_discs=max_discs(scenario))
    sim.reset()  # the episode of seed ``floor.seed``: where it starts, where its goal is
    gx, gy = sim.goal[0]
    radius = world.robot.collision_radius
    for grid in first.grids:
        floor.field(grid, radius, first.resolution).keep(gx, gy)
    floor.optimal_length(sim.pose[0], sim.goal[0], radius, world.episode.goal_tolerance, True)
    if first.plan_clear:
        floor.plan_clearance()
    return floor


def with_beams(world: WorldSpec, beams: int | None) -> WorldSpec:
    """``world`` with ``beams`` lidar beams (None: as it is)."""
    if beams is None:
        return world
    return dataclasses.replace(world, lidar=dataclasses.replace(world.lidar, beams=int(beams)))


def site_floor(scenario: Scenario, seed: int, beams: int | None = None) -> SiteFloor:
    """Floor ``seed`` of a site scenario, prepared for a batch (``beams``: the env option)."""
    ep = episode_scenario(scenario, int(seed))
    arrays = prepare_layout(with_beams(ep.world, beams))
    return SiteFloor(int(seed), arrays, ep.known_plan)


FLOOR_CACHE = "DECONAV_FLOOR_CACHE"
"""Environment variable: where an evaluation keeps its prepared floors (a directory; ``off``
turns the cache off; unset: ``$XDG_CACHE_HOME/deconav/floors``, else ``~/.cache/...``)."""
FLOOR_CACHE_LIMIT = "DECONAV_FLOOR_CACHE_MB"
"""Environment variable: the cache's size limit in MB (default 2000; the oldest files go)."""


class FloorCache:
    """Prepared floors on disk, one compressed pickle per floor, keyed by everything a floor
    is a function of: the scenario's recipe and world rules, the beams, the seed, and the
    source of the generator and the versions of the libraries it calls (a new deconav or
    NumPy / SciPy / scikit-fmm writes new entries). A floor read back is the floor written,
    bitwise (tested); a damaged entry is generated again."""

    SUFFIX = ".pkl.zst"
    """A floor's file: its key, then this (a pickle, Zstandard level 1: 3 ms a floor)."""

    def __init__(self, root: str | Path | None = None, limit_mb: float | None = None):
        if root is None:
            root = os.environ.get(FLOOR_CACHE)
        if root is None:
            base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
            root = Path(base) / "deconav" / "floors"
        self.root = None if str(root).lower() in ("off", "0", "") else Path(root)
        mb = limit_mb if limit_mb is not None else float(os.environ.get(FLOOR_CACHE_LIMIT, 2000))
        self.limit = int(mb * 1e6)
        self._unchecked = self.limit  # bytes written since the last trim: trim at the first

    def key(
        self, scenario: Scenario, seed: int, beams: int | None, first: FirstEpisode | None = None
    ) -> str:
        w = scenario.world
        parts = (repr(scenario.site), repr(w.robot), repr(w.lidar), repr(w.episode),
                 repr(w.discs), beams, int(seed), repr(first), _generator_version())  # fmt: skip
        return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]

    def get(
        self, scenario: Scenario, seed: int, beams: int | None, first: FirstEpisode | None = None
    ) -> SiteFloor:
        """Floor ``seed`` (with ``first``'s maps), read back or generated (and then written)."""
        if self.root is None:
            return prepared_floor(scenario, seed, beams, first)
        path = self.root / f"{self.key(scenario, seed, beams, first)}{self.SUFFIX}"
        try:
            floor = pickle.loads(zstandard.ZstdDecompressor().decompress(path.read_bytes()))
            os.utime(path)  # recently used: kept longest
            return floor
        except (OSError, zstandard.ZstdError, pickle.UnpicklingError, EOFError, AttributeError):
            pass
        floor = prepared_floor(scenario, seed, beams, first)
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        blob = zstandard.ZstdCompressor(level=1).compress(pickle.dumps(floor, protocol=5))
        self._unchecked += tmp.write_bytes(blob)
        os.replace(tmp, path)  # atomic: a reader sees a whole entry or none
        if self._unchecked >= self.limit // 50:  # a trim stats every entry: 0.1 s at 10,000
            self._trim()
            self._unchecked = 0
        return floor

    def _trim(self) -> None:
        """Remove the least recently used entries beyond the size limit (run after every
        2 % of the limit written by this process, so the cache may pass its limit by that
        much per writing process until then)."""
        for p in self.root.glob("*.pkl.z"):  # the zlib files before 2026-12-18: never read
            with contextlib.suppress(OSError):
                p.unlink()
        entries = []
        for p in self.root.glob(f"*{self.SUFFIX}"):
            with contextlib.suppress(OSError):
                st = p.stat()
                entries.append((st.st_mtime, st.st_size, p))
        total = sum(e[1] for e in entries)
        for _, size, p in sorted(entries):
            if total <= self.limit:
                break
            with contextlib.suppress(OSError):
                p.unlink()
                total -= size


def _generator_version() -> str:
    """A digest of what a floor is computed by: deconav's sim and env sources, and the
    libraries' versions."""
    if not _VERSION:
        import scipy
        import skfmm

        root = Path(__file__).resolve().parent.parent
        h = hashlib.sha256(f"{np.__version__} {scipy.__version__} {skfmm.__version__}".encode())
        for f in sorted([*(root / "sim").glob("*.py"), *(root / "envs").glob("*.py")]):
            h.update(f.read_bytes())
        _VERSION.append(h.hexdigest()[:16])
    return _VERSION[0]


_VERSION: list[str] = []


def max_discs(scenario: Scenario) -> int:
    """The most moving discs a floor of ``scenario`` can have (the batch's disc rows)."""
    crowd = scenario.site.crowd
    base = 0 if scenario.site.floor is not None else scenario.world.num_discs
    if crowd is None:
        return base
    return base + crowd.workers[1] + crowd.carts[1] + crowd.drops[1]


def base_seed(seed: int | None) -> int:
    """Where a training run's floor sequence starts, from its seed (in ``0 .. HELD_OUT_SEED``)."""
    entropy = None if seed is None else [int(seed), 23]  # None: a fresh stream
    state = np.random.SeedSequence(entropy).generate_state(1)
    return int(state[0]) % HELD_OUT_SEED


_WORKER_SCENARIO: dict[str, Any] = {}


def prepared_floor(
    scenario: Scenario, seed: int, beams: int | None, first: FirstEpisode | None = None
) -> SiteFloor:
    """:func:`site_floor`, with ``first``'s maps computed ahead (None: none)."""
    floor = site_floor(scenario, seed, beams)
    return floor if first is None else keep_first_episode(floor, scenario, beams, first)


def _init_worker(
    scenario: Scenario, beams: int | None, cache: FloorCache | None, first: FirstEpisode | None
) -> None:
    from deconav.sim import set_sim_threads

    set_sim_threads(1)  # the workers only generate floors; the cores are for training
    _WORKER_SCENARIO.update(scenario=scenario, beams=beams, cache=cache, first=first)


def _floor_from(
    cache: FloorCache | None, scenario: Scenario, seed: int, beams: int | None,
    first: FirstEpisode | None,
) -> SiteFloor:  # fmt: skip
    """:func:`prepared_floor`, through ``cache`` where there is one."""
    if cache is None:
        return prepared_floor(scenario, seed, beams, first)
    return cache.get(scenario, seed, beams, first)


def _worker_floor(seed: int) -> SiteFloor:
    sc, beams, cache, first = (_WORKER_SCENARIO[k] for k in ("scenario", "beams", "cache", "first"))
    return _floor_from(cache, sc, seed, beams, first)


class TrainingSeeds:
    """The layout seeds of a training run: ``(base + c) mod HELD_OUT_SEED`` for ``c = 0, 1,
    ...`` (an endless sequence, below the held-out range)."""

    def __init__(self, base: int):
        self.base = int(base)

    def __getitem__(self, c: int) -> int:
        return (self.base + int(c)) % HELD_OUT_SEED


class FloorStream:
    """Floors ``seeds[0], seeds[1], ...`` of a site scenario, generated ``ahead`` of use in
    ``workers`` background processes (0: on the calling thread, when asked).

    A floor is a function of its seed alone, so a floor from the stream is bitwise the floor
    :func:`site_floor` gives in this process (tested).

    Args:
        scenario: a site scenario.
        seeds: the layout seeds in the order they are asked for: any sequence (a list, a
            range, an array: an evaluation's episode seeds) or :class:`TrainingSeeds`.
        beams: the env's ``beams`` option.
        workers: background processes (a floor is tens of ms of CPU, docs/sites.md "Cost").
        ahead: floors kept in preparation beyond the one asked for.
        cache: floors read from and written to this disk cache (None: none; evaluation's
            held-out floors are drawn again and again, training's rarely).
        first: an evaluation: each floor with the maps of its first episode (the episode of
            its seed) computed ahead, :class:`FirstEpisode` (None: none).
    """

    def __init__(
        self,
        scenario: Scenario,
        seeds: Sequence[int] | TrainingSeeds,
        beams: int | None,
        workers: int = 1,
        ahead: int = 8,
        cache: FloorCache | None = None,
        first: FirstEpisode | None = None,
    ):
        self.scenario, self.seeds, self.beams, self.cache = scenario, seeds, beams, cache
        self.first = first
        self.ahead = max(1, int(ahead))
        self._pending: dict[int, cf.Future] = {}
        self._pool = None
        if workers > 0:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process running threads
            self._pool = cf.ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_init_worker,
                initargs=(scenario, beams, cache, first),
            )  # fmt: skip

    def seed_of(self, c: int) -> int:
        return int(self.seeds[int(c)])

    def _count(self) -> int | None:
        return len(self.seeds) if hasattr(self.seeds, "__len__") else None

    def get(self, c: int) -> SiteFloor:
        """Floor number ``c``, and the next ``ahead`` put in preparation."""
        if self._pool is None:
            return _floor_from(self.cache, self.scenario, self.seed_of(c), self.beams, self.first)
        end = c + self.ahead + 1
        count = self._count()
        for k in range(c, end if count is None else min(end, count)):
            if k not in self._pending:
                self._pending[k] = self._pool.submit(_worker_floor, self.seed_of(k))
        for k in [k for k in self._pending if k < c]:  # skipped (after a resume): drop them
            self._pending.pop(k).cancel()
        return self._pending.pop(c).result()

    def close(self, wait: bool = False) -> None:
        """Stop the workers (``wait``: until they have exited; the floors pending are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> FloorStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close(wait=True)


_AT_HAND: dict[tuple[int, int | None, int], SiteFloor] = {}


@contextlib.contextmanager
def floors_at_hand(scenario: Scenario, floors: Iterable[SiteFloor], beams: int | None):
    """Within the block, a :class:`SiteLayouts` of ``scenario`` (this object) with ``beams``
    that needs one of these floors takes it instead of generating it again (an evaluation's
    prefetched floors reach the batch so, :func:`deconav.envs.episodes.run_seeded_episodes`)."""
    keys = [(id(scenario), beams, f.seed) for f in floors]
    _AT_HAND.update(zip(keys, floors, strict=True))
    try:
        yield
    finally:
        for k in keys:
            _AT_HAND.pop(k, None)


def floor_of(scenario: Scenario, seed: int, beams: int | None) -> SiteFloor:
    """Floor ``seed``: the one at hand (:func:`floors_at_hand`), else generated now."""
    floor = _AT_HAND.get((id(scenario), beams, int(seed)))
    return floor if floor is not None else site_floor(scenario, seed, beams)


class SiteLayouts:
    """The floor of every environment of a site scenario's batch.

    Args:
        scenario: a site scenario.
        num_envs: environments.
        seed: the run's seed (training: where its floor sequence starts).
        layout_seeds: evaluation: one layout seed per environment, kept (None: training).
        layout_episodes: training: episodes an environment drives on a floor before the next.
        beams: the env's ``beams`` option.
        workers: background processes preparing training floors.
    """

    def __init__(
        self,
        scenario: Scenario,
        num_envs: int,
        seed: int | None,
        layout_seeds: list[int] | None = None,
        layout_episodes: int = 1,
        beams: int | None = None,
        workers: int = 1,
    ):
        self.num_envs = num_envs
        self.scenario, self.beams, self.workers = scenario, beams, workers
        self.fixed = layout_seeds is not None
        self.layout_episodes = int(layout_episodes)
        self.stream = None
        self.counter = 0
        self.episodes = np.zeros(num_envs, dtype=np.int64)  # episodes begun on the current floor
        if self.fixed:
            self.floors = [floor_of(scenario, int(s), beams) for s in layout_seeds]
        else:
            self.restart(seed)

    def restart(self, seed: int | None) -> list[tuple[int, SiteFloor]]:
        """Training: start the floor sequence of run seed ``seed`` again (floors ``0 .. N - 1``
        now); returns every environment with its new floor (none if the floors are already
        this seed's and not driven yet)."""
        base = base_seed(seed)
        built = seed is not None and self.stream is not None and self.stream.seeds.base == base
        if built and self.counter == self.num_envs and not self.episodes.any():
            return []  # nothing changes
        self.close()
        seeds = TrainingSeeds(base)
        self.stream = FloorStream(self.scenario, seeds, self.beams, self.workers)
        self.floors = [self.stream.get(c) for c in range(self.num_envs)]
        self.counter = self.num_envs
        self.episodes[:] = 0
        return list(enumerate(self.floors))

    def assign(self, layout_seeds: list[int]) -> list[tuple[int, SiteFloor]]:
        """Evaluation: environments ``0 .. len(layout_seeds) - 1`` on the floors of these
        seeds (the ones at hand, :func:`floors_at_hand`); returns those that change floor."""
        if not self.fixed:
            raise DecoNavError("assign is for a batch built with layout_seeds (an evaluation)")
        changes = []
        for i, s in enumerate(layout_seeds):
            if self.floors[i].seed != int(s):
                self.floors[i] = floor_of(self.scenario, int(s), self.beams)
                changes.append((i, self.floors[i]))
        return changes

    def due(self, rows: np.ndarray) -> list[tuple[int, SiteFloor]]:
        """Environments of ``rows`` (about to start an episode) that change floor first, each
        with its new floor, in order of ``rows``; counts the episodes."""
        changes = []
        if not self.fixed:
            for i in rows:
                if self.episodes[i] >= self.layout_episodes:
                    self.floors[i] = self.stream.get(self.counter)
                    self.counter += 1
                    self.episodes[i] = 0
                    changes.append((int(i), self.floors[i]))
        self.episodes[rows] += 1
        return changes

    def get_state(self) -> dict[str, np.ndarray]:
        seeds = np.array([f.seed for f in self.floors], dtype=np.int64)
        return {"counter": np.array([self.counter]), "episodes": self.episodes.copy(),
                "seeds": seeds}  # fmt: skip

    def set_state(self, state: dict[str, np.ndarray]) -> list[tuple[int, SiteFloor]]:
        """Continue where :meth:`get_state` was taken; returns the floors to put back."""
        self.counter = int(np.asarray(state["counter"]).reshape(-1)[0])
        self.episodes[:] = state["episodes"]
        changes = []
        for i, s in enumerate(np.asarray(state["seeds"]).tolist()):
            if s != self.floors[i].seed:
                self.floors[i] = site_floor(self.scenario, s, self.beams)
                changes.append((i, self.floors[i]))
        return changes

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
