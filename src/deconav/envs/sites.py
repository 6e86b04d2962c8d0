"""Scenarios whose layout is drawn per episode: generated construction floors
(``map: {generator: site, ...}``) and clutter / workers laid on a fixed map (``clutter:``,
``crowd:`` sections over any map), see docs/scenarios.md and docs/sites.md.

The layout of an episode is a function of its episode seed: :func:`episode_scenario` turns a
site scenario and a seed into an ordinary, fixed scenario (one map, one set of discs) that
every part of deconav runs as it runs any other. Seeds from :data:`HELD_OUT_SEED` up are held
out for testing: training must stay below (:func:`check_training_seeds`).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from deconav.envs.fields import fill_dataclass
from deconav.errors import ConfigError, DecoNavError
from deconav.sim.clutter import ClutterParams, Plan
from deconav.sim.crowd import CrowdParams
from deconav.sim.grid import OccupancyGrid, region_mask
from deconav.sim.layout import SiteLayout, SiteRecipe, site_layout
from deconav.sim.sites import FloorParams
from deconav.sim.world import RobotSpec

HELD_OUT_SEED = 1_000_000_000
"""Episode seeds from here up are held out: layouts no training run ever draws."""

#: Scenario sections this module reads (besides ``map: {generator: site}``).
SECTIONS = ("clutter", "crowd")


def check_training_seeds(first: int, count: int, what: str = "training seeds") -> None:
    """Raise :class:`DecoNavError` if seeds ``first .. first + count - 1`` reach the held-out
    range (or are negative)."""
    if first < 0 or first + count > HELD_OUT_SEED:
        raise DecoNavError(
            f"{what} {first}..{first + count - 1}: must lie in 0..{HELD_OUT_SEED - 1}; seeds "
            f"from {HELD_OUT_SEED:_} up are held out for testing"
        )


def check_episode_seed(seed: int) -> int:
    """A layout seed: a whole number >= 0."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DecoNavError(f"seed {seed!r}: a site layout needs a whole number >= 0")
    return int(seed)


def _params(cls: type, values: Any, source: Path, section: str, skip: tuple[str, ...] = ()):
    """``cls`` from a YAML mapping: known fields only, ``[low, high]`` lists as tuples."""
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise ConfigError(source, section, f"expected a mapping, got {values!r}")
    values = {k: v for k, v in values.items() if k not in skip}
    obj = fill_dataclass(cls, values, source, section)
    for f in dataclasses.fields(cls):
        v = getattr(obj, f.name)
        if isinstance(f.default, tuple):
            if not isinstance(v, (list, tuple)):
                raise ConfigError(source, f"{section}.{f.name}", f"expected [low, high], got {v!r}")
            setattr(obj, f.name, tuple(v))
    return obj


def site_recipe(raw: dict, source: Path, robot: RobotSpec) -> SiteRecipe | None:
    """The recipe of a scenario's raw sections, checked; None for a fixed scenario."""
    m = raw.get("map")
    generated = isinstance(m, Mapping) and "generator" in m
    if not generated and not any(raw.get(s) is not None for s in SECTIONS):
        return None
    floor = None
    if generated:
        if m["generator"] != "site":
            raise ConfigError(
                source, "map.generator", f"unknown generator {m['generator']!r}; use site"
            )
        floor = _params(FloorParams, m, source, "map", skip=("generator",))
    has_clutter = raw.get("clutter") is not None or (generated and "clutter" not in raw)
    clutter = _params(ClutterParams, raw.get("clutter"), source, "clutter") if has_clutter else None
    crowd = (
        _params(CrowdParams, raw["crowd"], source, "crowd")
        if raw.get("crowd") is not None
        else None
    )
    recipe = SiteRecipe(floor, clutter, crowd)
    recipe.check(str(source), robot.collision_radius)
    return recipe


def _route_keep_out(grid: OccupancyGrid, discs) -> np.ndarray:
    """Cells near the scenario's own patrol routes: clutter keeps off them."""
    keep = np.zeros(grid.shape, dtype=bool)
    X, Y = grid.cell_centers()
    for d in discs:
        pts = d.waypoints if d.motion == "patrol" else []
        for j in range(len(pts)):
            (x0, y0), (x1, y1) = pts[j], pts[(j + 1) % len(pts)]
            ab = np.array([x1 - x0, y1 - y0])
            t = np.clip(((X - x0) * ab[0] + (Y - y0) * ab[1]) / max(ab @ ab, 1e-12), 0, 1)
            keep |= np.hypot(X - x0 - t * ab[0], Y - y0 - t * ab[1]) <= d.radius + 0.15
    return keep


def user_plan(scenario) -> Plan:
    """The prepared plan of a site scenario over a fixed map (computed once, kept).

    With named rooms (an imported building), clutter stays inside the rooms (not outside the
    building, not in a door opening between two rooms) and may cut no room off."""
    cached = getattr(scenario, "_site_plan", None)
    if cached is None:
        w, grid = scenario.world, scenario.plan
        keep = _route_keep_out(grid, w.discs)
        outlines = [tuple(room.outline) for room in scenario.rooms]
        inside = None
        if outlines:
            inside = np.logical_or.reduce([region_mask(grid, o) for o in outlines])
            keep |= ~inside
        cached = Plan(grid, w.robot.collision_radius, scenario.site.narrowest, rooms=outlines,
                      keep_out=keep, floor=inside)  # fmt: skip
        scenario._site_plan = cached
    return cached


_RECENT: OrderedDict = OrderedDict()
RECENT_LAYOUTS = 8
"""Layouts kept for reuse: a scenario's preview, an episode's env and its report use one."""


def layout_of(scenario, seed: int) -> SiteLayout:
    """The layout of episode ``seed`` of a site scenario (the last few are kept)."""
    seed = check_episode_seed(seed)
    w, recipe = scenario.world, scenario.site
    plan = None if recipe.floor is not None else user_plan(scenario)
    key = (repr(recipe), w.robot.collision_radius, w.episode.dt, id(plan), seed)
    if key not in _RECENT:
        _RECENT[key] = site_layout(seed, recipe, w.robot.collision_radius, w.episode.dt, plan=plan)
        if len(_RECENT) > RECENT_LAYOUTS:
            _RECENT.popitem(last=False)
    _RECENT.move_to_end(key)
    return _RECENT[key]


def episode_scenario(scenario, seed: int):
    """The fixed scenario of episode ``seed``: the seed's layout as its map and discs (the
    scenario's own moving obstacles kept). A fixed scenario is returned as it is."""
    if scenario.site is None:
        return scenario
    layout = layout_of(scenario, seed)
    base = [] if scenario.site.floor is not None else list(scenario.world.discs)
    world = dataclasses.replace(scenario.world, grid=layout.grid, discs=base + layout.discs)
    return dataclasses.replace(
        scenario, name=f"{scenario.name}@{seed}", world=world, site=None, plan=layout.plan,
        layout=layout, drawn_from=scenario,
    )  # fmt: skip


def preview(recipe: SiteRecipe, robot: RobotSpec, dt: float) -> SiteLayout:
    """The layout a generated scenario shows when no seed is given (seed 0)."""
    key = (repr(recipe), robot.collision_radius, dt, id(None), 0)
    if key not in _RECENT:
        _RECENT[key] = site_layout(0, recipe, robot.collision_radius, dt)
    return _RECENT[key]
