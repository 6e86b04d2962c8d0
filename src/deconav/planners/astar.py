"""Grid A* on the inflated occupancy grid with a clearance costmap, and path shortening.

The robot's centre must keep ``collision_radius`` from obstacles, so the search runs on the grid
with obstacles inflated by that plus a safety ``margin``; 8-connected moves (diagonals may not cut
an occupied corner), step costs 1 and sqrt(2) cells, the octile distance as heuristic (admissible
and consistent, so the first time the goal is popped its cost is optimal). The cell path is then
shortened by keeping only the waypoints between which the straight line stays free.

    start ──┐        raw A*: a staircase of cells       pruned: the corners only
            └──┐                                        start ────────┐
   ████████    └──┐                                     ████████      │
               └── goal                                               └── goal
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from deconav.sim.grid import OccupancyGrid

_SQRT2 = math.sqrt(2.0)
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


@njit(cache=True, inline="always")
def _octile(r, c, gr, gc):
    dr = abs(r - gr)
    dc = abs(c - gc)
    return max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)


@njit(cache=True)
def astar_cells(blocked, cost, sr, sc, gr, gc, dr, dc):
    """Cheapest 8-connected cell path from (sr, sc) to (gr, gc); empty if there is none.

    ``cost[r, c] >= 1`` multiplies the length of a step into cell (r, c) (1 everywhere gives the
    shortest path). Returns ``(path (k, 2) int64 rows/cols, cost in cells)``.
    """
    rows, cols = blocked.shape
    n = rows * cols
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    start = sr * cols + sc
    goal = gr * cols + gc
    g[start] = 0.0
    heap = [(_octile(sr, sc, gr, gc), start)]
    found = False
    while len(heap) > 0:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == goal:
            found = True
            break
        closed[u] = True
        ur = u // cols
        uc = u - ur * cols
        for k in range(8):
            vr = ur + dr[k]
            vc = uc + dc[k]
            if vr < 0 or vr >= rows or vc < 0 or vc >= cols or blocked[vr, vc]:
                continue
            step = 1.0
            if k >= 4:  # diagonal: both side cells must be free (no corner cutting)
                if blocked[ur, vc] or blocked[vr, uc]:
                    continue
                step = _SQRT2
            v = vr * cols + vc
            ng = g[u] + step * cost[vr, vc]
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                heapq.heappush(heap, (ng + _octile(vr, vc, gr, gc), v))
    if not found:
        return np.zeros((0, 2), dtype=np.int64), np.inf
    length = 1
    v = goal
    while v != start:
        v = parent[v]
        length += 1
    path = np.zeros((length, 2), dtype=np.int64)
    v = goal
    for k in range(length - 1, -1, -1):
        path[k, 0] = v // cols
        path[k, 1] = v - (v // cols) * cols
        v = parent[v]
    return path, g[goal]


@njit(cache=True)
def _line_free(blocked, r0, c0, r1, c1):
    """Whether the segment between two cell centres crosses only free cells (quarter-cell steps)."""
    n = int(4 * max(abs(r1 - r0), abs(c1 - c0))) + 1
    for k in range(n + 1):
        t = k / n
        r = int(r0 + (r1 - r0) * t + 0.5)
        c = int(c0 + (c1 - c0) * t + 0.5)
        if blocked[r, c]:
            return False
    return True


@njit(cache=True)
def prune_cells(blocked, path):
    """Indices of the waypoints kept by greedy line-of-sight shortening (first and last kept)."""
    keep = [0]
    anchor = 0
    k = 1
    while k < path.shape[0] - 1:
        if not _line_free(
            blocked, path[anchor, 0], path[anchor, 1], path[k + 1, 0], path[k + 1, 1]
        ):
            keep.append(k)
            anchor = k
        k += 1
    if path.shape[0] > 1:
        keep.append(path.shape[0] - 1)
    return np.array(keep, dtype=np.int64)


class AStarPlanner:
    """A* from world point to world point on a static map.

    Args:
        grid: the occupancy grid.
        collision_radius: the robot's collision distance (m).
        margins: extra clearance kept from obstacles (m), widest first: a wide margin keeps the
            follower clear of corners, a narrow one still passes tight gaps. The path of the
            widest margin is taken unless a narrower one saves a detour (``detour_tolerance``).
        clearance_cost: extra cost factor of a step right next to the inflation.
        preferred_clearance: clearance (m) beyond which steps cost their plain length.
        detour_tolerance: a path with a narrower margin is taken when the wider margin's path is
            longer than this factor times it.
    """

    name = "astar"

    def __init__(
        self,
        grid: OccupancyGrid,
        collision_radius: float,
        margins: tuple[float, ...] = (0.1, 0.05, 0.0),
        clearance_cost: float = 4.0,
        preferred_clearance: float = 0.6,
        detour_tolerance: float = 1.25,
    ):
        self.detour_tolerance = detour_tolerance
        self.grid = grid
        # A costmap, as ROS's inflation layer: steps near obstacles cost up to 1 + clearance_cost
        # times more, so paths keep to the middle of passages where there is room.
        closeness = np.clip(
            (preferred_clearance - grid.clearance) / max(preferred_clearance, 1e-9), 0.0, 1.0
        )
        self.cost = np.ascontiguousarray(1.0 + clearance_cost * closeness**2, dtype=np.float64)
        self.levels = [
            (collision_radius + m, np.ascontiguousarray(grid.clearance < collision_radius + m))
            for m in margins
        ]

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        r, c = self.grid.world_to_cell(x, y)
        rows, cols = self.grid.shape
        return int(np.clip(r, 0, rows - 1)), int(np.clip(c, 0, cols - 1))

    def plan(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        detour_tolerance: float | None = None,
        obstacles: np.ndarray | None = None,
        obstacle_radius: float | np.ndarray = 0.0,
    ) -> np.ndarray | None:
        """Waypoints ``(k, 2)`` in metres from start to goal, or None if the goal is unreachable.

        ``detour_tolerance`` overrides the planner's (``math.inf``: the widest margin that has a
        path, as a recovery when the robot cannot thread a tight gap). ``obstacles`` are extra
        obstacle points (m), e.g. lidar hits, each taken as a disc of ``obstacle_radius`` (one
        for all, or one per point) and inflated like the map (a costmap's obstacle layer).

        A start or goal inside the inflation (but not in an obstacle) is let out: the disc of
        cells around it up to the inflation radius is searched as free.
        """
        (sr, sc), (gr, gc) = self._cell(*start), self._cell(*goal)
        tolerance = self.detour_tolerance if detour_tolerance is None else detour_tolerance
        best = None
        for inflation, blocked in self.levels:
            if obstacles is not None and len(obstacles):
                blocked = blocked | self._discs(obstacles, inflation + obstacle_radius)
            if blocked[sr, sc] or blocked[gr, gc]:
                blocked = blocked.copy()
                for r, c in ((sr, sc), (gr, gc)):
                    self._free_around(blocked, r, c, inflation)
            path, _ = astar_cells(blocked, self.cost, sr, sc, gr, gc, _DR, _DC)
            if not len(path):
                continue
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            # A narrower margin only if it saves a real detour (it threads a tighter gap).
            if best is None or length < best[2] / tolerance:
                best = (path, blocked, length)
        if best is None:
            return None
        path, blocked, _ = best
        # Shorten against the widest inflation, so straight cuts keep the full margin where the
        # path had it (where it did not, the cells themselves are kept).
        widest = self.levels[0][1] | blocked
        kept = path[prune_cells(widest, path)]
        res, (ox, oy) = self.grid.resolution, self.grid.origin
        pts = np.c_[ox + (kept[:, 1] + 0.5) * res, oy + (kept[:, 0] + 0.5) * res]
        pts[0] = start
        pts[-1] = goal
        return pts

    def _discs(self, points: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
        """Cells whose centre is within ``radius`` (one, or one per point) of any of ``points``."""
        g = self.grid
        out = np.zeros(g.shape, dtype=bool)
        radii = np.broadcast_to(np.asarray(radius, dtype=float), (len(points),))
        rows, cols = g.world_to_cell(points[:, 0], points[:, 1])
        for r, c, (x, y), reach in zip(rows, cols, points, radii, strict=True):
            k = int(math.ceil(reach / g.resolution))
            r0, r1 = max(0, r - k), min(g.shape[0], r + k + 1)
            c0, c1 = max(0, c - k), min(g.shape[1], c + k + 1)
            if r0 >= r1 or c0 >= c1:
                continue
            cy = g.origin[1] + (np.arange(r0, r1) + 0.5) * g.resolution
            cx = g.origin[0] + (np.arange(c0, c1) + 0.5) * g.resolution
            out[r0:r1, c0:c1] |= (cy[:, None] - y) ** 2 + (cx[None, :] - x) ** 2 < reach**2
        return out

    def _free_around(self, blocked: np.ndarray, r: int, c: int, inflation: float) -> None:
        k = int(math.ceil(inflation / self.grid.resolution))
        occ = self.grid.occupied
        r0, r1 = max(0, r - k), min(blocked.shape[0], r + k + 1)
        c0, c1 = max(0, c - k), min(blocked.shape[1], c + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        near = (rr - r) ** 2 + (cc - c) ** 2 <= k * k
        blocked[r0:r1, c0:c1] &= ~near | occ[r0:r1, c0:c1]
