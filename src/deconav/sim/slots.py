"""The static arrays of a batch's maps: one slot per layout, padded into stacks.

A :class:`~deconav.sim.BatchSim` steps every environment on the map of its slot: one slot
shared by all on a fixed scenario, or a slot per environment on a construction site, where each
environment drives its own floor (issue 23, docs/sites.md). :func:`prepare_layout` turns a
world into what the kernels read (:class:`LayoutArrays`: lidar fields, edge index, start / goal /
disc candidate cells, disc specs); :class:`SlotStacks` holds many of them in arrays padded to
the largest, and grows them when a larger layout arrives. Padding is occupied space (clearance
0, march step 0) and every framed map's outer ring is occupied, so a lookup near a small map's
edge reads what it reads in a stack of its own size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deconav.sim import kernels
from deconav.sim.edges import MAX_EDGES_PER_TILE, EdgeIndex, boundary_edges, tile_index
from deconav.sim.grid import OccupancyGrid, close_diagonal_gaps
from deconav.sim.placement import placement
from deconav.sim.world import MOTIONS, WorldSpec

LIDAR_METHODS = ("auto", "edges", "march")

#: Disc spec arrays, per disc of a layout (``[m]``, ``disc_wp`` ``[m, k, 2]``), as the kernels
#: read them per environment (``[i, m]``).
DISC_SPECS = (
    "disc_kind", "disc_radius", "disc_speed_lo", "disc_speed_hi", "disc_turn_std",
    "disc_appear_lo", "disc_appear_hi", "disc_wp", "disc_wp_count",
)  # fmt: skip


def lidar_maps(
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


@dataclass(frozen=True)
class LayoutArrays:
    """One world's static arrays, as the kernels read them."""

    world: WorldSpec
    clear: np.ndarray
    """Clearance (m, float32) of the framed grid: the collision check's field."""
    march: np.ndarray
    """Safe march steps of the framed grid (the lidar's fallback, and its inside-a-wall test)."""
    edges: EdgeIndex
    """Boundary edges per tile (empty: the lidar marches)."""
    origin: np.ndarray
    """``(x, y)`` of the framed grid's corner."""
    cands: np.ndarray
    """``(C, 2)`` candidate cell centres: starts, goals and disc places, rows ``cand_range``."""
    cand_range: np.ndarray
    """``(3, 2)``: rows ``[lo, hi)`` of ``cands`` for starts, goals and discs (equal sets share
    rows)."""
    reachable: np.ndarray
    """The map's drivable cells connected to its largest free part (grid shape)."""
    discs: dict[str, np.ndarray]
    """:data:`DISC_SPECS` per disc: ``[m]`` (``disc_wp`` ``[m, k, 2]``)."""

    @property
    def num_discs(self) -> int:
        return len(self.discs["disc_kind"])


def prepare_layout(world: WorldSpec, lidar_method: str = "auto") -> LayoutArrays:
    """What a batch needs of ``world`` to step on it (the checks of
    :func:`~deconav.sim.placement.placement` included: an impossible world is refused here;
    starts with no goal ``min_goal_distance`` away are left out, as on a small generated floor:
    the scenario loader refuses a fixed world that has any)."""
    framed = world.grid.framed()
    march, edges = lidar_maps(framed, world.lidar.range_max, lidar_method)
    p = placement(world, far_starts_only=True)
    kinds = (p.start, p.goal, p.disc)
    sets: list[np.ndarray] = []
    cand_range = np.zeros((3, 2), dtype=np.int64)
    offset = 0
    for kind, cells in enumerate(kinds):
        same = [k for k in range(kind) if np.array_equal(kinds[k], cells)]
        if same:  # equal sets (no regions: starts and goals) share their rows
            cand_range[kind] = cand_range[same[0]]
            continue
        cand_range[kind] = offset, offset + len(cells)
        sets.append(cells)
        offset += len(cells)
    cands = np.ascontiguousarray(np.concatenate(sets), dtype=np.float64)
    return LayoutArrays(
        world, framed.clearance, march, edges, np.asarray(framed.origin, dtype=np.float64),
        cands, cand_range, p.reachable, _disc_specs(world),
    )  # fmt: skip


def _disc_specs(world: WorldSpec) -> dict[str, np.ndarray]:
    specs = [d for d in world.discs for _ in range(d.count)]
    w = max((len(d.waypoints) for d in specs), default=1) or 1
    wp = np.zeros((len(specs), w, 2))
    wp_count = np.ones(len(specs), dtype=np.int64)
    for j, d in enumerate(specs):
        if d.waypoints:
            wp[j, : len(d.waypoints)] = d.waypoints
            wp_count[j] = len(d.waypoints)
    return {
        "disc_kind": np.array([MOTIONS.index(d.motion) for d in specs], dtype=np.int64),
        "disc_radius": np.array([d.radius for d in specs], dtype=np.float64),
        "disc_speed_lo": np.array([d.speed[0] for d in specs], dtype=np.float64),
        "disc_speed_hi": np.array([d.speed[1] for d in specs], dtype=np.float64),
        "disc_turn_std": np.array([d.turn_std for d in specs], dtype=np.float64),
        "disc_appear_lo": np.array([d.appear[0] if d.appear else -1 for d in specs], np.int64),
        "disc_appear_hi": np.array([d.appear[1] if d.appear else -1 for d in specs], np.int64),
        "disc_wp": wp,
        "disc_wp_count": wp_count,
    }


