"""Scenarios: YAML files that describe a world, shipped in the package or written by users.

A scenario file has these sections (all but ``map`` optional)::

    name: my-site
    description: one line shown by `deconav scenarios`
    extends: env1-static            # start from another scenario (name or path), then override
    map:                            # either shapes rasterised onto a grid ...
      resolution: 0.025
      bounds: [xmin, ymin, xmax, ymax]
      shapes: [{type: rectangle, center: [x, y], size: [w, h], angle: 0}, ...]
    # map: {map_server: floor.yaml}  ... or a ROS map_server file (path relative to this file)
    robot: {collision_radius: 0.2, v_max: 0.22, w_max: 2.84, accel_max: .inf, alpha_max: .inf}
    lidar: {beams: 24, range_min: 0.12, range_max: 3.5, noise_std: 0.0, dropout: 0.0}
    episode: {dt: 0.2, max_steps: 500, goal_tolerance: 0.25, min_goal_distance: 1.5,
              spawn_clearance: 0.3, start_regions: [[xmin, ymin, xmax, ymax]], goal_regions: ...}
    moving_obstacles:
      - {motion: bounce|patrol|wander, radius: 0.15, speed: [0.1, 0.3], count: 1,
         waypoints: [[x, y], ...], turn_std: 1.0, appear: [first_step, last_step]}
    reward: default                 # a preset name or a mapping, see deconav.envs.reward
    rooms:                          # named places (written by `deconav import-map`)
      - {name: "0.12", long_name: Kitchen, outline: [[x, y], ...], label_at: [x, y]}

A start or goal region is a rectangle or the name of a room (its ``name`` or ``long_name``; a
name shared by several rooms means any of them): ``goal_regions: [Kitchen, [0, 0, 1, 1]]``.

A ROS map_server YAML (``image:``, ``resolution:``, ...) is accepted as a scenario too: its map,
with the default robot, lidar and episode rules.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from deconav import yaml_io
from deconav.envs.fields import fill_dataclass
from deconav.envs.reward import reward_config
from deconav.errors import ConfigError, DecoNavError
from deconav.sim.grid import OccupancyGrid, load_map_server, rasterize
from deconav.sim.limits import (
    MAX_DISCS,
    MAX_EPISODE_STEPS,
    MAX_WAYPOINTS,
    check_at_most,
)
from deconav.sim.placement import placement
from deconav.sim.world import MOTIONS, DiscSpec, EpisodeSpec, LidarSpec, RobotSpec, WorldSpec

_SECTIONS = {
    "name",
    "description",
    "extends",
    "map",
    "robot",
    "lidar",
    "episode",
    "moving_obstacles",
    "reward",
    "rooms",
    "clutter",  # the clutter and crowd layers of a site, see deconav.envs.sites
    "crowd",
}


@dataclass
class Scenario:
    """A parsed scenario: the simulator's world plus the environment's reward settings."""

    name: str
    description: str
    world: WorldSpec
    reward: Any = "default"
    source: str = ""
    raw: dict = field(default_factory=dict, repr=False)
    rooms: list[Room] = field(default_factory=list)
    site: Any = None
    """A :class:`~deconav.sim.layout.SiteRecipe` if the layout is drawn per episode seed
    (``map: {generator: site}``, ``clutter:``, ``crowd:``); then ``world`` is only a preview
    and :func:`deconav.envs.sites.episode_scenario` gives an episode's own scenario."""
    plan: OccupancyGrid | None = field(default=None, repr=False)
    """The known plan (structure only, no clutter) where it differs from ``world.grid``."""
    layout: Any = field(default=None, repr=False)
    """The :class:`~deconav.sim.layout.SiteLayout` an episode's scenario was made from."""
    drawn_from: Any = field(default=None, repr=False)
    """The site scenario an episode's scenario was drawn from (its observation scales are the
    site's: :class:`~deconav.envs.core.NavCore`)."""

    @property
    def known_plan(self) -> OccupancyGrid:
        """What the robot may know of the map: the plan without clutter."""
        return self.plan if self.plan is not None else self.world.grid


