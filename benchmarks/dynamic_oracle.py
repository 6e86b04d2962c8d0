"""How many episodes of a dynamic scene can be solved at all: a search that knows the future.

    python benchmarks/dynamic_oracle.py env1-dynamic --episodes 200

The moving discs of the shipped dynamic scenarios do not react to the robot (bounce and patrol
motions, no sensor noise, nothing appears), so an episode's disc trajectories are known in
advance. For each episode of the seeded held-out suite (the episodes ``deconav eval`` runs) this
searches space-time (:func:`deconav.planners.spacetime.search`) for an action sequence, over the
policy's own 15 discrete actions, that reaches the goal without a collision within the step
limit: breadth first over time steps, every pose expanded by every action and checked as the
simulator checks it; poses in the same cell (5 cm, 1/32 turn) merged, and when more than
``--beam`` remain the ones with the shortest drivable distance to the goal kept.

Merging and the cap can miss a solution, never invent one: every sequence found is replayed in
the simulator and counted only if the replay reaches the goal. So the printed rate is a lower
bound on what any controller with this action set could achieve on these episodes, and the
failures are episodes the search could not solve (mostly a disc reaching the robot at the start
faster than it can leave, or pinning it against a wall).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from deconav.envs.core import SUCCESS, NavCore
from deconav.planners.spacetime import search
from deconav.sim.geodesic import GeodesicField


def disc_trajectories(core: NavCore, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Disc centres and active flags after each of ``steps`` steps (the robot standing still)."""
    sim = core.sim
    stay = np.zeros((1, 2))
    pos = np.empty((steps, *sim.disc_pos.shape[1:]))
    active = np.empty((steps, sim.disc_pos.shape[1]), dtype=bool)
    for t in range(steps):
        sim.step(stay)  # the discs move as if the robot were elsewhere: they ignore it
        pos[t], active[t] = sim.disc_pos[0], sim.disc_active[0]
    return pos, active


def solve(core: NavCore, beam: int) -> list[int] | None:
    """An action sequence that reaches the goal in this episode, or None if none was found."""
    sim, world = core.sim, core.world
    start, goal = tuple(sim.pose[0]), tuple(sim.goal[0])
    centres, active = disc_trajectories(core, world.episode.max_steps)
    radii = sim.disc_radius[0]
    geo = GeodesicField(world.grid, world.robot.collision_radius)
    field = geo.compute(*goal)
    res = search(
        start, goal, core.action_table, core, world.episode.max_steps,
        lambda t: (centres[t][active[t]], radii[active[t]]),
        lambda x, y: geo.lookup(field, x, y), beam,
    )  # fmt: skip
    return res.actions if res.reached else None


def replay(scenario: str, seed: int, seq: list[int]) -> bool:
    """Drive the found sequence in the simulator; True if it reaches the goal."""
    core = NavCore(scenario, 1, seed=[seed])
    core.reset()
    for a in seq:
        out = core.step(np.array([a]))
        if out["outcome"][0]:
            return bool(out["outcome"][0] == SUCCESS)
    return False


def oracle(scenario: str, episodes: int, seed: int = 0, beam: int = 20_000) -> dict:
    """Search every episode of the suite; counts, the seeds left unsolved and the time taken."""
    found = verified = 0
    unsolved: list[int] = []
    lengths = []
    t0 = time.perf_counter()
    for k in range(episodes):
        s = seed + k
        core = NavCore(scenario, 1, seed=[s])
        core.reset()
        seq = solve(core, beam)
        if seq is None:
            unsolved.append(s)
            continue
        found += 1
        if replay(scenario, s, seq):
            verified += 1
            lengths.append(len(seq))
        else:
            unsolved.append(s)
    return {
        "scenario": scenario,
        "episodes": episodes,
        "suite_seed": seed,
        "beam": beam,
        "solved": verified,
        "found_but_replay_failed": found - verified,
        "solved_rate": verified / episodes,
        "mean_steps_solved": float(np.mean(lengths)) if lengths else None,
        "unsolved_seeds": unsolved,
        "seconds": round(time.perf_counter() - t0, 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0, help="suite seed (as deconav eval)")
    p.add_argument("--beam", type=int, default=20_000, help="most poses kept per step")
    args = p.parse_args()
    res = oracle(args.scenario, args.episodes, args.seed, args.beam)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
