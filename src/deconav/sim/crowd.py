"""The moving layer of a construction floor, in the simulator's disc model (no kernel changes):

- **workers** walk between 2-3 work spots along the shortest drivable route and pause at each:
  a ``patrol`` disc whose loop repeats a spot's waypoint once per paused step (the patrol
  kernel spends one step on each waypoint it reaches, so k copies are a k-step pause);
- **carts** do the same between two far-apart spots, larger and with short stops;
- **material** appears mid-episode at a drop spot chosen with the clutter (so it keeps the
  floor drivable and its passages wide, :mod:`deconav.sim.clutter`): a ``patrol`` disc of
  speed 0 on a route of one point, with ``appear``.

While a worker pauses, the kernel keeps the velocity it arrived with (``disc_vel`` is only
written while moving); an ``obstacle_tracks`` observation then reports a paused worker as
moving. Zeroing it needs a kernel change (docs/sites.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit
from scipy import ndimage

from deconav.errors import ConfigError
from deconav.sim.geodesic import GeodesicField
from deconav.sim.grid import OccupancyGrid
from deconav.sim.world import DiscSpec

LEG_MARCH = 1.6
"""A leg's march reaches this many times the straight distance (and 1 m more) first."""

ROUTE_MARGIN_CELLS = 3
"""Routes keep this many cells more than a disc's radius from the static map: the legs are
checked with 1.5 cells to spare (:meth:`_Router.clear`)."""


@dataclass
class CrowdParams:
    """The moving layer (YAML: the ``crowd:`` section, on any map). Counts and ranges are
    ``[low, high]``, drawn per floor; lengths in metres, speeds in m/s.

    Args:
        workers: how many workers.
        worker_radius: a worker's disc.
        worker_speed: walking speed (drawn per episode by the simulator).
        work_spots: spots per worker, visited in a loop.
        pause: seconds a worker stays at a spot.
        carts: how many carts.
        cart_radius: a cart's disc.
        cart_speed: a cart's speed.
        drops: pieces of material that appear mid-episode.
        drop_radius: their size.
        drop_appear: control step at which each appears (drawn per episode).
    """

    workers: tuple[int, int] = (0, 0)
    worker_radius: float = 0.2
    worker_speed: tuple[float, float] = (0.1, 0.3)
    work_spots: tuple[int, int] = (2, 3)
    pause: tuple[float, float] = (2.0, 10.0)
    carts: tuple[int, int] = (0, 0)
    cart_radius: float = 0.25
    cart_speed: tuple[float, float] = (0.1, 0.25)
    drops: tuple[int, int] = (0, 0)
    drop_radius: tuple[float, float] = (0.2, 0.3)
    drop_appear: tuple[int, int] = (20, 200)

    def check(self, source: str | None, section: str = "crowd") -> None:
        """Raise :class:`ConfigError` naming ``source`` and the field for impossible values."""
        for fl in fields(self):
            v = getattr(self, fl.name)
            where = f"{section}.{fl.name}"
            pair = isinstance(v, tuple)
            values = v if pair else (v,)
            whole = isinstance(fl.default, tuple) and isinstance(fl.default[0], int)
            if pair and (len(v) != 2 or v[0] > v[1]):
                raise ConfigError(
                    source, where, f"expected [low, high] with low <= high, got {v!r}"
                )
            for x in values:
                ok = (
                    isinstance(x, int)
                    if whole
                    else isinstance(x, (int, float)) and math.isfinite(x)
                )
                if isinstance(x, bool) or not ok:
                    kind = "whole numbers" if whole else "finite numbers"
                    raise ConfigError(source, where, f"expected {kind}, got {v!r}")
                if x < 0 or (x == 0 and fl.name.endswith("radius")):
                    raise ConfigError(source, where, f"must be positive, got {v!r}")
        if self.work_spots[0] < 2:
            raise ConfigError(source, f"{section}.work_spots", "a worker needs 2 or more spots")
        for name in ("workers", "carts", "drops"):
            if getattr(self, name)[1] > 50:
                raise ConfigError(source, f"{section}.{name}", "at most 50")


def drop_radii(rng: np.random.Generator, p: CrowdParams) -> tuple[float, ...]:
    """Sizes of this floor's dropped material (drawn before the clutter, which places it)."""
    n = int(rng.integers(p.drops[0], p.drops[1] + 1))
    return tuple(float(r) for r in rng.uniform(*p.drop_radius, size=n))


