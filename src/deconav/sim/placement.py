"""Where episodes may start, end and put their moving obstacles, and whether a world allows it.

:func:`placement` is the one place that decides the reachable free space of a world and refuses
worlds whose episodes could not keep the promises of :class:`~deconav.sim.world.EpisodeSpec`
(clear starts, reachable goals at least ``min_goal_distance`` away). Its errors name the field
(``episode.start_regions[0]``, ``robot.collision_radius``, ...) without a file; the scenario
loader adds the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from deconav.errors import ConfigError
from deconav.sim.grid import region_mask
from deconav.sim.world import WorldSpec

SPAWN_DISC_GAP = 0.2
"""Extra metres between a start and a moving disc, beyond the disc's radius and the spawn
clearance (as the reset kernel samples starts)."""

MAX_DISC_COVER = 3.0
"""Most expected discs over a random start point (their no-start areas summed over the floor
they roam). At 3 a random start point is clear with probability e^-3 = 5 %, so the reset's 1000
tries all fail with probability below 1e-20; beyond it starts in collision become likely."""

_STARTS_CHECKED = 4096
"""Start cells checked for a far-enough goal (a spread-out sample; the distance to the farthest
goal changes by at most the sample spacing between neighbours)."""


@dataclass
class Placement:
    """Candidate cells (centres, ``(k, 2)`` arrays) of a world's episodes."""

    reachable: np.ndarray
    """Bool grid: the largest connected region where the robot fits."""
    start: np.ndarray
    goal: np.ndarray
    disc: np.ndarray


def placement(world: WorldSpec, far_starts_only: bool = False) -> Placement:
    """The candidate cells of ``world``, or a :class:`ConfigError` naming the field that makes
    its episodes impossible or broken.

    ``far_starts_only``: where some starts have no goal ``min_goal_distance`` away (a small
    generated floor), keep only the starts that have one instead of refusing the world (a
    world that passes the check keeps every start)."""
    grid, ep, robot = world.grid, world.episode, world.robot
    if grid.occupied.all():
        raise ConfigError(None, "map", "every cell is occupied: the map has no free space")
    clear = grid.clearance
    drivable = clear >= robot.collision_radius
    labels, count = ndimage.label(drivable)
    if count == 0:
        raise ConfigError(
            None, "robot.collision_radius",
            f"no free space is wide enough for a robot of radius {robot.collision_radius} m "
            f"(the widest spot has {float(clear.max()):.3f} m of clearance)",
        )  # fmt: skip
    sizes = ndimage.sum_labels(drivable, labels, index=np.arange(1, count + 1))
    reachable = labels == (1 + int(np.argmax(sizes)))
    X, Y = grid.cell_centers()
    start = _cells(world, reachable, X, Y, ep.start_regions, "start")
    goal = _cells(world, reachable, X, Y, ep.goal_regions, "goal")
    try:
        _check_goal_distance(start, goal, ep.min_goal_distance, grid.resolution)
    except ConfigError:
        if not far_starts_only:
            raise
        far = _farthest_goal(start, _extremes(goal)) >= ep.min_goal_distance
        if not far.any():
            raise
        start = np.ascontiguousarray(start[far])
    r_max = max((d.radius for d in world.discs), default=0.0)
    widest = float(clear[reachable].max())
    for i, d in enumerate(world.discs):
        if d.radius > widest:
            raise ConfigError(
                None, f"moving_obstacles[{i}].radius",
                f"{d.radius} m, but the widest free spot of the map has {widest:.2f} m of "
                "clearance: the disc fits nowhere",
            )  # fmt: skip
    disc_ok = reachable & (clear >= r_max + 0.5 * grid.resolution)
    if not disc_ok.any():
        disc_ok = reachable
    disc = np.ascontiguousarray(np.c_[X[disc_ok], Y[disc_ok]])
    _check_disc_cover(world, len(disc) * grid.resolution**2)
    return Placement(reachable, start, goal, disc)


