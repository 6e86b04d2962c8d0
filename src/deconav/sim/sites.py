"""Procedural construction floors, the structural layer: outer walls, rooms, doors, corridors
and columns on a structural grid (issue 23). The clutter and moving layers are in
:mod:`deconav.sim.clutter` and :mod:`deconav.sim.crowd`; :func:`generate_site` puts them together.

Everything is drawn in whole cells of the map, so a 0.9 m door is exactly 0.9 m of free cells
(at 0.05 m resolution: door widths are multiples of the resolution). The floor's interior is
``[-W/2, W/2] x [-H/2, H/2]``, the outer wall outside it.

A floor is a function of its seed alone: every random draw comes from a generator made from
``SeedSequence([seed, tag])`` for the layer, never from a shared stream, so the same seed gives
the bitwise same floor whatever was drawn before (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import ndimage

from deconav.errors import ConfigError
from deconav.sim.grid import OccupancyGrid

#: Tags that keep the layers' random streams apart (and apart from the simulator's, which
#: seeds from ``SeedSequence(seed)`` itself).
STRUCTURE_TAG, CLUTTER_TAG, CROWD_TAG = 0x5173_0001, 0x5173_0002, 0x5173_0003

MAX_SIDE = 40.0
"""Largest floor side accepted (m): bounds the grid before anything is allocated."""


def layer_rng(seed: int, tag: int, attempt: int = 0) -> np.random.Generator:
    """The generator of one layer of floor ``seed`` (``attempt`` for redraws)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), tag, int(attempt)]))