def drop_discs(rng: np.random.Generator, p: CrowdParams, spots) -> list[DiscSpec]:
    """One appearing, unmoving disc per drop spot ``(x, y, radius)``."""
    return [
        DiscSpec(motion="patrol", radius=r, speed=(0.0, 0.0), waypoints=[(x, y), (x, y)],
                 appear=(int(p.drop_appear[0]), int(p.drop_appear[1])))
        for x, y, r in spots
    ]  # fmt: skip


def moving_discs(
    rng: np.random.Generator, grid: OccupancyGrid, p: CrowdParams, dt: float
) -> list[DiscSpec]:
    """Workers and carts on the static map ``grid`` (control period ``dt`` for the pauses).
    A worker or cart whose spots cannot be joined is left out."""
    out = []
    groups = (
        ("workers", p.worker_radius, p.worker_speed, p.work_spots, p.pause, False),
        ("carts", p.cart_radius, p.cart_speed, (2, 2), (1.0, 3.0), True),
    )
    for name, radius, speed, n_spots, pause, far in groups:
        count = int(rng.integers(getattr(p, name)[0], getattr(p, name)[1] + 1))
        if count == 0:
            continue
        router = _Router(grid, radius)
        for _ in range(count):
            k = int(rng.integers(n_spots[0], n_spots[1] + 1))
            route = router.loop(rng, k, pause, dt, far)
            if route:
                out.append(DiscSpec(motion="patrol", radius=radius, speed=tuple(speed),
                                    waypoints=route))  # fmt: skip
    return out


class _Router:
    """Shortest routes for a disc of ``radius`` on a static map, as straight legs."""

    def __init__(self, grid: OccupancyGrid, radius: float):
        self.grid, self.radius = grid, radius
        keep = radius + ROUTE_MARGIN_CELLS * grid.resolution
        self.field = GeodesicField(grid, keep)  # on the map's own cells
        clear = grid.clearance
        labels, n = ndimage.label(clear >= keep)
        main = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:])) if n else labels > 0
        # Work happens near walls and material: spots a little off the nearest obstacle.
        spots = main & (clear >= keep + 0.05) & (clear <= keep + 0.6)
        self.spots = np.flatnonzero(spots if spots.any() else main)

    def point(self, cell: int) -> tuple[float, float]:
        g = self.grid
        r, c = divmod(cell, g.shape[1])
        return _rounded(
            g.origin[0] + (c + 0.5) * g.resolution, g.origin[1] + (r + 0.5) * g.resolution
        )

    def loop(self, rng, k: int, pause, dt: float, far: bool) -> list[tuple[float, float]]:
        """A closed route over ``k`` spots with a pause at each; empty if none was found."""
        if len(self.spots) == 0:
            return []
        picks = [self.point(int(c)) for c in rng.choice(self.spots, size=4 * k)]
        spots = [picks[0]]
        for p in picks[1:]:  # spread the spots out: each at least 1.5 m from the others
            if len(spots) < k and all(math.dist(p, q) >= 1.5 for q in spots):
                spots.append(p)
        if far and len(spots) == 2:
            spots[1] = max(picks, key=lambda q: math.dist(q, spots[0]))
        if len(spots) < 2:
            return []
        route: list[tuple[float, float]] = []
        for i, a in enumerate(spots):
            legs = self.leg(a, spots[(i + 1) % len(spots)])
            if legs is None:
                return []
            stay = max(1, int(round(rng.uniform(*pause) / dt)))
            route += [a] * stay + legs
        return route

    def leg(self, a, b) -> list[tuple[float, float]] | None:
        """The corners of the shortest route from ``a`` to ``b`` (without ``a`` and ``b``)."""
        f = self.field
        rows, cols = f.shape
        r = int(np.clip((a[1] - f.origin[1]) / f.res, 0, rows - 1))
        c = int(np.clip((a[0] - f.origin[0]) / f.res, 0, cols - 1))
        # Most routes are shorter than this: march that far only. Where the march reached
        # ``a``, every cell the descent compares has its value of the whole march (the cells
        # nearer the goal than ``a``) or lies farther than every cell round it (inf here,
        # farther than ``a`` there), so the route is the same; else the whole march.
        d = f.compute(*b, within=LEG_MARCH * math.dist(a, b) + 1.0)
        if not np.isfinite(d[r, c]):
            d = f.compute(*b)
        if not np.isfinite(d[r, c]):
            return None
        # float32 bounds: NumPy compares a float32 map with a Python float in float32
        cells = _descent(d, r, c, np.float32(1.5 * f.res))
        if cells is None:
            return None
        path = [a] + [_rounded(f.X[r, c], f.Y[r, c]) for r, c in cells.tolist()]
        path.append(b)
        # Straighten: from each corner, jump ahead along the path as far as it stays in plain
        # sight (doubling, then halving the jump: a few checks per corner).
        out, i = [], 0
        while i < len(path) - 1:
            if not self.clear(path[i], path[i + 1]):
                return None
            good, step = i + 1, 1
            while good + step < len(path) and self.clear(path[i], path[good + step]):
                good, step = good + step, 2 * step
            while step > 1:
                step //= 2
                if good + step < len(path) and self.clear(path[i], path[good + step]):
                    good += step
            out.append(path[good])
            i = good
        return [(float(x), float(y)) for x, y in out[:-1]]

    def clear(self, a, b) -> bool:
        """The disc can travel straight from ``a`` to ``b`` (sampled every half cell, as the
        scenario loader checks patrol routes)."""
        g = self.grid
        n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * g.resolution)))
        # 1.5 cells to spare: a sample on a cell boundary may fall in any neighbour of its
        # cell, whose clearance can be a diagonal (1.41 cells) less.
        need = np.float32(self.radius + 1.5 * g.resolution)  # as NumPy compares float32 maps
        ok = _clear_line(g.clearance, g.origin[0], g.origin[1], g.resolution, a, b, n, need)
        return bool(ok)