def _sizes(layout: LayoutArrays) -> dict[str, tuple[int, ...]]:
    """The shape of one slot of each growing stack that ``layout`` needs."""
    e = layout.edges
    return {
        "clear": layout.clear.shape,
        "march": layout.march.shape,
        "tile_edges": (4, e.tile_edges.shape[1]),
        "tile_split": (len(e.split),),
        "tile_start": (len(e.start),),
        "cands": (len(layout.cands), 2),
    }


def _grown(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` copied into the corner of a zero array of at least ``shape`` (a quarter more where
    it grows, so that a stream of slightly larger layouts reallocates rarely)."""
    if all(s <= c for s, c in zip(shape, a.shape, strict=True)):
        return a
    new = tuple(
        c if s <= c else max(s, math.ceil(1.25 * c)) for s, c in zip(shape, a.shape, strict=True)
    )
    out = np.zeros(new, dtype=a.dtype)
    out[tuple(slice(0, c) for c in a.shape)] = a
    return out


class SlotStacks:
    """The static maps of ``slots`` layouts in padded stacks, slot ``s`` at index ``s`` of each.

    Attributes (the kernels' arguments of the same role): ``clear`` and ``march``
    ``(S, H, W)``, ``tile_edges`` ``(S, 4, E)``, ``tile_split`` ``(S, T)``, ``tile_start``
    ``(S, T + 1)``, ``tile_geom`` ``(S, 5)``, ``origin`` ``(S, 2)``, ``cands`` ``(S, C, 2)``,
    ``cand_range`` ``(S, 3, 2)``; and ``layouts``, the :class:`LayoutArrays` in each slot.
    """

    def __init__(self, first: LayoutArrays, slots: int, fit: Sequence[LayoutArrays] = ()):
        """``slots`` slots holding ``first``, sized for ``fit`` too (layouts about to be written:
        then no stack grows, and copies itself, while they are); ``fit`` of ``slots`` layouts
        (``fit[0]`` is ``first``): slot ``s`` holds ``fit[s]``."""
        self.layouts: list[LayoutArrays] = [first] * slots
        sizes = [_sizes(lay) for lay in (first, *fit)]
        size = {k: tuple(np.max([z[k] for z in sizes], axis=0).tolist()) for k in sizes[0]}
        self.clear = np.zeros((slots, *size["clear"]), dtype=np.float32)
        self.march = np.zeros((slots, *size["march"]), dtype=first.march.dtype)
        self.tile_edges = np.zeros((slots, 4, max(1, size["tile_edges"][1])))
        self.tile_split = np.zeros((slots, max(1, size["tile_split"][0])), dtype=np.int64)
        self.tile_start = np.zeros((slots, max(2, size["tile_start"][0])), dtype=np.int64)
        self.tile_geom = np.zeros((slots, 5))
        self.origin = np.zeros((slots, 2))
        self.cands = np.zeros((slots, max(1, size["cands"][0]), 2))
        self.cand_range = np.zeros((slots, 3, 2), dtype=np.int64)
        each = fit if len(fit) == slots else [first] * slots
        for s in range(slots):
            self.write(s, each[s])

    @property
    def num_slots(self) -> int:
        return len(self.layouts)

    def write(self, slot: int, layout: LayoutArrays) -> bool:
        """Put ``layout`` into ``slot``. Returns whether a stack had to grow (its arrays were
        replaced: a kernel's argument tuple must be rebuilt)."""
        e = layout.edges
        need = {k: (self.num_slots, *v) for k, v in _sizes(layout).items()}
        grew = False
        for name, shape in need.items():
            old = getattr(self, name)
            new = _grown(old, shape)
            if new is not old:
                setattr(self, name, new)
                grew = True
        h, w = layout.clear.shape
        for stack, field in ((self.clear, layout.clear), (self.march, layout.march)):
            stack[slot] = 0.0
            stack[slot, :h, :w] = field
        ne, nt = e.tile_edges.shape[1], len(e.split)
        self.tile_edges[slot, :, :ne] = e.tile_edges
        self.tile_split[slot, :nt] = e.split
        self.tile_start[slot, : nt + 1] = e.start
        self.tile_geom[slot] = e.geometry
        self.origin[slot] = layout.origin
        self.cands[slot, : len(layout.cands)] = layout.cands
        self.cand_range[slot] = layout.cand_range
        self.layouts[slot] = layout
        return grew