@dataclass
class FloorParams:
    """The structural layer of a generated floor (YAML: the ``map:`` section with
    ``generator: site``). Lengths in metres; ``(low, high)`` pairs are drawn uniformly per floor.

    Args:
        size: range of each side of the floor's interior (drawn separately for x and y).
        resolution: cell size of the map.
        outer_wall: thickness of the outer wall (closed: it has no openings).
        partition: thickness of the partitions between rooms.
        room_min: no room side is shorter than this.
        room_max: a region with a side longer than this is always split into rooms.
        split_prob: chance of splitting a region that could be split but need not be.
        door_width: range of door openings; every partition has one door.
        corridor_prob: chance that the floor has a corridor along its long axis.
        corridor_width: range of the corridor's width.
        column_prob: chance that the floor has columns.
        column_spacing: range of the structural grid's spacing (drawn per axis).
        column_size: range of a column's side (square columns).

    The narrowest passage is the clutter's parameter (:class:`~deconav.sim.clutter.ClutterParams`)
    and the structure keeps it too: doors and corridors are no narrower, columns stand in a wall
    or that far from everything.
    """

    size: tuple[float, float] = (4.0, 12.0)
    resolution: float = 0.05
    outer_wall: float = 0.2
    partition: float = 0.1
    room_min: float = 2.0
    room_max: float = 5.0
    split_prob: float = 0.5
    door_width: tuple[float, float] = (0.8, 1.2)
    corridor_prob: float = 0.4
    corridor_width: tuple[float, float] = (1.2, 1.6)
    column_prob: float = 0.6
    column_spacing: tuple[float, float] = (3.0, 6.0)
    column_size: tuple[float, float] = (0.3, 0.4)

    def check(
        self, source: str | None, robot_radius: float, narrowest: float, section: str = "map"
    ) -> None:
        """Raise :class:`ConfigError` naming ``source`` and the field for a floor that cannot
        be drawn, or could not be driven by a robot of ``robot_radius`` with passages of at
        least ``narrowest`` m."""
        _check_ranges(self, source, section, ("split_prob", "corridor_prob", "column_prob"))
        f = f"{section}."
        jamb = 2 * self.resolution
        if self.size[1] > MAX_SIDE:
            raise ConfigError(source, f + "size", f"at most {MAX_SIDE} m a side")
        if self.resolution > 0.2:
            raise ConfigError(source, f + "resolution", "at most 0.2 m")
        if self.door_width[1] + 2 * jamb > self.room_min:
            raise ConfigError(
                source, f + "door_width",
                f"a {self.door_width[1]} m door does not fit in a room of room_min "
                f"{self.room_min} m (with {jamb:g} m jambs)",
            )  # fmt: skip
        if self.size[0] < self.room_min:
            raise ConfigError(source, f + "size", f"smaller than room_min {self.room_min} m")
        if self.room_max < 2 * self.room_min + self.partition:
            raise ConfigError(source, f + "room_max", "must be at least 2 room_min + partition")
        if self.door_width[0] < 2 * robot_radius + 2 * self.resolution:
            raise ConfigError(
                source, f + "door_width",
                f"a {self.door_width[0]} m door is too narrow for the robot "
                f"(collision radius {robot_radius} m)",
            )  # fmt: skip
        if narrowest > self.door_width[0]:
            raise ConfigError(
                source, f + "door_width",
                f"doors from {self.door_width[0]} m are narrower than the narrowest passage "
                f"({narrowest} m, clutter.narrowest_passage)",
            )  # fmt: skip
        if self.corridor_width[0] < narrowest:
            raise ConfigError(source, f + "corridor_width", "narrower than narrowest_passage")
        for name in ("split_prob", "corridor_prob", "column_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(source, f + name, "a probability: need 0 <= value <= 1")


def _check_ranges(params, source: str | None, section: str, zero_ok: tuple[str, ...] = ()) -> None:
    """Every number positive (those named in ``zero_ok``: non-negative), every range
    ``low <= high``."""
    for fl in fields(params):
        v = getattr(params, fl.name)
        where = f"{section}.{fl.name}"
        values = v if isinstance(v, tuple) else (v,)
        if isinstance(v, tuple) and (len(v) != 2 or v[0] > v[1]):
            raise ConfigError(source, where, f"expected [low, high] with low <= high, got {v!r}")
        for x in values:
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise ConfigError(source, where, f"expected a finite number, got {x!r}")
            if x < 0 or (x == 0 and fl.name not in zero_ok):
                raise ConfigError(source, where, f"must be positive, got {x!r}")


@dataclass
class Door:
    """A door opening: in the wall along ``axis`` (``"x"``: a horizontal wall at ``y = at``),
    free from ``lo`` to ``hi`` along that axis (metres)."""

    axis: str
    at: float
    lo: float
    hi: float

    @property
    def width(self) -> float:
        return self.hi - self.lo


@dataclass
class Structure:
    """The structural layer: what the building plan shows (the robot's known map)."""

    grid: OccupancyGrid
    rooms: list[tuple[float, float, float, float]]
    """Rooms (and the corridor) as ``(xmin, ymin, xmax, ymax)`` of their free interior."""
    doors: list[Door]
    columns: list[tuple[float, float, float]]
    """Columns as ``(x, y, side)``: the centre and the side of a square column."""
    column_grid: tuple[float, float, float, float] | None
    """The structural grid ``(x0, y0, dx, dy)``: columns stand at ``(x0 + i dx, y0 + j dy)``."""
    interior: tuple[float, float, float, float]
    """The free interior inside the outer wall, ``(xmin, ymin, xmax, ymax)``."""
    corridor: tuple[float, float, float, float] | None = None

    def shapes(self) -> list[dict]:
        """The walls and columns as scenario shapes (``map.shapes``), rectangles whose
        rasterisation is :attr:`grid`."""
        return occupancy_shapes(self.grid)


# --------------------------------------------------------------------------------------------
# Drawing the structure, in whole cells


@dataclass
class _Region:
    c0: int
    r0: int
    c1: int
    r1: int
    # Door spans on the region's boundary, as forbidden spans for walls that would meet it:
    # "c" spans (columns) block vertical walls, "r" spans block horizontal ones.
    forbid_c: list[tuple[int, int]] = field(default_factory=list)
    forbid_r: list[tuple[int, int]] = field(default_factory=list)


class _Builder:
    """State of one structure draw: the occupancy in cells, the doors and the rooms."""

    def __init__(self, rng: np.random.Generator, p: FloorParams, narrowest: float):
        self.rng, self.p, self.narrowest = rng, p, narrowest
        res = p.resolution
        self.cells = lambda m: max(1, int(round(m / res)))
        self.t_out = self.cells(p.outer_wall)
        self.t_part = self.cells(p.partition)
        self.min_room = self.cells(p.room_min)
        self.max_room = self.cells(p.room_max)
        self.jamb = 2
        self.margin = self.cells(narrowest) + self.t_part
        w = self.cells(rng.uniform(*p.size))
        h = self.cells(rng.uniform(*p.size))
        t = self.t_out
        self.occ = np.zeros((h + 2 * t, w + 2 * t), dtype=bool)
        self.occ[:t] = self.occ[-t:] = True
        self.occ[:, :t] = self.occ[:, -t:] = True
        self.origin = (-(w / 2 + t) * res, -(h / 2 + t) * res)
        self.doors_cells: list[tuple[str, int, int, int, int]] = []  # axis, at0, at1, lo, hi
        self.rooms: list[_Region] = []
        self.corridor: _Region | None = None
        self.shapes: list[dict] = []
        self.interior = _Region(t, t, t + w, t + h)

    def door_width(self) -> int:
        """A door width in whole cells within ``door_width``."""
        lo, hi = (x / self.p.resolution for x in self.p.door_width)
        first, last = math.ceil(lo - 1e-9), math.floor(hi + 1e-9)
        return int(self.rng.integers(first, max(first, last) + 1))

    def wall(self, vertical: bool, at: int, lo: int, hi: int) -> tuple[int, int]:
        """A partition at cells ``[at, at + t_part)`` across ``[lo, hi)`` with one door; returns
        the door's span."""
        dw = self.door_width()
        d = int(self.rng.integers(lo + self.jamb, hi - self.jamb - dw + 1))
        a0, a1 = at, at + self.t_part
        if vertical:
            self.occ[lo:hi, a0:a1] = True
            self.occ[d : d + dw, a0:a1] = False
        else:
            self.occ[a0:a1, lo:hi] = True
            self.occ[a0:a1, d : d + dw] = False
        self.doors_cells.append(("y" if vertical else "x", a0, a1, d, d + dw))
        return d, d + dw

    def split_at(self, lo: int, hi: int, forbid: list[tuple[int, int]]) -> int | None:
        """A wall position in ``[lo + min_room, hi - min_room - t_part]`` clear of ``forbid``."""
        a, b = lo + self.min_room, hi - self.min_room - self.t_part
        if b < a:
            return None
        for _ in range(20):
            s = int(self.rng.integers(a, b + 1))
            if all(
                s + self.t_part + self.margin <= f0 or s - self.margin >= f1 for f0, f1 in forbid
            ):
                return s
        return None

    def split(self, reg: _Region) -> None:
        """Split ``reg`` into rooms, recursively (binary space partition)."""
        w, h = reg.c1 - reg.c0, reg.r1 - reg.r0
        big = max(w, h) > self.max_room
        if not big and self.rng.random() >= self.p.split_prob:
            self.rooms.append(reg)
            return
        vertical = w > h if w != h else bool(self.rng.random() < 0.5)
        for vert in (vertical, not vertical):
            lo, hi = (reg.c0, reg.c1) if vert else (reg.r0, reg.r1)
            s = self.split_at(lo, hi, reg.forbid_c if vert else reg.forbid_r)
            if s is None:
                continue
            a, b = self.wall(vert, s, *((reg.r0, reg.r1) if vert else (reg.c0, reg.c1)))
            self.split(self.child(reg, vert, None, s, (a, b)))
            self.split(self.child(reg, vert, s + self.t_part, None, (a, b)))
            return
        self.rooms.append(reg)

    @staticmethod
    def child(reg: _Region, vert: bool, end: int | None, start: int | None, door) -> _Region:
        """The part of ``reg`` before (``end``) or after (``start``) a new wall with ``door``."""
        c0, r0, c1, r1 = reg.c0, reg.r0, reg.c1, reg.r1
        if vert:
            c1, c0 = end if end is not None else c1, start if start is not None else c0
        else:
            r1, r0 = end if end is not None else r1, start if start is not None else r0
        sub = _Region(c0, r0, c1, r1)
        # Walls meeting this region's boundary must keep off its doors: the new door blocks
        # walls perpendicular to the new wall, inherited doors those they already blocked.
        sub.forbid_c = [f for f in reg.forbid_c if f[1] > c0 and f[0] < c1]
        sub.forbid_r = [f for f in reg.forbid_r if f[1] > r0 and f[0] < r1]
        (sub.forbid_r if vert else sub.forbid_c).append(door)
        return sub

    def corridor_split(self) -> list[_Region]:
        """With ``corridor_prob``: a corridor along the long axis, rooms on one or both sides.
        Returns the regions left to split."""
        reg, p = self.interior, self.p
        if self.rng.random() >= p.corridor_prob:
            return [reg]
        w, h = reg.c1 - reg.c0, reg.r1 - reg.r0
        along_x = w >= h  # the corridor runs along x: its walls are horizontal
        span = h if along_x else w
        cw = self.cells(self.rng.uniform(*p.corridor_width))
        lo = reg.r0 if along_x else reg.c0
        room_side = self.min_room + self.t_part
        if span < cw + room_side:
            return [reg]
        # One side (corridor on an outer wall) or both, as room allows.
        both = span >= cw + 2 * room_side and self.rng.random() < 0.7
        start = (
            int(self.rng.integers(lo + room_side, lo + span - cw - room_side + 1))
            if both
            else (lo if self.rng.random() < 0.5 else lo + span - cw)
        )
        end = start + cw
        out = []
        cross = (reg.c0, reg.c1) if along_x else (reg.r0, reg.r1)
        vert = not along_x
        if start > lo:
            door = self.wall(vert, start - self.t_part, *cross)
            out.append(self.child(reg, vert, start - self.t_part, None, door))
        if end < lo + span:
            door = self.wall(vert, end, *cross)
            out.append(self.child(reg, vert, None, end + self.t_part, door))
        c = self.child(reg, vert, end, start, (0, 0))
        self.corridor = c
        self.rooms.append(c)
        return out

    def columns(self) -> tuple[list[tuple[int, int, int]], tuple[int, int, int, int] | None]:
        """Columns on a structural grid: embedded in a wall (clear of doors) or free-standing
        at least ``narrowest_passage`` from everything; others are left out."""
        p = self.p
        if self.rng.random() >= p.column_prob:
            return [], None
        reg = self.interior
        dx = self.cells(self.rng.uniform(*p.column_spacing))
        dy = self.cells(self.rng.uniform(*p.column_spacing))
        side = self.cells(self.rng.uniform(*p.column_size))
        res = p.resolution
        free_dist = ndimage.distance_transform_edt(~self.occ) * res
        doors = np.zeros_like(self.occ)
        for axis, a0, a1, lo, hi in self.doors_cells:
            if axis == "y":
                doors[lo:hi, a0:a1] = True
            else:
                doors[a0:a1, lo:hi] = True
        door_dist = ndimage.distance_transform_edt(~doors) * res
        need = self.narrowest + 2 * res
        placed = []
        for cx in range(reg.c0 + dx, reg.c1 - side // 2, dx):
            for cy in range(reg.r0 + dy, reg.r1 - side // 2, dy):
                c0, r0 = cx - side // 2, cy - side // 2
                foot = (slice(r0, r0 + side), slice(c0, c0 + side))
                embedded = self.occ[foot].any()
                if (
                    embedded
                    and door_dist[foot].min() >= need
                    or not embedded
                    and free_dist[foot].min() >= need
                ):
                    placed.append((cx, cy, side))
        for cx, cy, s in placed:
            self.occ[cy - s // 2 : cy - s // 2 + s, cx - s // 2 : cx - s // 2 + s] = True
        return placed, (reg.c0, reg.r0, dx, dy)


def draw_structure(seed: int, p: FloorParams, narrowest: float, attempt: int = 0) -> Structure:
    """The structural layer of floor ``seed`` (parameters checked by :meth:`FloorParams.check`)
    with passages of at least ``narrowest`` m."""
    b = _Builder(layer_rng(seed, STRUCTURE_TAG, attempt), p, narrowest)
    for reg in b.corridor_split():
        b.split(reg)
    cols, lattice = b.columns()
    res = p.resolution
    ox, oy = b.origin

    def x(c: float) -> float:
        return ox + c * res

    def y(r: float) -> float:
        return oy + r * res

    rooms = [(x(g.c0), y(g.r0), x(g.c1), y(g.r1)) for g in b.rooms]
    doors = [
        Door(axis, (x if axis == "y" else y)((a0 + a1) / 2), (y if axis == "y" else x)(lo),
             (y if axis == "y" else x)(hi))
        for axis, a0, a1, lo, hi in b.doors_cells
    ]  # fmt: skip
    columns = [(x(cx), y(cy), s * res) for cx, cy, s in cols]
    grid_xy = (
        None
        if lattice is None
        else (x(lattice[0]), y(lattice[1]), lattice[2] * res, lattice[3] * res)
    )
    inner = b.interior
    corridor = None if b.corridor is None else rooms[b.rooms.index(b.corridor)]
    grid = OccupancyGrid(b.occ, res, b.origin)
    return Structure(
        grid=grid, rooms=rooms, doors=doors, columns=columns, column_grid=grid_xy,
        interior=(x(inner.c0), y(inner.r0), x(inner.c1), y(inner.r1)),
        corridor=corridor,
    )  # fmt: skip


def occupancy_shapes(grid: OccupancyGrid) -> list[dict]:
    """Axis-aligned rectangles (scenario shapes) whose rasterisation is ``grid``: runs of
    occupied cells per row, merged down the rows where they repeat."""
    occ, res = grid.occupied, grid.resolution
    ox, oy = grid.origin
    shapes: list[dict] = []
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row

    def close(c0: int, c1: int, r0: int, r1: int) -> None:
        shapes.append({
            "type": "rectangle",
            "center": [round(ox + (c0 + c1) / 2 * res, 6), round(oy + (r0 + r1) / 2 * res, 6)],
            "size": [round((c1 - c0) * res, 6), round((r1 - r0) * res, 6)],
        })  # fmt: skip

    for r in range(occ.shape[0] + 1):
        row = occ[r] if r < occ.shape[0] else np.zeros(occ.shape[1], bool)
        edges = np.flatnonzero(np.diff(np.r_[False, row, False].astype(np.int8)))
        runs = set(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))
        for run in list(open_runs):
            if run not in runs:
                close(run[0], run[1], open_runs.pop(run), r)
        for run in runs:
            open_runs.setdefault(run, r)
    return shapes