def _descent(d: np.ndarray, r: int, c: int, stop: np.float32) -> np.ndarray | None:
    """The cells ``(k, 2)`` of the steepest descent on the distance map ``d`` from cell
    ``(r, c)`` until ``d <= stop`` (each step to the least of the 3 x 3 cells round, the
    first in row-major order, as ``np.argmin``); None where it stops descending."""
    cells, count = _descend(d, r, c, stop)
    return None if count < 0 else cells[:count]


@njit(cache=True)
def _descend(d, r, c, stop):
    rows, cols = d.shape
    out = np.empty((rows * cols, 2), dtype=np.int64)
    n = 0
    for _ in range(rows * cols):
        if d[r, c] <= stop:
            break
        nr, nc = max(r - 1, 0), max(c - 1, 0)
        for i in range(max(r - 1, 0), min(r + 2, rows)):
            for j in range(max(c - 1, 0), min(c + 2, cols)):
                if d[i, j] < d[nr, nc]:
                    nr, nc = i, j
        if d[nr, nc] >= d[r, c]:
            return out, -1
        r, c = nr, nc
        out[n, 0], out[n, 1] = r, c
        n += 1
    return out, n


@njit(cache=True)
def _clear_line(clearance, ox, oy, res, a, b, n, need) -> bool:
    """:meth:`_Router.clear`: ``n + 1`` samples from ``a`` to ``b`` on the map, each on a cell
    of clearance ``need`` (the NumPy expressions it replaced, element by element)."""
    rows, cols = clearance.shape
    for k in range(n + 1):
        x = a[0] + (b[0] - a[0]) * k / n
        y = a[1] + (b[1] - a[1]) * k / n
        col = np.int64(np.floor((x - ox) / res))
        row = np.int64(np.floor((y - oy) / res))
        if row < 0 or row >= rows or col < 0 or col >= cols:
            return False
    for k in range(n + 1):
        x = a[0] + (b[0] - a[0]) * k / n
        y = a[1] + (b[1] - a[1]) * k / n
        col = np.int64(np.floor((x - ox) / res))
        row = np.int64(np.floor((y - oy) / res))
        if not clearance[row, col] >= need:
            return False
    return True


def _rounded(x: float, y: float) -> tuple[float, float]:
    """Waypoints as they are written and checked: 4 decimals (0.1 mm)."""
    return (round(float(x), 4), round(float(y), 4))
