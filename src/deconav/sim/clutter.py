"""The clutter of a construction floor, laid on any plan (a generated one or a user's map), and
the two checks every floor passes: it can be driven, and clutter makes no narrow passage.

What is guaranteed, on the grid (``c`` the clearance of :attr:`OccupancyGrid.clearance`, ``r``
the robot's collision radius, ``w`` :attr:`ClutterParams.narrowest_passage`):

- **Narrowest passage.** A cell is *drivable* where ``c >= r``. It is *narrow* where it lies
  between two obstacles that face each other less than ``w`` apart: the nearest obstacle cells
  of it and of one of its 8 neighbours lie in directions more than 135 degrees apart (across a
  passage, not into a room corner), and their distances add up, boundary to boundary, to less
  than ``w`` (:func:`free_width`). Clutter makes no cell narrow: every narrow cell of the
  cluttered floor is narrow on the plan alone (a generated floor's plan has none).
  Gaps the robot cannot enter (``< 2 r``) are allowed: they are closed to it, and the lidar sees
  through them (scaffold braces, studs of an unfinished wall).
- **Drivable.** The robot's free space (drivable cells, 4-connected) of the cluttered floor,
  within the plan's largest drivable part, is one piece up to ``max_cut_off`` of its area
  (pockets behind stacks), and every room of a generated floor keeps most of its area in it.
  Episodes start and end in the largest piece (:class:`~deconav.sim.BatchSim`), so every
  episode can be solved. Material that drops mid-episode counts as clutter for both checks.

A draw that fails a check is repaired (the items next to new narrow cells, then those round
cut-off pockets, are taken away) and, if that does not do, redrawn from the next attempt's
stream; after ``MAX_ATTEMPTS`` the floor has no clutter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy import ndimage

from deconav.errors import ConfigError
from deconav.sim.distance import feature_transform
from deconav.sim.grid import OccupancyGrid, region_mask
from deconav.sim.sites import CLUTTER_TAG, _check_ranges, layer_rng

MAX_ATTEMPTS = 8


@dataclass
class ClutterParams:
    """The clutter layer (YAML: the ``clutter:`` section, on any map). Densities are items per
    m2 of the plan's drivable floor, except ``partial_walls`` (per floor); lengths in metres.

    Args:
        pallets: pallets of material (1.2 x 0.8 m, 1.0 x 1.2 m).
        stacks: stacks of boards, tiles, bags (0.4-1.2 x 0.6-2.5 m).
        sheets: sheets leaning on a wall (1-2.5 m long, 3-6 cm thick, 3-20 cm off the wall).
        scaffolds: scaffold towers: posts at the corners, each side braced (posts every
            0.25 m, closed to the robot, open to the lidar) or an open bay.
        buckets: buckets and bags (discs of radius 0.12-0.18 m).
        drums: cable drums (discs of radius 0.25-0.45 m).
        partial_walls: expected partitions under construction per floor, from a wall into the
            room, with stud gaps and open gaps.
        against_wall: share of pallets and stacks put against a wall.
        narrowest_passage: clutter leaves no free passage narrower than this (see above).
        max_cover: the densities may cover at most this share of the floor (checked on load).
        max_cut_off: share of the drivable floor clutter may cut off as pockets.
    """

    pallets: float = 0.05
    stacks: float = 0.035
    sheets: float = 0.05
    scaffolds: float = 0.015
    buckets: float = 0.07
    drums: float = 0.03
    partial_walls: float = 0.6
    against_wall: float = 0.6
    narrowest_passage: float = 0.7
    max_cover: float = 0.3
    max_cut_off: float = 0.03

    #: Mean footprint (m2) of each kind, for the cover check.
    MEAN_AREA = {"pallets": 1.08, "stacks": 1.25, "sheets": 0.08, "scaffolds": 1.6,
                 "buckets": 0.075, "drums": 0.37}  # fmt: skip

    def check(self, source: str | None, robot_radius: float, section: str = "clutter") -> None:
        """Raise :class:`ConfigError` naming ``source`` and the field for impossible values."""
        _check_ranges(self, source, section, (*self.MEAN_AREA, "partial_walls", "against_wall",
                                               "max_cover", "max_cut_off"))  # fmt: skip
        for name in ("against_wall", "max_cover", "max_cut_off"):
            if getattr(self, name) > 1:
                raise ConfigError(source, f"{section}.{name}", "a share: need 0 <= value <= 1")
        if self.narrowest_passage <= 2 * robot_radius:
            raise ConfigError(
                source, f"{section}.narrowest_passage",
                f"must exceed the robot's width (2 x collision radius = {2 * robot_radius} m)",
            )  # fmt: skip
        cover = {k: getattr(self, k) * a for k, a in self.MEAN_AREA.items()}
        if sum(cover.values()) > self.max_cover:
            worst = max(cover, key=cover.get)
            raise ConfigError(
                source, f"{section}.{worst}",
                f"impossible density: the clutter would cover {sum(cover.values()):.0%} of the "
                f"floor, above max_cover {self.max_cover:.0%}",
            )  # fmt: skip


@dataclass
class Item:
    """One piece of clutter: its kind, its scenario shapes and its cells on the map."""

    kind: str
    shapes: list[dict]
    cells: tuple[int, int, np.ndarray] = field(repr=False, default=None)  # type: ignore[assignment]
    """``(row0, col0, mask)``: the occupied cells, a window of the map."""


@dataclass
class Plan:
    """A plan prepared for clutter: what every draw on it needs, computed once per plan."""

    grid: OccupancyGrid
    robot_radius: float
    narrowest: float
    rooms: list[tuple] = field(default_factory=list)
    """Rooms no clutter may cut off: rectangles ``(xmin, ymin, xmax, ymax)`` (a generated
    floor's) or outlines ``((x, y), ...)`` (an imported building's rooms)."""
    keep_out: np.ndarray | None = None
    """Cells no clutter may cover (in and before doors)."""
    floor: np.ndarray | None = None
    """Cells of the floor proper (an imported building's rooms), if not the whole map: the
    main drivable part is then the piece with most of them, not the largest piece (the free
    space round a building without an entrance may be larger than the building)."""

    def __post_init__(self) -> None:
        g = self.grid
        occ = g.occupied
        self.free_dist, nearest_r, nearest_c = feature_transform(~occ)
        self.free_dist *= g.resolution
        self.nearest = (nearest_r, nearest_c)
        self.narrow = narrow_cells(g, self.robot_radius, self.narrowest)
        drivable = g.clearance >= self.robot_radius
        labels, n = ndimage.label(drivable)
        if n == 0:
            raise ConfigError(None, "map", "the plan has no free space wide enough for the robot")
        sizes = np.bincount(
            labels.ravel() if self.floor is None else labels[self.floor], minlength=n + 1
        )[1:]
        self.main = labels == 1 + int(np.argmax(sizes))
        self.area = float(self.main.sum()) * g.resolution**2
        self.free_cells = np.flatnonzero(self.main)
        near_wall = (self.free_dist > 0) & (self.free_dist <= 1.5 * g.resolution)
        reach = ndimage.binary_dilation(
            self.main, iterations=int(self.robot_radius / g.resolution) + 2
        )
        self.wall_cells = np.flatnonzero(near_wall & reach)
        if self.keep_out is None:
            self.keep_out = np.zeros_like(occ)
        self.room_cells = []
        for room in self.rooms:
            if np.ndim(room[0]) == 1:  # an outline: its cells
                self.room_cells.append(region_mask(g, tuple(room)))
                continue
            x0, y0, x1, y1 = room
            (ra, ca), (rb, cb) = g.world_to_cell(x0, y0), g.world_to_cell(x1, y1)
            self.room_cells.append((slice(max(ra, 0), rb + 1), slice(max(ca, 0), cb + 1)))


# --------------------------------------------------------------------------------------------
# The checks


#: Two obstacles face each other across a cell when the directions to them are more than
#: this far apart (135 degrees): a passage, not a room corner (90 degrees).
FACING_COS = -math.cos(math.radians(45))
_NEIGHBOUR_ROWS = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
_NEIGHBOUR_COLS = np.array([-1, 0, 1, -1, 1, -1, 0, 1])


def free_width(grid: OccupancyGrid, robot_radius: float, width: float) -> np.ndarray:
    """The free width (m) across each drivable cell whose obstacles face each other closer
    than ``width``; ``inf`` elsewhere. Off the map counts as occupied.

    The nearest obstacle cells of a cell and of each of its 8 neighbours (an exact Euclidean
    feature transform) give the directions to the obstacles on either side of it; where two
    of them are more than 135 degrees apart the cell lies between obstacles that face each
    other, and the free width there is the sum of the two distances, boundary to boundary."""
    occ = np.pad(grid.occupied, 1, constant_values=True)
    dist, ir, ic = feature_transform(~occ)
    out = _facing_width(dist, ir, ic, grid.resolution, robot_radius, 0.5 * width)
    return out[1:-1, 1:-1]


@njit(cache=True)
def _facing_width(dist, ir, ic, res, robot_radius, half_width):
    """:func:`free_width` from the feature transform (``dist`` in cells, nearest obstacle
    ``(ir, ic)``) of the padded grid, cell by cell; the arithmetic, in the same order, of the
    NumPy expression it replaced (float64 throughout), so the widths are bitwise the same."""
    rows, cols = dist.shape
    out = np.full((rows, cols), np.inf)
    for r in range(rows):
        for c in range(cols):
            clear = dist[r, c] * res - 0.5 * res
            if not (clear >= robot_radius and clear < half_width):
                continue
            ar, ac = np.float64(ir[r, c] - r), np.float64(ic[r, c] - c)
            an = math.hypot(ar, ac)
            best = np.inf
            for k in range(8):
                nr = min(max(r + _NEIGHBOUR_ROWS[k], 0), rows - 1)
                nc = min(max(c + _NEIGHBOUR_COLS[k], 0), cols - 1)
                br, bc = np.float64(ir[nr, nc] - r), np.float64(ic[nr, nc] - c)
                bn = math.hypot(br, bc)
                if ar * br + ac * bc < FACING_COS * an * bn:
                    best = min(best, (an + bn - 1.0) * res)
            out[r, c] = best
    return out


def narrow_cells(grid: OccupancyGrid, robot_radius: float, width: float) -> np.ndarray:
    """Drivable cells (clearance >= ``robot_radius``) between obstacles that face each other
    less than ``width`` apart (:func:`free_width`)."""
    return free_width(grid, robot_radius, width) < width


def cut_off(plan: Plan, grid: OccupancyGrid) -> tuple[float, np.ndarray]:
    """What clutter cut off on ``grid``: the share of the plan's main drivable part that is
    drivable but outside the largest drivable piece (4-connected), and those cells. A room of
    the plan with most of its drivable cells outside the piece counts as all cut off (1.0)."""
    drivable = (grid.clearance >= plan.robot_radius) & plan.main
    labels, n = ndimage.label(drivable)
    total = int(drivable.sum())
    if n == 0 or total == 0:
        return 1.0, drivable
    sizes = np.bincount(labels.ravel())[1:]
    main = labels == 1 + int(np.argmax(sizes))
    pockets = drivable & ~main
    share = 1.0 - int(sizes.max()) / total
    for room in plan.room_cells:  # no room may be cut off (most of it in the main piece)
        inside = drivable[room]
        if inside.any() and main[room].sum() < 0.5 * inside.sum():
            share = 1.0
    return share, pockets


# --------------------------------------------------------------------------------------------
# Drawing items


def stamp(shape: dict, grid: OccupancyGrid) -> tuple[int, int, np.ndarray]:
    """The cells of one scenario shape (rectangle or circle) as ``(row0, col0, mask)``: the
    same cells as :func:`deconav.sim.grid.shape_mask`, in a window around the shape."""
    res = grid.resolution
    ox, oy = grid.origin
    cx, cy = shape["center"]
    if shape["type"] == "circle":
        rad = max(shape["radius"], 0.5 * res)
        ex = ey = rad
    else:
        ang = math.radians(shape.get("angle", 0.0))
        hw, hh = (0.5 * max(s, res) for s in shape["size"])
        c, s = math.cos(ang), math.sin(ang)
        ex, ey = abs(hw * c) + abs(hh * s), abs(hw * s) + abs(hh * c)
    rows, cols = grid.shape
    c0 = max(0, int(math.floor((cx - ex - ox) / res)) - 1)
    c1 = min(cols, int(math.ceil((cx + ex - ox) / res)) + 1)
    r0 = max(0, int(math.floor((cy - ey - oy) / res)) - 1)
    r1 = min(rows, int(math.ceil((cy + ey - oy) / res)) + 1)
    if c1 <= c0 or r1 <= r0:
        return 0, 0, np.zeros((0, 0), dtype=bool)
    X = ox + (np.arange(c0, c1) + 0.5) * res - cx
    Y = (oy + (np.arange(r0, r1) + 0.5) * res - cy)[:, None]
    if shape["type"] == "circle":
        return r0, c0, np.hypot(X, Y) <= rad
    u, v = X * c + Y * s, -X * s + Y * c
    return r0, c0, (np.abs(u) <= hw) & (np.abs(v) <= hh)


def _rect(cx, cy, w, h, angle=0.0) -> dict:
    return {"type": "rectangle", "center": [round(float(cx), 4), round(float(cy), 4)],
            "size": [round(float(w), 4), round(float(h), 4)], "angle": round(float(angle), 2)}  # fmt: skip


def _circle(cx, cy, r) -> dict:
    return {"type": "circle", "center": [round(float(cx), 4), round(float(cy), 4)],
            "radius": round(float(r), 4)}  # fmt: skip


class _Frame:
    """A local frame: origin ``(x, y)``, ``u`` along a wall, ``n`` into the room."""

    def __init__(self, x: float, y: float, normal: tuple[int, int]):
        self.x, self.y = x, y
        self.n = normal
        self.u = (-normal[1], normal[0])

    def rect(self, u0: float, u1: float, n0: float, n1: float) -> dict:
        """An axis-aligned rectangle ``[u0, u1] x [n0, n1]`` of this frame."""
        cu, cn = (u0 + u1) / 2, (n0 + n1) / 2
        cx = self.x + cu * self.u[0] + cn * self.n[0]
        cy = self.y + cu * self.u[1] + cn * self.n[1]
        du, dn = u1 - u0, n1 - n0
        w, h = (du, dn) if self.u[0] != 0 else (dn, du)
        return _rect(cx, cy, w, h)


def _wall_frame(rng, plan: Plan) -> _Frame:
    """A frame on the face of a plan wall, at a random cell beside it."""
    g = plan.grid
    cell = int(rng.choice(plan.wall_cells))
    r, c = divmod(cell, g.shape[1])
    orow, ocol = plan.nearest[0][r, c], plan.nearest[1][r, c]
    dr, dc = r - orow, c - ocol
    res = g.resolution
    x, y = g.origin[0] + (c + 0.5) * res, g.origin[1] + (r + 0.5) * res
    if abs(dc) >= abs(dr):
        normal = (int(np.sign(dc)), 0)
        x = g.origin[0] + (ocol + 0.5 + 0.5 * normal[0]) * res  # the wall's face
    else:
        normal = (0, int(np.sign(dr)))
        y = g.origin[1] + (orow + 0.5 + 0.5 * normal[1]) * res
    return _Frame(x, y, normal)


def _free_point(rng, plan: Plan) -> tuple[float, float]:
    g = plan.grid
    r, c = divmod(int(rng.choice(plan.free_cells)), g.shape[1])
    res = g.resolution
    return (g.origin[0] + (c + rng.random()) * res, g.origin[1] + (r + rng.random()) * res)


def _box_item(rng, plan: Plan, kind: str, against_wall: float) -> tuple[list[dict], bool]:
    """A pallet or a stack, against a wall or free-standing (then at any angle)."""
    if kind == "pallets":
        w, d = ((1.2, 0.8), (1.0, 1.2), (0.8, 1.2))[int(rng.integers(3))]
    else:
        w, d = rng.uniform(0.6, 2.5), rng.uniform(0.4, 1.2)
    if rng.random() < against_wall:
        f = _wall_frame(rng, plan)
        off = rng.uniform(0.0, 0.05)
        return [f.rect(-w / 2, w / 2, off, off + d)], True
    x, y = _free_point(rng, plan)
    angle = float(rng.uniform(0, 180)) if rng.random() < 0.5 else 90.0 * int(rng.integers(2))
    return [_rect(x, y, w, d, angle)], angle % 90 == 0


def _sheet_item(rng, plan: Plan) -> tuple[list[dict], bool]:
    """Sheets leaning on a wall: a thin board a little off the wall face."""
    f = _wall_frame(rng, plan)
    length, thick, off = rng.uniform(1.0, 2.5), rng.uniform(0.03, 0.06), rng.uniform(0.03, 0.2)
    return [f.rect(-length / 2, length / 2, off, off + thick)], True


def _scaffold_item(rng, plan: Plan, w_min: float, closed: float) -> tuple[list[dict], bool]:
    """A scaffold tower: corner posts, each side braced (posts closer than the robot's width)
    or an open bay; at least one long side open."""
    post = 0.05
    lx = rng.uniform(max(1.0, w_min + 2 * post), 2.5)
    ly = rng.uniform(w_min + 0.1, max(w_min + 0.1, 1.3))
    if rng.random() < 0.4:
        f = _wall_frame(rng, plan)
        n0 = rng.uniform(0.02, 0.1)
    else:
        x, y = _free_point(rng, plan)
        f, n0 = _Frame(x, y, (0, 1) if rng.random() < 0.5 else (1, 0)), -ly / 2
    open_sides = [True, rng.random() < 0.5, rng.random() < 0.5, rng.random() < 0.5]
    shapes = []
    sides = (((-lx / 2, n0), (lx / 2, n0)), ((-lx / 2, n0 + ly), (lx / 2, n0 + ly)),
             ((-lx / 2, n0), (-lx / 2, n0 + ly)), ((lx / 2, n0), (lx / 2, n0 + ly)))  # fmt: skip
    rng.shuffle(open_sides[:2])
    for ((a_u, a_n), (b_u, b_n)), is_open in zip(sides, open_sides, strict=True):
        length = math.hypot(b_u - a_u, b_n - a_n)
        k = 1 if is_open else max(1, math.ceil(length / (0.5 * closed)))
        for t in np.linspace(0, 1, k + 1):
            pu, pn = a_u + t * (b_u - a_u), a_n + t * (b_n - a_n)
            shapes.append(f.rect(pu - post / 2, pu + post / 2, pn - post / 2, pn + post / 2))
    return shapes, True


def _partial_wall_item(rng, plan: Plan, w_min: float, closed: float) -> tuple[list[dict], bool]:
    """A partition under construction: from a wall into the room, pieces with stud gaps
    (closed to the robot) and at most one open gap; its free end ``w_min`` from anything."""
    f = _wall_frame(rng, plan)
    g = plan.grid
    span = 0.0  # free run from the wall along the normal
    step = 0.5 * g.resolution
    while span < 15.0:
        r, c = g.world_to_cell(f.x + (span + step) * f.n[0], f.y + (span + step) * f.n[1])
        if not (0 <= r < g.shape[0] and 0 <= c < g.shape[1]) or g.occupied[r, c]:
            break
        span += step
    length = rng.uniform(0.4, 0.85) * span
    length = min(length, span - w_min - 0.1)
    if length < 0.8:
        return [], False
    thick, pos, shapes = 0.1, 0.0, []
    open_gap = rng.random() < 0.5
    while pos < length:
        piece = min(rng.uniform(0.3, 1.2), length - pos)
        shapes.append(f.rect(-thick / 2, thick / 2, pos, pos + piece))
        pos += piece
        if open_gap and pos < length - w_min - 0.5:
            pos += rng.uniform(w_min + 0.05, w_min + 0.4)
            open_gap = False
        else:
            pos += rng.uniform(0.05, max(0.05, 0.8 * closed))
    return shapes, True


def _disc_item(rng, plan: Plan, lo: float, hi: float) -> tuple[list[dict], bool]:
    x, y = _free_point(rng, plan)
    return [_circle(x, y, rng.uniform(lo, hi))], True


# --------------------------------------------------------------------------------------------
# Laying the layer

#: Kinds in the order they are placed (the large ones first, while there is room).
KINDS = ("partial_walls", "scaffolds", "stacks", "pallets", "sheets", "drums", "buckets")
TRIES_PER_ITEM = 12


@dataclass
class ClutterLayer:
    """A plan with clutter on it."""

    grid: OccupancyGrid
    """The plan and the static clutter: the simulator's map."""
    items: list[Item]
    drops: list[Item]
    """Material that appears mid-episode (one disc each; not in ``grid``)."""
    attempt: int
    """The draw that passed the checks; :data:`MAX_ATTEMPTS` if none did (then no clutter)."""


def _counts(rng, cp: ClutterParams, area: float) -> list[str]:
    """How many of each kind this floor gets: density x area, rounded at random."""
    out = []
    for kind in KINDS:
        mean = getattr(cp, kind) * (1.0 if kind == "partial_walls" else area)
        n = int(mean) + int(rng.random() < mean - int(mean))
        out += [kind] * n
    return out


class _Layout:
    """The occupancy while items are placed, with the distance to the nearest obstacle."""

    def __init__(self, plan: Plan):
        self.plan = plan
        self.occ = plan.grid.occupied.copy()
        self.dist = plan.free_dist.copy()
        self.res = plan.grid.resolution
        self.pad = int(math.ceil((plan.narrowest + 2 * self.res) / self.res)) + 1

    def gap(self, cells) -> float | None:
        """Smallest free gap (m, in cells) from the item to what is placed; None if it overlaps
        an obstacle or a keep-out cell, or lies off the map."""
        gap = math.inf
        for r0, c0, m in cells:
            if m.size == 0 or not m.any():
                return None
            win = (slice(r0, r0 + m.shape[0]), slice(c0, c0 + m.shape[1]))
            if (self.occ[win] & m).any() or (self.plan.keep_out[win] & m).any():
                return None
            gap = min(gap, float(self.dist[win][m].min()) - self.res)
        return gap

    def makes_narrow(self, cells) -> bool:
        """Whether an item touching what is placed makes a cell narrow: :func:`narrow_cells`
        in a window reaching the narrowest passage round the item, exact within it (fake
        obstacles off the window are farther than that)."""
        r0, c0, m = cells
        rows, cols = self.occ.shape
        reach, pad = self.pad, 2 * self.pad
        e0, f0 = max(0, r0 - pad), max(0, c0 - pad)
        e1, f1 = min(rows, r0 + m.shape[0] + pad), min(cols, c0 + m.shape[1] + pad)
        occ = self.occ[e0:e1, f0:f1].copy()
        occ[r0 - e0 : r0 - e0 + m.shape[0], c0 - f0 : c0 - f0 + m.shape[1]] |= m
        g = self.plan.grid
        win = OccupancyGrid(
            occ, self.res, (g.origin[0] + f0 * self.res, g.origin[1] + e0 * self.res)
        )
        narrow = narrow_cells(win, self.plan.robot_radius, self.plan.narrowest)
        i0, j0 = max(0, r0 - reach) - e0, max(0, c0 - reach) - f0
        i1, j1 = min(rows, r0 + m.shape[0] + reach) - e0, min(cols, c0 + m.shape[1] + reach) - f0
        inner = narrow[i0:i1, j0:j1] & ~self.plan.narrow[e0 + i0 : e0 + i1, f0 + j0 : f0 + j1]
        return bool(inner.any())

    def add(self, cells) -> None:
        rows, cols = self.occ.shape
        for r0, c0, m in cells:
            self.occ[r0 : r0 + m.shape[0], c0 : c0 + m.shape[1]] |= m
            e0, f0 = max(0, r0 - self.pad), max(0, c0 - self.pad)
            e1, f1 = min(rows, r0 + m.shape[0] + self.pad), min(cols, c0 + m.shape[1] + self.pad)
            sub = np.ones((e1 - e0, f1 - f0), dtype=bool)
            sub[r0 - e0 : r0 - e0 + m.shape[0], c0 - f0 : c0 - f0 + m.shape[1]] &= ~m
            near = feature_transform(sub)[0] * self.res
            np.minimum(self.dist[e0:e1, f0:f1], near, out=self.dist[e0:e1, f0:f1])


def _draw_items(rng, plan: Plan, cp: ClutterParams, drop_radii) -> tuple[list[Item], list[Item]]:
    """Place the floor's items one by one: each is accepted if its gap to everything placed is
    at least the narrowest passage, or closed to the robot and no cell round it narrow
    (free-standing rotated items and dropped material: the first only)."""
    w, res = cp.narrowest_passage, plan.grid.resolution
    closed = 2 * plan.robot_radius - 2 * res
    make = {
        "pallets": lambda: _box_item(rng, plan, "pallets", cp.against_wall),
        "stacks": lambda: _box_item(rng, plan, "stacks", cp.against_wall),
        "sheets": lambda: _sheet_item(rng, plan),
        "scaffolds": lambda: _scaffold_item(rng, plan, w, closed),
        "partial_walls": lambda: _partial_wall_item(rng, plan, w, closed),
        "buckets": lambda: _disc_item(rng, plan, 0.12, 0.18),
        "drums": lambda: _disc_item(rng, plan, 0.25, 0.45),
    }
    layout = _Layout(plan)
    wanted = [(k, make[k]) for k in _counts(rng, cp, plan.area)]
    wanted += [
        ("drop", lambda r=r: ([_circle(*_free_point(rng, plan), r)], False)) for r in drop_radii
    ]
    items: list[Item] = []
    drops: list[Item] = []
    for kind, new in wanted:
        for _ in range(TRIES_PER_ITEM):
            shapes, touch = new()
            if not shapes:
                continue
            cells = [stamp(s, plan.grid) for s in shapes]
            gap = layout.gap(cells)
            if gap is None or not (gap >= w + 0.5 * res or (touch and gap <= closed)):
                continue
            item = Item(kind, shapes, _merge_cells(cells))
            if gap < w and layout.makes_narrow(item.cells):
                continue
            layout.add([item.cells])
            (drops if kind == "drop" else items).append(item)
            break
    return items, drops


def _merge_cells(cells) -> tuple[int, int, np.ndarray]:
    """One window holding all of an item's cells."""
    r0 = min(c[0] for c in cells)
    c0 = min(c[1] for c in cells)
    r1 = max(c[0] + c[2].shape[0] for c in cells)
    c1 = max(c[1] + c[2].shape[1] for c in cells)
    m = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    for r, c, mm in cells:
        m[r - r0 : r - r0 + mm.shape[0], c - c0 : c - c0 + mm.shape[1]] |= mm
    return r0, c0, m


def compose(plan_grid: OccupancyGrid, items: list[Item]) -> OccupancyGrid:
    """The plan with ``items`` stamped on it."""
    occ = plan_grid.occupied.copy()
    for it in items:
        r0, c0, m = it.cells
        occ[r0 : r0 + m.shape[0], c0 : c0 + m.shape[1]] |= m
    return OccupancyGrid(occ, plan_grid.resolution, plan_grid.origin)


def new_narrow(plan: Plan, grid: OccupancyGrid) -> np.ndarray:
    """Narrow cells of ``grid`` that the plan does not have: what clutter made narrow."""
    return narrow_cells(grid, plan.robot_radius, plan.narrowest) & ~plan.narrow


def _touching(items: list[Item], cells: np.ndarray, reach: float, res: float) -> list[Item]:
    """The items within ``reach`` (m) of any of ``cells``."""
    near = feature_transform(~cells)[0] * res <= reach
    out = []
    for it in items:
        r0, c0, m = it.cells
        if (near[r0 : r0 + m.shape[0], c0 : c0 + m.shape[1]] & m).any():
            out.append(it)
    return out


def _repair(
    plan: Plan, cp: ClutterParams, items: list[Item], drops: list[Item]
) -> tuple[list[Item], list[Item], bool | None]:
    """Take away the items next to cells they made narrow, and those round pockets they cut
    off (beyond ``max_cut_off``), until neither is left. Returns the items, the drops and
    whether what is left passed both checks with the drops in place (None: not checked after
    the last removal)."""
    res = plan.grid.resolution
    for _ in range(12):
        both = items + drops
        grid = compose(plan.grid, both)
        bad = new_narrow(plan, grid)
        if bad.any():
            gone = _touching(both, bad, plan.narrowest - plan.robot_radius + res, res)
        else:
            share, pockets = cut_off(plan, grid)
            if share <= cp.max_cut_off:
                return items, drops, True
            gone = _touching(both, pockets, plan.robot_radius + 2 * res, res)
        if not gone:
            return items, drops, False
        gone_ids = {id(it) for it in gone}
        items = [it for it in items if id(it) not in gone_ids]
        drops = [it for it in drops if id(it) not in gone_ids]
    return items, drops, None


def _passes(plan: Plan, cp: ClutterParams, items: list[Item], drops: list[Item], grid) -> bool:
    """Both checks on the floor with and without the drops (``grid``: the items alone)."""
    worst = compose(plan.grid, items + drops)
    return (
        cut_off(plan, grid)[0] <= cp.max_cut_off
        and cut_off(plan, worst)[0] <= cp.max_cut_off
        and not new_narrow(plan, worst).any()
        and not (drops and new_narrow(plan, grid).any())
    )


def lay_clutter(
    plan: Plan, seed: int, cp: ClutterParams, drop_radii: tuple[float, ...] = ()
) -> ClutterLayer:
    """The clutter of floor ``seed`` on ``plan``, passing both checks of this module's
    docstring.

    Args:
        plan: the prepared plan (a generated structure or a user's map).
        seed: the layout seed; the draws come from ``layer_rng(seed, CLUTTER_TAG, attempt)``.
        cp: the layer's parameters, checked with :meth:`ClutterParams.check`.
        drop_radii: one disc of each radius is placed for material dropped mid-episode
            (counted as clutter by the checks, left out of the layer's grid).
    """
    for attempt in range(MAX_ATTEMPTS):
        rng = layer_rng(seed, CLUTTER_TAG, attempt)
        items, drops, worst_ok = _repair(plan, cp, *_draw_items(rng, plan, cp, drop_radii))
        grid = compose(plan.grid, items)
        if worst_ok is None:
            ok = _passes(plan, cp, items, drops, grid)
        elif worst_ok and drops:  # the floor with the drops passed: check it without them
            ok = cut_off(plan, grid)[0] <= cp.max_cut_off and not new_narrow(plan, grid).any()
        else:  # without drops the repair checked this very floor
            ok = worst_ok
        if ok:
            return ClutterLayer(grid, items, drops, attempt)
    return ClutterLayer(plan.grid, [], [], MAX_ATTEMPTS)