@dataclass
class Room:
    """A named place on the map, usable as a start or goal region and labelled by the renderer.

    Args:
        name: the room's short name (an IfcSpace's Name, such as ``"0.12"``).
        long_name: its descriptive name (``"Kitchen"``) or None.
        outline: the room's plan polygon, ``[(x, y), ...]`` in metres.
        label_at: where the renderer writes the name (a point inside the outline).
    """

    name: str
    long_name: str | None
    outline: list[tuple[float, float]]
    label_at: tuple[float, float]

    @property
    def label(self) -> str:
        return self.long_name or self.name


def builtin_dir() -> Path:
    return Path(str(resources.files("deconav") / "scenarios"))


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with deconav, sorted."""
    return sorted(p.stem for p in builtin_dir().glob("*.yaml"))


def resolve(name_or_path: str | Path) -> Path:
    """Path of a scenario given a built-in name or a file path; a clear error otherwise."""
    text = str(name_or_path)
    builtin = builtin_dir() / f"{text}.yaml"
    if builtin.is_file():
        return builtin
    path = Path(text).expanduser()
    if path.is_file():
        return path
    if path.is_dir():
        raise DecoNavError(f"{text}: is a directory; give a scenario YAML file or a built-in name")
    if text.endswith((".yaml", ".yml")) or "/" in text:
        raise DecoNavError(f"{text}: scenario file not found")
    raise DecoNavError(
        f"{text}: unknown scenario; built-in ones are {', '.join(builtin_names())}, "
        "or give the path of a scenario YAML"
    )


def _read_yaml(path: Path) -> dict:
    return yaml_io.read_mapping(path, "scenario file", empty_ok=False)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _load_raw(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if path.resolve() in seen:
        raise ConfigError(path, "extends", "scenarios extend each other in a loop")
    data = _read_yaml(path)
    if "image" in data and "resolution" in data and "map" not in data:
        # A bare ROS map_server file: use it as the map of a default scenario.
        return {"name": path.stem, "description": f"map_server map {path.name}",
                "map": {"map_server": str(path.resolve())}}  # fmt: skip
    unknown = set(data) - _SECTIONS
    if unknown:
        raise ConfigError(
            path, sorted(unknown)[0], f"unknown section; known: {', '.join(sorted(_SECTIONS))}"
        )
    # Paths inside the file are relative to it; make them absolute before merging.
    m = data.get("map")
    if isinstance(m, dict) and "map_server" in m:
        yaml_io.file_name(m["map_server"], path, "map.map_server")
        m["map_server"] = str((path.parent / m["map_server"]).resolve())
    if "extends" in data:
        parent = data.pop("extends")
        yaml_io.file_name(parent, path, "extends")
        parent_path = (
            resolve(parent)
            if (builtin_dir() / f"{parent}.yaml").is_file()
            else (path.parent / str(parent))
        )
        if not parent_path.is_file():
            raise ConfigError(path, "extends", f"no scenario named or at {parent!r}")
        data = _merge(_load_raw(parent_path, (*seen, path.resolve())), data)
    return data


def _number_list(value: Any, n: int | None, source: Path, where: str) -> list[float]:
    ok = isinstance(value, (list, tuple)) and (n is None or len(value) == n)
    if ok:
        ok = all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    if not ok:
        what = f"{n} numbers" if n else "a list of numbers"
        raise ConfigError(source, where, f"expected {what}, got {value!r}")
    return [float(v) for v in value]


def _regions(value: Any, source: Path, where: str, rooms: list[Room]) -> list | None:
    """Rectangles ``(xmin, ymin, xmax, ymax)`` and room outlines (tuples of points)."""
    if value is None:
        return None
    if not isinstance(value, list) or not value:
        raise ConfigError(
            source, where, "expected a list of [xmin, ymin, xmax, ymax] rectangles or room names"
        )
    out: list = []
    for i, r in enumerate(value):
        if isinstance(r, str):
            matches = [tuple(room.outline) for room in rooms if r in (room.name, room.long_name)]
            if not matches:
                known = ", ".join(sorted({room.label for room in rooms})) or "none"
                raise ConfigError(source, f"{where}[{i}]", f"no room named {r!r}; rooms: {known}")
            out.extend(matches)
            continue
        x0, y0, x1, y1 = _number_list(r, 4, source, f"{where}[{i}]")
        if x1 <= x0 or y1 <= y0:
            raise ConfigError(source, f"{where}[{i}]", "need xmin < xmax and ymin < ymax")
        out.append((x0, y0, x1, y1))
    return out


def _rooms(items: Any, source: Path) -> list[Room]:
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConfigError(source, "rooms", "expected a list of rooms")
    out = []
    for i, item in enumerate(items):
        where = f"rooms[{i}]"
        if not isinstance(item, Mapping) or not isinstance(item.get("name"), (str, int, float)):
            raise ConfigError(source, f"{where}.name", "each room needs a name")
        unknown = set(item) - {"name", "long_name", "outline", "label_at"}
        if unknown:
            raise ConfigError(source, f"{where}.{sorted(unknown)[0]}", "unknown field")
        pts = item.get("outline")
        if not isinstance(pts, list) or len(pts) < 3:
            raise ConfigError(source, f"{where}.outline", "expected 3 or more [x, y] points")
        outline = [
            tuple(_number_list(p, 2, source, f"{where}.outline[{j}]")) for j, p in enumerate(pts)
        ]
        xs, ys = zip(*outline, strict=True)
        label = item.get("label_at", [sum(xs) / len(xs), sum(ys) / len(ys)])
        label_at = tuple(_number_list(label, 2, source, f"{where}.label_at"))
        long_name = item.get("long_name")
        long_name = None if long_name is None else str(long_name)
        out.append(Room(str(item["name"]), long_name, outline, label_at))  # type: ignore[arg-type]
    return out


def _grid(spec: Any, source: Path) -> OccupancyGrid:
    if not isinstance(spec, Mapping):
        raise ConfigError(
            source, "map", "missing; give resolution, bounds and shapes, or map_server"
        )
    if "map_server" in spec:
        beside = sorted(set(spec) - {"map_server"})
        if beside:
            raise ConfigError(
                source, f"map.{beside[0]}", "unknown beside map_server (the map_server file "
                "sets resolution and origin)",
            )  # fmt: skip
        return load_map_server(spec["map_server"])
    res = spec.get("resolution")
    if isinstance(res, bool) or not isinstance(res, (int, float)) or not 0 < res < math.inf:
        raise ConfigError(source, "map.resolution", f"expected a positive number, got {res!r}")
    bounds = _number_list(spec.get("bounds"), 4, source, "map.bounds")
    if bounds[2] <= bounds[0] or bounds[3] <= bounds[1]:
        raise ConfigError(source, "map.bounds", "need xmin < xmax and ymin < ymax")
    shapes = spec.get("shapes", [])
    if not isinstance(shapes, list):
        raise ConfigError(source, "map.shapes", "expected a list of shapes")
    unknown = set(spec) - {"resolution", "bounds", "shapes"}
    if unknown:
        raise ConfigError(source, f"map.{sorted(unknown)[0]}", "unknown field")
    return rasterize(tuple(bounds), float(res), shapes, str(source), "map.shapes")  # type: ignore[arg-type]


def _discs(items: Any, source: Path) -> list[DiscSpec]:
    if items is None:
        return []
    if not isinstance(items, list):
        raise ConfigError(source, "moving_obstacles", "expected a list of obstacle groups")
    out = []
    for i, item in enumerate(items):
        where = f"moving_obstacles[{i}]"
        d = fill_dataclass(DiscSpec, item, source, where)
        if d.motion not in MOTIONS:
            raise ConfigError(source, f"{where}.motion", f"use one of {', '.join(MOTIONS)}")
        speed = d.speed
        if isinstance(speed, (int, float)) and not isinstance(speed, bool):
            speed = [speed, speed]
        lo, hi = _number_list(speed, 2, source, f"{where}.speed")
        if not 0 <= lo <= hi:
            raise ConfigError(source, f"{where}.speed", "need 0 <= low <= high")
        d.speed = (lo, hi)
        if not 0 < d.radius < math.inf:
            raise ConfigError(
                source, f"{where}.radius", f"must be a positive number, got {d.radius}"
            )
        if not 0 <= d.turn_std < math.inf:
            raise ConfigError(
                source, f"{where}.turn_std", f"must be a number >= 0, got {d.turn_std}"
            )
        if d.count < 1:
            raise ConfigError(source, f"{where}.count", "must be at least 1")
        check_at_most(d.count, MAX_DISCS, source, f"{where}.count", "discs")
        if d.motion == "patrol":
            pts = d.waypoints
            if not isinstance(pts, list) or len(pts) < 2:
                raise ConfigError(source, f"{where}.waypoints", "a patrol needs 2 or more points")
            check_at_most(len(pts), MAX_WAYPOINTS, source, f"{where}.waypoints", "waypoints")
            d.waypoints = [
                tuple(_number_list(p, 2, source, f"{where}.waypoints[{j}]"))  # type: ignore[misc]
                for j, p in enumerate(pts)
            ]
        if d.appear is not None:
            a, b = _number_list(d.appear, 2, source, f"{where}.appear")
            if not 0 <= a <= b or a != int(a) or b != int(b):
                raise ConfigError(source, f"{where}.appear", "need whole steps 0 <= first <= last")
            d.appear = (int(a), int(b))
        out.append(d)
    return out


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a scenario / map_server YAML file by path.

    Every value is checked (types, ranges, the limits of :mod:`deconav.sim.limits`), and so is
    the world as a whole (:func:`~deconav.sim.placement.placement`: clear, reachable starts and
    goals far enough apart); a problem is a :class:`ConfigError` naming the file and field."""
    from deconav.envs import sites  # generated floors and clutter layers

    path = resolve(name_or_path)
    raw = _load_raw(path)
    robot = fill_dataclass(RobotSpec, raw.get("robot"), path, "robot")
    lidar = fill_dataclass(LidarSpec, raw.get("lidar"), path, "lidar")
    ep_raw = dict(raw.get("episode") or {}) if isinstance(raw.get("episode"), dict) else None
    if ep_raw is None and raw.get("episode") is not None:
        raise ConfigError(path, "episode", "expected a mapping")
    ep_raw = ep_raw or {}
    rooms = _rooms(raw.get("rooms"), path)
    starts = _regions(ep_raw.pop("start_regions", None), path, "episode.start_regions", rooms)
    goals = _regions(ep_raw.pop("goal_regions", None), path, "episode.goal_regions", rooms)
    episode = fill_dataclass(
        EpisodeSpec, ep_raw, path, "episode", start_regions=starts, goal_regions=goals
    )
    discs = _discs(raw.get("moving_obstacles"), path)
    _check_ranges(path, robot, lidar, episode, discs)
    recipe = sites.site_recipe(raw, path, robot)
    generated = recipe is not None and recipe.floor is not None
    # after the cheap checks: rasterising takes a while
    grid = None if generated else _grid(raw.get("map"), path)
    plan = grid
    if generated:
        if any(d.motion == "patrol" for d in discs):
            raise ConfigError(path, "moving_obstacles", "patrol routes need a fixed map; on a "
                              "generated floor use the crowd section's workers")  # fmt: skip
        shown = sites.preview(recipe, robot, episode.dt)
        grid, plan, discs = shown.grid, shown.plan, discs + shown.discs
    _check_patrols(grid, discs, path)
    world = WorldSpec(grid, robot, lidar, episode, discs)
    try:
        placement(world)
    except ConfigError as exc:
        raise ConfigError(path, exc.field, exc.problem) from None
    reward_config(raw.get("reward", "default"), str(path))  # checked now, built per env
    name = raw.get("name", path.stem)
    return Scenario(
        name=str(name),
        description=str(raw.get("description", "")),
        world=world,
        reward=raw.get("reward", "default"),
        source=str(path),
        raw=raw,
        rooms=rooms,
        site=recipe,
        plan=plan if recipe is not None else None,
    )


