"""Static maps: an occupancy grid in the ROS map_server convention and its distance field.

Cell ``(row, col)`` of :attr:`OccupancyGrid.occupied` covers
``x in [ox + col*res, ox + (col+1)*res)`` and ``y in [oy + row*res, oy + (row+1)*res)``: row 0 is
the *bottom* of the map, as in ROS's ``nav_msgs/OccupancyGrid``. Images in map_server files store
the top row first, so :func:`load_map_server` flips them.

Unknown cells (between ``free_thresh`` and ``occupied_thresh``) are treated as occupied: the robot
may not drive into space nobody has mapped, and a lidar beam stops there.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from deconav.errors import ConfigError
from deconav.sim.distance import feature_transform
from deconav.sim.limits import MAX_IMAGE_PIXELS, MAX_MAP_CELLS, MAX_POLYGON_TESTS, check_at_most
from deconav.yaml_io import file_name, read_mapping


@dataclass
class OccupancyGrid:
    """A boolean occupancy grid with its geometry.

    Args:
        occupied: ``(rows, cols)`` bool array, True where a cell is an obstacle (row 0 at the bottom).
        resolution: cell edge length in metres.
        origin: world ``(x, y)`` of the bottom-left corner of cell ``(0, 0)``.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    _clearance: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.occupied = np.ascontiguousarray(self.occupied, dtype=bool)
        if self.occupied.ndim != 2 or min(self.occupied.shape) < 2:
            raise ValueError(
                f"occupied must be a 2D array of at least 2x2, got {self.occupied.shape}"
            )
        if not self.resolution > 0:
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        self.origin = (float(self.origin[0]), float(self.origin[1]))

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def width(self) -> float:
        """Extent in x, metres."""
        return self.occupied.shape[1] * self.resolution

    @property
    def height(self) -> float:
        """Extent in y, metres."""
        return self.occupied.shape[0] * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres, for plotting."""
        ox, oy = self.origin
        return (ox, ox + self.width, oy, oy + self.height)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates ``(X, Y)`` of every cell centre, each of shape ``(rows, cols)``."""
        rows, cols = self.shape
        xs = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[Any, Any]:
        """Integer ``(row, col)`` of the cell holding world point ``(x, y)`` (may be off the map)."""
        col = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    @property
    def clearance(self) -> np.ndarray:
        """Distance in metres from each cell centre to the nearest obstacle boundary (0 inside).

        Computed once with an exact Euclidean distance transform: the distance between cell
        centres, less half a cell, because an obstacle cell's boundary is half a cell nearer than
        its centre. Accurate to about half a cell.
        """
        if self._clearance is None:
            if self.occupied.any():
                centre_dist = feature_transform(~self.occupied)[0] * self.resolution
                clearance = np.maximum(centre_dist - 0.5 * self.resolution, 0.0)
            else:
                clearance = np.full(self.shape, np.float32(1e6))
            clearance[self.occupied] = 0.0
            self._clearance = np.ascontiguousarray(clearance, dtype=np.float32)
        return self._clearance

    def framed(self) -> OccupancyGrid:
        """This grid with a one-cell occupied frame around it (off the map counts as occupied).

        The simulator marches lidar beams on the framed grid, so a beam always stops on the map.
        """
        occ = np.pad(self.occupied, 1, constant_values=True)
        r = self.resolution
        return OccupancyGrid(occ, r, (self.origin[0] - r, self.origin[1] - r))

    def inflated(self, radius: float) -> np.ndarray:
        """Cells whose centre lies closer than ``radius`` to an obstacle (bool, same shape)."""
        return self.clearance < radius


# --------------------------------------------------------------------------------------------
# Rasterising shapes


