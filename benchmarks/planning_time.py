"""Planning time per query of A*, RRT, RRT-Connect and RRT* on the static scenarios.

    python benchmarks/planning_time.py [--queries 200] [--scenarios env1-static env2-static]

The queries are the starts and goals of the evaluation suite's first episodes (``reset(seed=k)``,
k = 0, 1, ...), planned one after another in one process (every planner is single-threaded),
each planner built once per scenario and warmed up on one query, as the controllers do. Prints
the median and 95th percentile in milliseconds, and how many queries found no path.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from deconav.envs.nav_env import DecoNavEnv
from deconav.planners.astar import AStarPlanner
from deconav.planners.rrt import OMPLPlanner

PLANNERS = {
    "astar": lambda grid, r: AStarPlanner(grid, r),
    "rrt": lambda grid, r: OMPLPlanner(grid, r, "rrt"),
    "rrt-connect": lambda grid, r: OMPLPlanner(grid, r, "rrt-connect"),
    "rrt-star": lambda grid, r: OMPLPlanner(grid, r, "rrt-star"),
}


def queries(scenario: str, n: int) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    env = DecoNavEnv(scenario)
    out = []
    for k in range(n):
        _, info = env.reset(seed=k)
        out.append(((info["pose"][0], info["pose"][1]), (info["goal"][0], info["goal"][1])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--scenarios", nargs="+", default=["env1-static", "env2-static"])
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=list(PLANNERS))
    args = ap.parse_args()
    print(f"{'scenario':<12} {'planner':<12} {'median ms':>9} {'p95 ms':>8} {'no path':>7}")
    for scenario in args.scenarios:
        qs = queries(scenario, args.queries)
        world = DecoNavEnv(scenario).core.world
        for name in args.planners:
            planner = PLANNERS[name](world.grid, world.robot.collision_radius)
            planner.plan(*qs[0])  # warm-up (numba kernels)
            times, failed = [], 0
            for start, goal in qs:
                t0 = time.perf_counter()
                failed += planner.plan(start, goal) is None
                times.append(time.perf_counter() - t0)
            ms = 1e3 * np.asarray(times)
            print(
                f"{scenario:<12} {name:<12} {np.median(ms):9.2f} {np.percentile(ms, 95):8.2f} "
                f"{failed:7d}"
            )


if __name__ == "__main__":
    main()