def _check_ranges(
    path: Path, robot: RobotSpec, lidar: LidarSpec, episode: EpisodeSpec, discs: list[DiscSpec]
) -> None:
    """The ranges of the robot, lidar, episode and disc values (types are already checked)."""
    finite = math.isfinite
    checks = [
        *(
            (finite(getattr(robot, n)) and getattr(robot, n) > 0, f"robot.{n}", "a positive number")
            for n in ("collision_radius", "v_max", "w_max")
        ),
        *(
            (getattr(robot, n) > 0, f"robot.{n}", "positive (.inf for no limit)")
            for n in ("accel_max", "alpha_max")
        ),
        (finite(lidar.range_max) and lidar.range_max > 0, "lidar.range_max", "a positive number"),
        (0 <= lidar.range_min < lidar.range_max, "lidar.range_min", "in [0, range_max)"),
        (finite(lidar.noise_std) and lidar.noise_std >= 0, "lidar.noise_std", "a number >= 0"),
        (0 <= lidar.dropout <= 1, "lidar.dropout", "in [0, 1]"),
        (finite(episode.dt) and episode.dt > 0, "episode.dt", "a positive number"),
        (episode.max_steps > 0, "episode.max_steps", "at least 1"),
        (
            finite(episode.goal_tolerance) and episode.goal_tolerance > 0,
            "episode.goal_tolerance",
            "a positive number",
        ),
        *(
            (
                finite(getattr(episode, n)) and getattr(episode, n) >= 0,
                f"episode.{n}",
                "a number >= 0",
            )
            for n in ("min_goal_distance", "spawn_clearance")
        ),
    ]
    for ok, where, need in checks:
        if not ok:
            section, _, name = where.partition(".")
            value = getattr({"robot": robot, "lidar": lidar, "episode": episode}[section], name)
            raise ConfigError(path, where, f"must be {need}, got {value}")
    check_at_most(episode.max_steps, MAX_EPISODE_STEPS, path, "episode.max_steps", "steps")
    check_at_most(sum(d.count for d in discs), MAX_DISCS, path, "moving_obstacles", "discs")
    # A step longer than the robot's (or a disc's) diameter can jump a wall unseen: collisions
    # are checked where each step ends.
    hop = robot.v_max * episode.dt
    if hop > 2 * robot.collision_radius:
        raise ConfigError(
            path, "robot.v_max",
            f"v_max * dt = {hop:.3g} m per step, more than the robot's diameter "
            f"{2 * robot.collision_radius:.3g} m: it could pass through walls between steps",
        )  # fmt: skip
    for i, d in enumerate(discs):
        if d.speed[1] * episode.dt > 2 * d.radius:
            raise ConfigError(
                path, f"moving_obstacles[{i}].speed",
                f"speed * dt = {d.speed[1] * episode.dt:.3g} m per step, more than the disc's "
                f"diameter {2 * d.radius:.3g} m: it could pass through walls between steps",
            )  # fmt: skip