def _segment_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros_like(px) if denom == 0 else ((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / denom
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(px - (a[0] + t * ab[0]), py - (a[1] + t * ab[1]))


def _rectangle_corners(center: Iterable[float], size: Iterable[float], angle: float) -> np.ndarray:
    cx, cy = center
    hw, hh = 0.5 * np.asarray(size, dtype=float)
    local = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    c, s = math.cos(angle), math.sin(angle)
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def _vec(value: Any, n: int, source: str | None, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(source, name, f"expected {n} numbers, got {value!r}") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ConfigError(source, name, f"expected {n} finite numbers, got {value!r}")
    return arr


def _finite(value: Any, source: str | None, name: str) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    raise ConfigError(source, name, f"expected a finite number, got {value!r}")


def _positive(value: Any, source: str | None, name: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ConfigError(source, name, f"expected a positive number, got {value!r}")
    return float(value)


def _inside_polygon(
    X: np.ndarray, Y: np.ndarray, corners: np.ndarray, source: str | None, where: str
) -> np.ndarray:
    from matplotlib.path import Path as MplPath  # lazy: keeps `import deconav.sim` fast

    check_at_most(
        X.size * len(corners), MAX_POLYGON_TESTS, source, where,
        f"cell-corner tests ({len(corners):,} corners over {X.size:,} cells; split the polygon "
        "or coarsen the map)",
    )  # fmt: skip

    return MplPath(corners).contains_points(np.c_[X.ravel(), Y.ravel()]).reshape(X.shape)


def _window(
    grid: OccupancyGrid, lo: np.ndarray, hi: np.ndarray
) -> tuple[slice, slice, np.ndarray, np.ndarray]:
    """The rows and columns of the cells whose centres may lie in the box ``lo..hi`` (x, y), and
    those centres: a shape is tested on its own window, not on the whole map."""
    rows, cols = grid.shape
    o, r = np.asarray(grid.origin), grid.resolution
    # Clipped as floats first: a shape far off the map must not overflow the integer cast.
    c0, r0 = np.clip(np.floor((lo - o) / r) - 1, 0, [cols, rows]).astype(np.int64)
    c1, r1 = np.clip(np.ceil((hi - o) / r) + 1, 0, [cols, rows]).astype(np.int64)
    # Cell centres exactly as cell_centers() computes them, so windows change no cell.
    xs = grid.origin[0] + (np.arange(c0, c1) + 0.5) * r
    ys = grid.origin[1] + (np.arange(r0, r1) + 0.5) * r
    X, Y = np.meshgrid(xs, ys)
    return slice(r0, r1), slice(c0, c1), X, Y


def region_mask(grid: OccupancyGrid, region: tuple) -> np.ndarray:
    """Cells whose centre lies in a start/goal region: a rectangle ``(xmin, ymin, xmax, ymax)``
    (edges included) or a polygon ``((x, y), ...)`` such as a room's outline."""
    X, Y = grid.cell_centers()
    if len(region) and np.ndim(region[0]) == 1:
        return _inside_polygon(X, Y, np.asarray(region, dtype=float), None, "region")
    x0, y0, x1, y1 = region
    return (x0 <= X) & (x1 >= X) & (y0 <= Y) & (y1 >= Y)


def shape_mask(
    grid: OccupancyGrid, shape: Mapping[str, Any], source: str | None = None, where: str = "shape"
) -> np.ndarray:
    """Boolean mask of the cells whose centre lies inside one shape.

    Shapes (all lengths in metres, angles in degrees):

    - ``{type: rectangle, center: [x, y], size: [w, h], angle: 0}``
    - ``{type: circle, center: [x, y], radius: r}``
    - ``{type: polygon, points: [[x, y], ...]}``
    - ``{type: segment, start: [x, y], end: [x, y], thickness: t}`` (a wall piece)

    Thin shapes are widened to at least one cell so that a wall never has gaps.
    """
    rows, cols, inside = _shape_window_mask(grid, shape, source, where)
    mask = np.zeros(grid.shape, dtype=bool)
    mask[rows, cols] = inside
    return mask


def _shape_window_mask(
    grid: OccupancyGrid, shape: Mapping[str, Any], source: str | None, where: str
) -> tuple[slice, slice, np.ndarray]:
    """:func:`shape_mask` on the shape's window only: ``(rows, cols, mask of the window)``."""
    if not isinstance(shape, Mapping):
        raise ConfigError(source, where, f"expected a mapping with a 'type', got {shape!r}")
    half_cell = 0.5 * grid.resolution
    kind = shape.get("type")
    if kind == "rectangle":
        center = _vec(shape.get("center"), 2, source, f"{where}.center")
        size = _vec(shape.get("size"), 2, source, f"{where}.size")
        if np.any(size <= 0):
            raise ConfigError(source, f"{where}.size", f"sides must be positive, got {list(size)}")
        size = np.maximum(size, grid.resolution)
        angle = math.radians(_finite(shape.get("angle", 0.0), source, f"{where}.angle"))
        corners = _rectangle_corners(center, size, angle)
        rows, cols, X, Y = _window(grid, corners.min(0), corners.max(0))
        return rows, cols, _inside_polygon(X, Y, corners, source, where)
    if kind == "circle":
        center = _vec(shape.get("center"), 2, source, f"{where}.center")
        radius = max(_positive(shape.get("radius"), source, f"{where}.radius"), half_cell)
        rows, cols, X, Y = _window(grid, center - radius, center + radius)
        return rows, cols, np.hypot(X - center[0], Y - center[1]) <= radius
    if kind == "polygon":
        pts = shape.get("points")
        try:
            poly = np.asarray(pts, dtype=float)
        except (TypeError, ValueError):
            poly = np.empty((0,))
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all():
            raise ConfigError(source, f"{where}.points", "expected at least 3 [x, y] points")
        rows, cols, X, Y = _window(grid, poly.min(0), poly.max(0))
        return rows, cols, _inside_polygon(X, Y, poly, source, f"{where}.points")
    if kind == "segment":
        a = _vec(shape.get("start"), 2, source, f"{where}.start")
        b = _vec(shape.get("end"), 2, source, f"{where}.end")
        thickness = _positive(shape.get("thickness", 0.1), source, f"{where}.thickness")
        # At least 0.75 cell half-width: a thin wall at any angle rasterises 4-connected.
        half = max(0.5 * thickness, 0.75 * grid.resolution)
        rows, cols, X, Y = _window(grid, np.minimum(a, b) - half, np.maximum(a, b) + half)
        return rows, cols, _segment_distance(X, Y, a, b) <= half
    raise ConfigError(
        source,
        f"{where}.type",
        f"unknown shape {kind!r}; use rectangle, circle, polygon or segment",
    )


def grid_shape(
    bounds: tuple[float, float, float, float],
    resolution: float,
    source: str | Path | None = None,
    where: str = "map",
) -> tuple[int, int]:
    """``(rows, cols)`` of a grid over ``bounds`` at ``resolution``, refused before anything is
    allocated if it exceeds :data:`~deconav.sim.limits.MAX_MAP_CELLS` or is under 2 x 2."""
    xmin, ymin, xmax, ymax = bounds
    cols_f, rows_f = (xmax - xmin) / resolution, (ymax - ymin) / resolution
    if not (math.isfinite(cols_f) and math.isfinite(rows_f)):
        raise ConfigError(source, f"{where}.bounds", "bounds / resolution is not a finite size")
    cols, rows = int(round(cols_f)), int(round(rows_f))
    check_at_most(
        rows * cols, MAX_MAP_CELLS, source, f"{where}.resolution",
        f"cells ({rows:,} x {cols:,}; coarsen the resolution or shrink the bounds)",
    )  # fmt: skip
    if min(rows, cols) < 2:
        raise ConfigError(
            source, f"{where}.resolution", f"the map would be {rows} x {cols} cells, need 2 x 2"
        )
    return rows, cols


def rasterize(
    bounds: tuple[float, float, float, float],
    resolution: float,
    shapes: Iterable[Mapping[str, Any]],
    source: str | None = None,
    where: str = "map.shapes",
) -> OccupancyGrid:
    """An occupancy grid covering ``bounds = (xmin, ymin, xmax, ymax)`` with ``shapes`` filled in.

    ``where`` names the shapes' field in messages (``map.shapes``); a grid over the limit of
    :data:`~deconav.sim.limits.MAX_MAP_CELLS` is refused before it is allocated."""
    xmin, ymin, xmax, ymax = bounds
    rows, cols = grid_shape(bounds, resolution, source, where.rpartition(".")[0] or "map")
    grid = OccupancyGrid(np.zeros((rows, cols), dtype=bool), resolution, (xmin, ymin))
    occ = grid.occupied.copy()
    for i, shape in enumerate(shapes):
        r, c, inside = _shape_window_mask(grid, shape, source, f"{where}[{i}]")
        occ[r, c] |= inside
    return OccupancyGrid(occ, resolution, (xmin, ymin))


# --------------------------------------------------------------------------------------------
# ROS map_server files


MAP_SERVER_FIELDS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh",
                     "mode")  # fmt: skip
"""The fields of a ROS map_server YAML (any other is refused, as a likely typo)."""

MAP_SERVER_MODES = ("trinary", "scale", "raw")


def load_map_server(path: str | Path) -> OccupancyGrid:
    """Read a ROS map_server map: a YAML file naming a PGM/PNG image.

    Honours ``resolution``, ``origin`` (yaw must be 0), ``negate``, ``occupied_thresh``,
    ``free_thresh`` and ``mode`` as ROS 1's map_server does: in ``trinary`` and ``scale`` mode a
    pixel's occupancy is ``p = (255 - v) / 255`` (``v / 255`` with ``negate``), ``v`` the mean of
    its colour channels; in ``raw`` mode ``p = v / 100`` (``v`` after ``negate``; values above
    100 are unknown). Cells with ``p < free_thresh`` are free, all others occupied: unknown
    space (and ``scale``'s partly occupied cells) is not driven into, and ``scale``'s
    transparent pixels are unknown. Raises :class:`ConfigError` naming the file and field for
    anything malformed, and for a map with no free cell.
    """
    path = Path(path)
    meta = read_mapping(path, "map file", empty_ok=False)
    unknown = sorted(set(map(str, meta)) - set(MAP_SERVER_FIELDS))
    if unknown:
        raise ConfigError(path, unknown[0], f"unknown field; known: {', '.join(MAP_SERVER_FIELDS)}")
    if "image" not in meta:
        raise ConfigError(path, "image", "missing; name the PGM/PNG file of the map")
    file_name(meta["image"], path, "image")
    resolution = _positive(meta.get("resolution"), str(path), "resolution")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) not in (2, 3):
        raise ConfigError(path, "origin", f"expected [x, y, yaw], got {origin!r}")
    ox, oy, yaw = _vec([*origin, 0.0][:3], 3, str(path), "origin")
    if abs(yaw) > 1e-9:
        raise ConfigError(path, "origin", "rotated maps (yaw != 0) are not supported")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False) or isinstance(negate, float):
        raise ConfigError(path, "negate", f"expected 0 or 1, got {negate!r}")
    mode = meta.get("mode", "trinary")
    if mode not in MAP_SERVER_MODES:
        raise ConfigError(path, "mode", f"use one of {', '.join(MAP_SERVER_MODES)}, got {mode!r}")
    occ_t = _unit(meta.get("occupied_thresh", 0.65), path, "occupied_thresh")
    free_t = _unit(meta.get("free_thresh", 0.196), path, "free_thresh")
    if not 0 <= free_t <= occ_t <= 1:
        raise ConfigError(path, "free_thresh", "need 0 <= free_thresh <= occupied_thresh <= 1")
    image_path = (path.parent / meta["image"]).resolve()
    value, alpha = _read_gray(image_path, path)
    if negate:
        value = 255.0 - value
    # raw: the value is the occupancy in per cent; over 100 is not one (unknown).
    p = np.where(value <= 100, value / 100.0, 1.0) if mode == "raw" else (255.0 - value) / 255.0
    free = p < free_t
    if mode == "scale" and alpha is not None:
        free &= alpha > 0  # transparent: unknown
    if not free.any():
        because = "; negate: 1 reads white as occupied" if negate else ""
        raise ConfigError(
            path, "negate" if negate else "image",
            f"no pixel of {image_path.name} is free (occupancy below free_thresh {free_t} in "
            f"{mode} mode{because}): the map has no free space",
        )  # fmt: skip
    return OccupancyGrid(np.flipud(~free), resolution, (float(ox), float(oy)))


def _unit(value: Any, path: Path, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise ConfigError(path, name, f"expected a number in [0, 1], got {value!r}")
    return float(value)


def close_diagonal_gaps(occupied: np.ndarray) -> np.ndarray:
    """Fill one cell wherever two obstacle cells touch only at a corner.

    A one-pixel diagonal wall is closed to a ray only through the corners it shares; a march
    that samples the ray can step across. Filling one of the two free cells of each such corner
    makes the wall 4-connected (at most one cell thicker), so no beam passes.
    """
    o = occupied
    diag = o[:-1, :-1] & o[1:, 1:] & ~o[:-1, 1:] & ~o[1:, :-1]
    anti = o[:-1, 1:] & o[1:, :-1] & ~o[:-1, :-1] & ~o[1:, 1:]
    out = o.copy()
    out[:-1, 1:] |= diag
    out[:-1, :-1] |= anti
    return out


def _read_gray(image_path: Path, yaml_path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The mean of each pixel's colour channels (0..255, float64) and its alpha channel if any;
    an image over :data:`~deconav.sim.limits.MAX_IMAGE_PIXELS` is refused from its header."""
    from PIL import Image, UnidentifiedImageError

    def problem(text: str) -> ConfigError:
        return ConfigError(yaml_path, "image", text)

    try:
        with warnings.catch_warnings():
            # Pillow warns of big images; the size is checked here, against a lower limit.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(image_path)
        with img:
            w, h = img.size
            if w * h > MAX_IMAGE_PIXELS:
                raise problem(
                    f"image {image_path} has {w:,} x {h:,} = {w * h:,} pixels, more than the limit "
                    f"of {MAX_IMAGE_PIXELS:,} (docs/limits.md)"
                )
            img.load()
            colour = img.mode in ("RGB", "RGBA", "RGBX", "RGBa", "CMYK", "P", "PA")
            alpha = "A" in img.getbands() or img.mode == "PA"
            mode = ("RGB" if colour else "L") + ("A" if alpha else "")
            pixels = np.asarray(img.convert(mode), dtype=np.float64)
    except ConfigError:
        raise
    except FileNotFoundError:
        raise problem(f"image file {image_path} not found") from None
    except IsADirectoryError:
        raise problem(f"image {image_path} is a directory") from None
    except Image.DecompressionBombError:
        raise problem(
            f"image {image_path} has more than the limit of {MAX_IMAGE_PIXELS:,} pixels (docs/limits.md)"
        ) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, EOFError) as exc:
        # Pillow reports corrupt headers and truncated data with any of these.
        raise problem(f"cannot read image {image_path}: {exc.__class__.__name__}: {exc}") from None
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if min(pixels.shape[:2]) < 2:
        raise problem(f"image {image_path} is smaller than 2x2 pixels")
    colours = pixels[..., :-1] if alpha else pixels
    # As map_server: the plain mean of the colour channels (not Pillow's weighted luma).
    value = colours[..., 0] if colours.shape[-1] == 1 else colours.mean(axis=-1)
    return value, (pixels[..., -1] if alpha else None)


def save_map_server(
    grid: OccupancyGrid, yaml_path: str | Path, image_name: str | None = None
) -> Path:
    """Write ``grid`` as a map_server YAML + PGM pair (occupied black, free white)."""
    from PIL import Image

    yaml_path = Path(yaml_path)
    image_name = image_name or yaml_path.with_suffix(".pgm").name
    pixels = np.where(np.flipud(grid.occupied), 0, 254).astype(np.uint8)
    Image.fromarray(pixels).save(yaml_path.parent / image_name)
    meta = {
        "image": image_name,
        "resolution": float(grid.resolution),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yaml_path