def _bounds(region: tuple) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` of a rectangle region or of a polygon's corners."""
    if len(region) and np.ndim(region[0]) == 1:
        xy = np.asarray(region, dtype=float)
        return (*xy.min(axis=0), *xy.max(axis=0))
    return tuple(region)


def _cells(world: WorldSpec, reachable, X, Y, regions, what: str) -> np.ndarray:
    grid, ep = world.grid, world.episode
    field = f"episode.{what}_regions"
    clear_enough = grid.clearance >= ep.spawn_clearance
    inside = np.ones_like(reachable)
    if regions:
        x0, x1, y0, y1 = grid.extent
        inside[:] = False
        for k, region in enumerate(regions):
            a, b, c, d = _bounds(region)
            if c < x0 or a > x1 or d < y0 or b > y1:
                raise ConfigError(
                    None, f"{field}[{k}]",
                    f"[{a:g}, {b:g}, {c:g}, {d:g}] lies outside the map (x {x0:g}..{x1:g}, "
                    f"y {y0:g}..{y1:g})",
                )  # fmt: skip
            inside |= region_mask(grid, region)
    ok = reachable & clear_enough & inside
    if ok.any():
        return np.ascontiguousarray(np.c_[X[ok], Y[ok]])
    where = field if regions else "episode.spawn_clearance"
    region = "in these regions " if regions else ""
    if (inside & clear_enough & (grid.clearance >= world.robot.collision_radius)).any():
        raise ConfigError(
            None, where,
            f"the free space {region}is enclosed: no {what} there can be reached from the "
            "map's main free space",
        )  # fmt: skip
    why = " (they lie inside or against obstacles); move or enlarge them" if regions else ""
    raise ConfigError(
        None, where,
        f"no {what} position {region}is free and {ep.spawn_clearance} m from obstacles{why}; "
        "or lower spawn_clearance",
    )  # fmt: skip


def _check_goal_distance(start: np.ndarray, goal: np.ndarray, d_min: float, res: float) -> None:
    """Every start must have some goal at least ``d_min`` away (else its episodes would get a
    closer goal than asked)."""
    if d_min <= 0:
        return
    starts = start[:: max(1, len(start) // _STARTS_CHECKED)]
    far = _farthest_goal(starts, _extremes(goal)) + res
    worst = int(np.argmin(far))
    if far[worst] < d_min:
        x, y = starts[worst]
        raise ConfigError(
            None, "episode.min_goal_distance",
            f"{d_min} m, but from the start ({x:.2f}, {y:.2f}) the farthest goal is "
            f"{far[worst]:.2f} m away; lower it or widen the start and goal regions",
        )  # fmt: skip


def _farthest_goal(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Per start, the distance to the farthest of ``ends`` (the goals' hull)."""
    return np.concatenate([
        np.sqrt(((chunk[:, None, :] - ends[None, :, :]) ** 2).sum(-1)).max(1)
        for chunk in np.array_split(starts, max(1, len(starts) // 256))
    ])  # fmt: skip


def _extremes(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of ``points``: the farthest point of the set from
    anywhere is one of them."""
    from scipy.spatial import ConvexHull, QhullError

    # The leftmost and rightmost point of each row hold the hull (and are far fewer).
    order = np.lexsort((points[:, 0], points[:, 1]))
    p = points[order]
    first = np.r_[True, p[1:, 1] != p[:-1, 1]]
    last = np.r_[p[1:, 1] != p[:-1, 1], True]
    p = p[first | last]
    try:
        return p[ConvexHull(p).vertices]
    except (QhullError, ValueError):  # all on one line, or fewer than 3 points
        return p


def _check_disc_cover(world: WorldSpec, roam_area: float) -> None:
    """Refuse more discs present at the start than leave room for clear starts (see
    :data:`MAX_DISC_COVER`)."""
    sc = world.episode.spawn_clearance
    cover = 0.0
    for d in world.discs:
        if d.motion != "patrol" and d.appear is None:
            cover += d.count * math.pi * (d.radius + sc + SPAWN_DISC_GAP) ** 2
    if roam_area > 0 and cover / roam_area > MAX_DISC_COVER:
        raise ConfigError(
            None, "moving_obstacles",
            f"{world.num_discs} discs block {cover:.1f} m2 of starts on {roam_area:.1f} m2 of "
            f"free floor (more than {MAX_DISC_COVER:g}x): most episodes would start in collision",
        )  # fmt: skip