def _check_patrols(grid: OccupancyGrid, discs: list[DiscSpec], source: Path) -> None:
    """A patrol route must keep the whole disc off the static map (workers don't walk through
    walls), checked every half cell along each leg."""
    clear = grid.clearance
    rows, cols = clear.shape
    diagonal = math.hypot(grid.width, grid.height)
    for i, d in enumerate(discs):
        pts = d.waypoints if d.motion == "patrol" else []
        for j in range(len(pts)):
            (x0, y0), (x1, y1) = pts[j], pts[(j + 1) % len(pts)]
            # A leg longer than the map leaves it: its first off-map sample is enough to say so.
            length = min(math.hypot(x1 - x0, y1 - y0), 2 * diagonal)
            n = max(2, int(length / (0.5 * grid.resolution)))
            t = np.linspace(0.0, 1.0, n + 1)
            x, y = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
            # Clipped to a cell beyond the map: still off it, and no integer overflow.
            xa, xb, ya, yb = grid.extent
            r, c = grid.world_to_cell(
                np.clip(x, xa - grid.resolution, xb + grid.resolution),
                np.clip(y, ya - grid.resolution, yb + grid.resolution),
            )
            inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            bad = ~inside
            bad[inside] = clear[r[inside], c[inside]] < d.radius
            if bad.any():
                k = int(np.argmax(bad))
                raise ConfigError(
                    source,
                    f"moving_obstacles[{i}].waypoints[{j}]",
                    f"the route from {pts[j]} to {pts[(j + 1) % len(pts)]} runs into the "
                    f"static map or off it near ({x[k]:.2f}, {y[k]:.2f})",
                )
