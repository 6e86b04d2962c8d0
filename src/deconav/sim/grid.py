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
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import ndimage

from deconav.errors import ConfigError, DecoNavError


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
                centre_dist = ndimage.distance_transform_edt(~self.occupied) * self.resolution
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


def _positive(value: Any, source: str | None, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(source, name, f"expected a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(source, name, f"expected a positive number, got {value!r}")
    return v


def _inside_polygon(grid: OccupancyGrid, corners: np.ndarray) -> np.ndarray:
    from matplotlib.path import Path as MplPath  # lazy: keeps `import deconav.sim` fast

    X, Y = grid.cell_centers()
    return MplPath(corners).contains_points(np.c_[X.ravel(), Y.ravel()]).reshape(X.shape)


def region_mask(grid: OccupancyGrid, region: tuple) -> np.ndarray:
    """Cells whose centre lies in a start/goal region: a rectangle ``(xmin, ymin, xmax, ymax)``
    (edges included) or a polygon ``((x, y), ...)`` such as a room's outline."""
    if len(region) and np.ndim(region[0]) == 1:
        return _inside_polygon(grid, np.asarray(region, dtype=float))
    x0, y0, x1, y1 = region
    X, Y = grid.cell_centers()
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
    if not isinstance(shape, Mapping):
        raise ConfigError(source, where, f"expected a mapping with a 'type', got {shape!r}")
    X, Y = grid.cell_centers()
    half_cell = 0.5 * grid.resolution
    kind = shape.get("type")
    if kind == "rectangle":
        center = _vec(shape.get("center"), 2, source, f"{where}.center")
        size = _vec(shape.get("size"), 2, source, f"{where}.size")
        if np.any(size <= 0):
            raise ConfigError(source, f"{where}.size", f"sides must be positive, got {list(size)}")
        size = np.maximum(size, grid.resolution)
        angle = math.radians(float(shape.get("angle", 0.0)))
        return _inside_polygon(grid, _rectangle_corners(center, size, angle))
    if kind == "circle":
        center = _vec(shape.get("center"), 2, source, f"{where}.center")
        radius = max(_positive(shape.get("radius"), source, f"{where}.radius"), half_cell)
        return np.hypot(X - center[0], Y - center[1]) <= radius
    if kind == "polygon":
        pts = shape.get("points")
        try:
            poly = np.asarray(pts, dtype=float)
        except (TypeError, ValueError):
            poly = np.empty((0,))
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all():
            raise ConfigError(source, f"{where}.points", "expected at least 3 [x, y] points")
        return _inside_polygon(grid, poly)
    if kind == "segment":
        a = _vec(shape.get("start"), 2, source, f"{where}.start")
        b = _vec(shape.get("end"), 2, source, f"{where}.end")
        thickness = _positive(shape.get("thickness", 0.1), source, f"{where}.thickness")
        # At least 0.75 cell half-width: a thin wall at any angle rasterises 4-connected.
        return _segment_distance(X, Y, a, b) <= max(0.5 * thickness, 0.75 * grid.resolution)
    raise ConfigError(
        source,
        f"{where}.type",
        f"unknown shape {kind!r}; use rectangle, circle, polygon or segment",
    )


def rasterize(
    bounds: tuple[float, float, float, float],
    resolution: float,
    shapes: Iterable[Mapping[str, Any]],
    source: str | None = None,
    where: str = "map.shapes",
) -> OccupancyGrid:
    """An occupancy grid covering ``bounds = (xmin, ymin, xmax, ymax)`` with ``shapes`` filled in."""
    xmin, ymin, xmax, ymax = bounds
    cols = int(round((xmax - xmin) / resolution))
    rows = int(round((ymax - ymin) / resolution))
    grid = OccupancyGrid(np.zeros((rows, cols), dtype=bool), resolution, (xmin, ymin))
    occ = grid.occupied.copy()
    for i, shape in enumerate(shapes):
        occ |= shape_mask(grid, shape, source, f"{where}[{i}]")
    return OccupancyGrid(occ, resolution, (xmin, ymin))


# --------------------------------------------------------------------------------------------
# ROS map_server files


def load_map_server(path: str | Path) -> OccupancyGrid:
    """Read a ROS map_server map: a YAML file naming a PGM/PNG image.

    Honours ``resolution``, ``origin`` (yaw must be 0), ``negate``, ``occupied_thresh`` and
    ``free_thresh``; unknown cells become occupied. Raises :class:`ConfigError` naming the file
    and field for anything malformed.
    """
    path = Path(path)
    try:
        meta = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise DecoNavError(f"{path}: map file not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, None, f"not valid YAML ({_yaml_problem(exc)})") from None
    if not isinstance(meta, Mapping):
        raise ConfigError(path, None, "expected a map_server mapping with 'image' and 'resolution'")
    if "image" not in meta:
        raise ConfigError(path, "image", "missing; name the PGM/PNG file of the map")
    resolution = _positive(meta.get("resolution"), str(path), "resolution")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) not in (2, 3):
        raise ConfigError(path, "origin", f"expected [x, y, yaw], got {origin!r}")
    ox, oy, yaw = _vec([*origin, 0.0][:3], 3, str(path), "origin")
    if abs(yaw) > 1e-9:
        raise ConfigError(path, "origin", "rotated maps (yaw != 0) are not supported")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise ConfigError(path, "negate", f"expected 0 or 1, got {negate!r}")
    occ_t = _unit(meta.get("occupied_thresh", 0.65), path, "occupied_thresh")
    free_t = _unit(meta.get("free_thresh", 0.196), path, "free_thresh")
    if not 0 <= free_t <= occ_t <= 1:
        raise ConfigError(path, "free_thresh", "need 0 <= free_thresh <= occupied_thresh <= 1")
    image_path = (path.parent / str(meta["image"])).resolve()
    pixels = _read_gray(image_path, path)
    p = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    occupied = ~(p < free_t)  # occupied or unknown
    return OccupancyGrid(np.flipud(occupied), resolution, (float(ox), float(oy)))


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


def _read_gray(image_path: Path, yaml_path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(image_path) as img:
            img.load()
            gray = np.asarray(img.convert("L"), dtype=np.float64)
    except FileNotFoundError:
        raise ConfigError(yaml_path, "image", f"image file {image_path} not found") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, EOFError) as exc:
        # Pillow reports corrupt headers and truncated data with any of these.
        raise ConfigError(
            yaml_path, "image", f"cannot read image {image_path}: {exc.__class__.__name__}: {exc}"
        ) from None
    if gray.ndim != 2 or min(gray.shape) < 2:
        raise ConfigError(yaml_path, "image", f"image {image_path} is smaller than 2x2 pixels")
    return gray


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


def _yaml_problem(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return problem
