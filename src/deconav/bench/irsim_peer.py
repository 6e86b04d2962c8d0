"""Peer benchmark: step a deconav scenario's world in IR-SIM and time env-steps per second.

What is compared: one IR-SIM environment (one robot, one world) stepping the same world as the
deconav scenario -- same bounds, the static map shapes as static polygon obstacles, the moving
discs as circle obstacles at speeds drawn from the scenario's range, a differential-drive robot
(radius, v/w limits from the scenario) carrying a 360-degree 2D lidar with ``beams`` beams and
the scenario's range limits, step time ``episode.dt``. The robot is driven with a constant
command (v=0.1, w=0.3: a circle of radius 1/3 m placed in free space) and ``steps`` calls of
``env.step`` are timed after construction and a few warm-up steps, headless (no figure, window
or animation). Divide deconav's env-steps/s from the same run by this number for the ratio.

Modelling differences (IR-SIM has no exact equivalent of some deconav features):
- ``patrol`` discs use IR-SIM's ``dash`` behaviour over the waypoints with ``loop: true``;
  ``bounce``/``wander`` discs use ``dash`` with ``wander: true`` (straight runs to random goals
  inside the bounds) instead of reflecting off walls.
- ``collision_mode: unobstructed_obstacles``: collisions are still checked every step, the robot
  is stopped while it overlaps something (the lidar, obstacle motion and collision work still
  run in that step), obstacles never stop (a wandering disc may cross a wall).
- Segments (deconav: capsules) become square-capped rectangles; the lidar is cast exactly on
  the polygons, not on deconav's occupancy grid; ``appear`` times of discs are ignored.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
import time

import matplotlib
import numpy as np
import shapely
import yaml

from deconav.envs.scenario import load_scenario

CMD = [0.1, 0.3]  # constant (v, w) command: a circle of radius v / w
WARMUP = 5


def _shape_polygon(shape: dict) -> shapely.Polygon:
    """The footprint of one deconav map shape (it becomes a static IR-SIM polygon obstacle)."""
    kind = shape["type"]
    if kind == "circle":
        return shapely.Point(shape["center"]).buffer(float(shape["radius"]))
    if kind == "rectangle":
        (cx, cy), (w, h) = shape["center"], shape["size"]
        a = math.radians(float(shape.get("angle", 0.0)))  # deconav angles are in degrees
        c, s = math.cos(a), math.sin(a)
        corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
        return shapely.Polygon([(cx + c * u - s * v, cy + s * u + c * v) for u, v in corners])
    if kind == "segment":  # a wall piece: thin rectangle, square caps of thickness / 2
        line = shapely.LineString([shape["start"], shape["end"]])
        return line.buffer(float(shape.get("thickness", 0.1)) / 2, cap_style="square")
    if kind == "polygon":
        return shapely.Polygon(shape["points"])
    raise ValueError(f"unsupported shape type {kind!r}")


def _free_point(rng, bounds, walls, clearance: float, tries: int = 5000) -> list[float]:
    """A uniformly drawn point at least ``clearance`` from every static shape and the bounds."""
    xmin, ymin, xmax, ymax = bounds
    for _ in range(tries):
        x = rng.uniform(xmin + clearance, xmax - clearance)
        y = rng.uniform(ymin + clearance, ymax - clearance)
        if walls.distance(shapely.Point(x, y)) >= clearance:
            return [float(x), float(y)]
    raise RuntimeError(f"no free point with clearance {clearance} m")


def build_world(scenario: str, beams: int, seed: int) -> tuple[dict, int]:
    """The IR-SIM world dict for a deconav scenario, and its number of obstacles."""
    sc = load_scenario(scenario)
    world, raw = sc.world, sc.raw
    bounds = [float(v) for v in raw["map"]["bounds"]]
    rng = np.random.default_rng(seed)
    polys = [_shape_polygon(s) for s in raw["map"]["shapes"]]
    walls = shapely.union_all(polys)

    robot, lidar = world.robot, world.lidar
    # The circle the constant command drives lies in free space: its centre is r + radius clear.
    turn_r = CMD[0] / CMD[1]
    cx, cy = _free_point(rng, bounds, walls, turn_r + robot.collision_radius + 0.05)
    robot_cfg = {
        "kinematics": {"name": "diff"},
        "shape": {"name": "circle", "radius": robot.collision_radius},
        "state": [cx, cy - turn_r, 0.0],  # heading +x, turning left around (cx, cy)
        "vel_max": [robot.v_max, robot.w_max],
        "vel_min": [-robot.v_max, -robot.w_max],
        "sensors": [
            {
                "type": "lidar2d",
                "range_min": lidar.range_min,
                "range_max": lidar.range_max,
                # IR-SIM casts linspace(-a/2, a/2, n); a = 2pi (n-1)/n gives n distinct beams, and
                # the mount yaw rotates them onto deconav's k * 2pi/n (beam 0 straight ahead)
                "angle_range": 2 * math.pi * (beams - 1) / beams,
                "offset": [0.0, 0.0, math.pi * (beams - 1) / beams],
                "number": beams,
            }
        ],
    }

    movers = []  # speeds drawn from the scenario's (lo, hi) range, like deconav per episode
    for d in world.discs:
        for _ in range(d.count):
            speed = float(rng.uniform(*d.speed))
            obs = {
                "kinematics": {"name": "omni"},
                "shape": {"name": "circle", "radius": d.radius},
                "vel_max": [speed, speed],
                "vel_min": [-speed, -speed],
            }
            if d.motion == "patrol":
                wps = [[float(x), float(y), 0.0] for x, y in d.waypoints]
                obs.update(state=wps[0], goal=wps[1:] + wps[:1])
                obs["behavior"] = {"name": "dash", "loop": True}
            else:  # bounce / wander: straight runs to random goals inside the bounds
                r = d.radius
                obs["state"] = [*_free_point(rng, bounds, walls, r + 0.05), 0.0]
                lo = [bounds[0] + r, bounds[1] + r, -math.pi]
                hi = [bounds[2] - r, bounds[3] - r, math.pi]
                obs["behavior"] = dict(name="dash", wander=True, range_low=lo, range_high=hi)
            movers.append(obs)

    cfg = {
        "world": {
            "height": bounds[3] - bounds[1],
            "width": bounds[2] - bounds[0],
            "offset": bounds[:2],
            "step_time": float(world.episode.dt),
            "collision_mode": "unobstructed_obstacles",
        },
        "robot": [robot_cfg],
        "obstacle": [
            {  # all static shapes in one group, in world coordinates
                "number": len(polys),
                "state": [0.0, 0.0, 0.0],
                "shape": [
                    {"name": "polygon", "vertices": [list(p) for p in poly.exterior.coords[:-1]]}
                    for poly in polys
                ],
            },
            *movers,
        ],
    }
    return cfg, len(polys) + len(movers)


def irsim_steps_per_second(
    scenario: str = "env2-dynamic", beams: int = 24, steps: int = 300, seed: int = 0
) -> dict:
    """Build the deconav scenario's world in IR-SIM and time env-steps/s (one robot, one world)."""
    cfg, num_obstacles = build_world(scenario, beams, seed)
    matplotlib.use("Agg")  # no display; headless=True below builds no figure anyway
    # irsim probes GUI backends (and prints about it) on import: keep stdout clean for the JSON
    with contextlib.redirect_stdout(sys.stderr):
        import irsim
    matplotlib.use("Agg")

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"{scenario}.yaml")
        with open(path, "w") as f:
            yaml.safe_dump(cfg, f)
        env = irsim.make(path, headless=True, log_level="ERROR", seed=seed)
    try:
        for _ in range(WARMUP):
            env.step(CMD)
        # If the robot touches something IR-SIM holds it still for that step, but the step still
        # moves the discs, casts the lidar and runs the collision checks, so the timing stands.
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(CMD)
        elapsed = time.perf_counter() - t0
        scan = np.asarray(env.robot.get_lidar_scan()["ranges"])
    finally:
        env.end(0)
    return {
        "simulator": "ir-sim",
        "version": irsim.__version__,
        "scenario": scenario,
        "beams": beams,
        "steps": steps,
        "steps_per_s": steps / elapsed,
        "num_obstacles": num_obstacles,
        "scan_min_range": float(scan.min()),  # sanity: the lidar sees the walls
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="env2-dynamic")
    ap.add_argument("--beams", type=int, default=24)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(json.dumps(irsim_steps_per_second(a.scenario, a.beams, a.steps, a.seed)))
