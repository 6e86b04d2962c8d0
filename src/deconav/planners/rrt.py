"""RRT, RRT-Connect and RRT* from OMPL on the map's clearance grid, then path simplification.

The robot is a point of the plane (``RealVectorStateSpace(2)`` over the map's bounds) that must
keep ``collision_radius + margin`` from obstacles:

- a state is valid if the clearance of its cell is at least that (a boolean grid, precomputed
  per margin, looked up directly);
- an edge is valid if every cell it passes through is (an exact grid traversal in numba, so no
  edge cuts an inflated corner, however short the clip; OMPL calls Python once per edge rather
  than once per sample of a discretised check).

Like :class:`~deconav.planners.astar.AStarPlanner`, each margin of a list is tried (a wide
margin keeps the follower's corner cutting safe, a narrow one still passes tight doorways), and a
narrower one's path is taken only if it saves a real detour. A margin at which start and goal lie
in different 8-connected components of the valid grid is skipped at once, so an impossible query
costs no planning time; one that OMPL does not solve within ``time_budget`` gives no path. Only
exact solutions count.

The solution is then shortened by OMPL's ``PathSimplifier`` (shortcuts, B-spline smoothing).
Shortcuts hug the inflation boundary, where the follower then cuts corners into walls or stalls,
so the path is pushed off obstacles: resampled every ``push_spacing``, each point moved up the
clearance gradient while below ``push_target`` as long as its two segments stay valid (an elastic
band, Quinlan & Khatib 1993, without the tension term), and thinned back to the points that
matter (the follower scans its waypoints every step).

Each query reseeds OMPL's seed generator from ``(seed, start, goal)`` and builds its planner,
sampler and simplifier afresh, so the same query gives the same path whatever ran before it.
RRT and RRT-Connect stop at their first solution; RRT*, an anytime planner, runs a fixed number
of iterations, or more until it has a solution (the time budget is only a cap), which keeps it
deterministic too.
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
from numba import njit
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou
from scipy import ndimage

from deconav.sim.grid import OccupancyGrid

ALGORITHMS = {"rrt": og.RRT, "rrt-connect": og.RRTConnect, "rrt-star": og.RRTstar}


@njit(cache=True)
def segment_valid(valid, ox, oy, inv_res, x0, y0, x1, y1):
    """Whether every cell the segment passes through is valid (Amanatides & Woo's traversal)."""
    rows, cols = valid.shape
    gx0, gy0 = (x0 - ox) * inv_res, (y0 - oy) * inv_res
    gx1, gy1 = (x1 - ox) * inv_res, (y1 - oy) * inv_res
    c, r = int(math.floor(gx0)), int(math.floor(gy0))
    c_end, r_end = int(math.floor(gx1)), int(math.floor(gy1))
    dx, dy = gx1 - gx0, gy1 - gy0
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    # Parameter t in [0, 1] at which the segment crosses the next column / row boundary.
    t_c = ((c + (dx > 0)) - gx0) / dx if dx != 0 else math.inf
    t_r = ((r + (dy > 0)) - gy0) / dy if dy != 0 else math.inf
    dt_c = abs(1.0 / dx) if dx != 0 else math.inf
    dt_r = abs(1.0 / dy) if dy != 0 else math.inf
    for _ in range(abs(c_end - c) + abs(r_end - r) + 1):
        if r < 0 or r >= rows or c < 0 or c >= cols or not valid[r, c]:
            return False
        if r == r_end or (c != c_end and t_c < t_r):
            c += step_c
            t_c += dt_c
        else:
            r += step_r
            t_r += dt_r
    return True


@njit(cache=True)
def push_off(valid, clear, grad, ox, oy, inv_res, pts, target, step, iters):
    """Move the interior points of ``pts`` up the clearance gradient (``grad``: unit vectors,
    ``(2, rows, cols)``) by ``step`` at a time while their clearance is below ``target``,
    keeping both segments at each point valid. Modifies and returns ``pts``."""
    rows, cols = clear.shape
    for _ in range(iters):
        moved = False
        for i in range(1, pts.shape[0] - 1):
            x, y = pts[i, 0], pts[i, 1]
            c = int(math.floor((x - ox) * inv_res))
            r = int(math.floor((y - oy) * inv_res))
            if r < 0 or r >= rows or c < 0 or c >= cols or clear[r, c] >= target:
                continue
            nx, ny = x + step * grad[0, r, c], y + step * grad[1, r, c]
            a, b = pts[i - 1], pts[i + 1]
            if segment_valid(valid, ox, oy, inv_res, a[0], a[1], nx, ny) and segment_valid(
                valid, ox, oy, inv_res, nx, ny, b[0], b[1]
            ):
                pts[i, 0], pts[i, 1] = nx, ny
                moved = True
        if not moved:
            break
    return pts


@njit(cache=True)
def thin(valid, ox, oy, inv_res, pts, tol):
    """Drop the points of ``pts`` whose neighbours' straight segment is valid and passes within
    ``tol`` of every dropped point (greedy, from the start)."""
    n = pts.shape[0]
    keep = [0]
    a = 0
    for i in range(1, n - 1):
        b = pts[i + 1]
        ok = segment_valid(valid, ox, oy, inv_res, pts[a, 0], pts[a, 1], b[0], b[1])
        dx, dy = b[0] - pts[a, 0], b[1] - pts[a, 1]
        sq = max(dx * dx + dy * dy, 1e-24)
        for j in range(a + 1, i + 1):
            if not ok:
                break
            px, py = pts[j, 0] - pts[a, 0], pts[j, 1] - pts[a, 1]
            t = min(max((px * dx + py * dy) / sq, 0.0), 1.0)
            ok = math.hypot(px - t * dx, py - t * dy) <= tol
        if not ok:
            keep.append(i)
            a = i
    keep.append(n - 1)
    return pts[np.array(keep)]


class _GridValidator(ob.MotionValidator):
    """OMPL's motion validator (:func:`segment_valid`) and state validity check (one lookup in
    the grid's bytes) on one valid grid."""

    def __init__(self, si, valid: np.ndarray, grid: OccupancyGrid):
        super().__init__(si)
        self.valid = valid
        self.flat = valid.tobytes()
        self.rows, self.cols = valid.shape
        self.ox, self.oy = grid.origin
        self.inv_res = 1.0 / grid.resolution

    def is_valid(self, s) -> bool:
        c = math.floor((s[0] - self.ox) * self.inv_res)
        r = math.floor((s[1] - self.oy) * self.inv_res)
        return 0 <= r < self.rows and 0 <= c < self.cols and self.flat[r * self.cols + c] == 1

    def checkMotion(self, s1, s2, *last_valid):  # the bindings pass two states
        return segment_valid(self.valid, self.ox, self.oy, self.inv_res, s1[0], s1[1], s2[0], s2[1])


class OMPLPlanner:
    """An OMPL sampling-based planner from world point to world point on a static map.

    Args:
        grid: the occupancy grid.
        collision_radius: the robot's collision distance (m).
        algorithm: ``"rrt"``, ``"rrt-connect"`` or ``"rrt-star"``.
        time_budget: seconds OMPL may spend on one query at one margin (RRT*: at most).
        margins: extra clearance kept from obstacles (m), widest first.
        simplify: run OMPL's path simplifier on the solution.
        simplify_time: seconds the simplifier may take.
        seed: seeds OMPL per query (with start and goal); None leaves OMPL's own random seed.
        star_iterations: RRT*'s iterations per query (more while it has no solution).
        push_target: clearance (m) up to which path points are pushed off obstacles; None: off.
        push_spacing: spacing (m) of the resampled path that is pushed.
        detour_tolerance: a narrower margin is used if its path is this much shorter.
        edge_length: the planner's range, its longest tree edge (m); None: OMPL's default, a
            fifth of the map's diagonal.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        collision_radius: float,
        algorithm: str = "rrt-connect",
        time_budget: float = 0.5,
        margins: tuple[float, ...] = (0.1, 0.05, 0.0),
        simplify: bool = True,
        simplify_time: float = 0.05,
        seed: int | None = 0,
        star_iterations: int = 1500,
        push_target: float | None = 0.4,
        push_spacing: float = 0.1,
        detour_tolerance: float = 1.25,
        edge_length: float | None = None,
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
        self.name = algorithm
        self.grid = grid
        self.collision_radius = collision_radius
        self.time_budget = time_budget
        self.simplify = simplify
        self.simplify_time = simplify_time
        self.seed = seed
        self.star_iterations = star_iterations
        self.push_target = push_target
        self.push_spacing = push_spacing
        self.detour_tolerance = detour_tolerance
        self.edge_length = edge_length
        self.levels = []  # (inflation, valid grid, its 8-connected component labels)
        for m in margins:
            valid = np.ascontiguousarray(grid.clearance >= collision_radius + m)
            self.levels.append((collision_radius + m, valid, _label(valid)))
        self.clear = np.ascontiguousarray(grid.clearance, dtype=np.float64)
        gy, gx = np.gradient(self.clear)
        norm = np.maximum(np.hypot(gx, gy), 1e-12)
        self.grad = np.ascontiguousarray(np.stack([gx / norm, gy / norm]))
        # Compile (or load) the numba kernels now, not inside OMPL's first time budget.
        ox, oy = grid.origin
        pts = np.array([[ox, oy], [ox + 0.1, oy], [ox + 0.1, oy + 0.1]])
        inv_res = 1.0 / grid.resolution
        push_off(self.levels[0][1], self.clear, self.grad, ox, oy, inv_res, pts, 0.0, 0.01, 1)
        thin(self.levels[0][1], ox, oy, inv_res, pts, 0.01)  # both call segment_valid

    def plan(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        detour_tolerance: float | None = None,
    ) -> np.ndarray | None:
        """Waypoints ``(k, 2)`` in metres from start to goal, or None if none was found.

        As A*'s: a narrower margin's path is taken only if it is shorter than the wider one's
        by the factor ``detour_tolerance`` (default the planner's; ``math.inf``: the widest
        margin that has a path, the follower's recovery).

        A start or goal inside the inflation (but clear of obstacles) is let out: within the
        disc of the inflation radius around it, cells count as valid if their clearance is at
        least the bare collision radius (or the point's own clearance, if that is less).
        """
        tolerance = self.detour_tolerance if detour_tolerance is None else detour_tolerance
        start = (float(start[0]), float(start[1]))
        goal = (float(goal[0]), float(goal[1]))
        cells = [self._cell(*start), self._cell(*goal)]
        if any(c is None or self.clear[c] <= 0.0 for c in cells):
            return None  # off the map or inside an obstacle
        best, best_length = None, math.inf
        for inflation, valid, labels in self.levels:
            if best is not None and math.dist(start, goal) >= best_length / tolerance:
                break  # no narrower path can be short enough
            if not all(valid[c] for c in cells):
                valid = valid.copy()
                for c in cells:
                    self._let_out(valid, c, inflation)
                labels = _label(valid)
            if labels[cells[0]] != labels[cells[1]]:
                continue
            path = self._solve(valid, start, goal)
            if path is not None:
                length = float(np.hypot(*np.diff(path, axis=0).T).sum())
                if best is None or length < best_length / tolerance:
                    best, best_length = path, length
        return best

    def _cell(self, x: float, y: float) -> tuple[int, int] | None:
        r, c = self.grid.world_to_cell(x, y)
        rows, cols = self.grid.shape
        return (int(r), int(c)) if 0 <= r < rows and 0 <= c < cols else None

    def _let_out(self, valid: np.ndarray, cell: tuple[int, int], inflation: float) -> None:
        r, c = cell
        floor = min(self.collision_radius, self.clear[r, c])
        k = int(math.ceil(inflation / self.grid.resolution))
        r0, r1 = max(0, r - k), min(valid.shape[0], r + k + 1)
        c0, c1 = max(0, c - k), min(valid.shape[1], c + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        near = (rr - r) ** 2 + (cc - c) ** 2 <= k * k
        valid[r0:r1, c0:c1] |= near & (self.clear[r0:r1, c0:c1] >= floor)

    def _solve(self, valid: np.ndarray, start, goal) -> np.ndarray | None:
        """One OMPL query on one valid grid; every OMPL object lives only in this call."""
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LOG_NONE)  # OMPL reports timeouts, and reseeding, as errors
        try:
            if self.seed is not None:
                key = struct.pack("<q4d", self.seed, *start, *goal)
                ou.RNG.setSeed(zlib.crc32(key) or 1)
            space = ob.RealVectorStateSpace(2)
            bounds = ob.RealVectorBounds(2)
            x0, x1, y0, y1 = self.grid.extent
            bounds.setLow(0, x0)
            bounds.setHigh(0, x1)
            bounds.setLow(1, y0)
            bounds.setHigh(1, y1)
            space.setBounds(bounds)
            ss = og.SimpleSetup(space)
            si = ss.getSpaceInformation()
            validator = _GridValidator(si, valid, self.grid)
            ss.setStateValidityChecker(validator.is_valid)
            si.setMotionValidator(validator)
            planner = ALGORITHMS[self.name](si)
            if self.edge_length is not None:
                planner.setRange(self.edge_length)
            ss.setPlanner(planner)
            s, g = space.allocState(), space.allocState()
            s[0], s[1] = start
            g[0], g[1] = goal
            ss.setStartAndGoalStates(s, g)
            if self.name == "rrt-star":  # at least star_iterations, and until a solution
                n = self.star_iterations

                def done() -> bool:
                    return planner.numIterations() >= n and math.isfinite(
                        planner.bestCost().value()
                    )

                ss.solve(
                    ob.plannerOrTerminationCondition(
                        ob.timedPlannerTerminationCondition(self.time_budget),
                        ob.PlannerTerminationCondition(done),
                    )
                )
            else:
                ss.solve(self.time_budget)
            if not ss.haveExactSolutionPath():
                return None
            if self.simplify:
                ss.simplifySolution(self.simplify_time)
            pts = np.array([(p[0], p[1]) for p in ss.getSolutionPath().getStates()])
        finally:
            ou.setLogLevel(level)
        pts[0], pts[-1] = start, goal
        if self.push_target is not None:
            pts = self._push(valid, pts)
        return pts

    def _push(self, valid: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Resample every ``push_spacing`` and push the points off obstacles (:func:`push_off`)."""
        pieces = []
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            n = max(1, math.ceil(math.dist(a, b) / self.push_spacing))
            pieces.append(a + np.arange(n)[:, None] / n * (b - a))  # a, ..., up to before b
        dense = np.ascontiguousarray(np.concatenate([*pieces, pts[-1:]]))
        step = 0.25 * self.grid.resolution
        iters = int(math.ceil(self.push_target / step))
        ox, oy = self.grid.origin
        inv_res = 1.0 / self.grid.resolution
        pushed = push_off(
            valid, self.clear, self.grad, ox, oy, inv_res, dense, self.push_target, step, iters
        )
        return thin(valid, ox, oy, inv_res, pushed, 0.01)  # fewer points for the follower


def _label(valid: np.ndarray) -> np.ndarray:
    return ndimage.label(valid, np.ones((3, 3), dtype=bool))[0]
