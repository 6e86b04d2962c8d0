"""How many episodes of a dynamic scene can be solved at all: a search that knows the future.

    python benchmarks/dynamic_oracle.py env1-dynamic --episodes 200

The moving discs of the shipped dynamic scenarios do not react to the robot (bounce and patrol
motions, no sensor noise, nothing appears), so an episode's disc trajectories are known in
advance. For each episode of the seeded held-out suite (the episodes ``deconav eval`` runs) this
searches space-time for an action sequence, over the policy's own 15 discrete actions, that
reaches the goal without a collision within the step limit:

- breadth first over time steps, the robot's poses at step t are all expanded by every action,
  then checked like the simulator checks them (static clearance and every disc, at the end of the
  step);
- poses that fall in the same cell (5 cm, 1/32 turn) are merged, and when more than ``--beam``
  remain the ones with the shortest drivable distance to the goal are kept.

Merging and the cap can miss a solution, never invent one: every sequence found is replayed in
the simulator and counted only if the replay reaches the goal. So the printed rate is a lower
bound on what any controller with this action set could achieve on these episodes, and the
failures are episodes the search could not solve (mostly a disc reaching the robot at the start
faster than it can leave, or pinning it against a wall).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from deconav.envs.core import SUCCESS, NavCore
from deconav.sim.geodesic import GeodesicField
from deconav.sim.kernels import clearance_many

CELL = 0.05
HEADINGS = 32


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


def _advance(x, y, th, v, w, dt):
    """The simulator's exact unicycle step (an arc, or a line when w = 0)."""
    turning = np.abs(w) > 1e-9
    th2 = th + w * dt
    ws = np.where(turning, w, 1.0)
    x2 = np.where(turning, x + v / ws * (np.sin(th2) - np.sin(th)), x + v * dt * np.cos(th))
    y2 = np.where(turning, y - v / ws * (np.cos(th2) - np.cos(th)), y + v * dt * np.sin(th))
    th2 = np.where(turning, th2, th)
    return x2, y2, (th2 + math.pi) % (2 * math.pi) - math.pi


def solve(core: NavCore, actions: np.ndarray, beam: int) -> list[int] | None:
    """An action sequence that reaches the goal in this episode, or None if none was found."""
    sim, world = core.sim, core.world
    radius, tol = world.robot.collision_radius, world.episode.goal_tolerance
    max_steps, dt = world.episode.max_steps, world.episode.dt
    x0, y0, th0 = sim.pose[0]
    gx, gy = sim.goal[0]
    discs, active = disc_trajectories(core, max_steps)
    disc_r = sim.disc_radius
    geo = GeodesicField(world.grid, radius)
    dist = geo.compute(gx, gy)
    ox, oy = sim.origin
    inv_res = 1.0 / sim.res
    # Per step: the poses alive, and for each its parent's index and the action that led here.
    xs, ys, ths = np.array([x0]), np.array([y0]), np.array([th0])
    history: list[tuple[np.ndarray, np.ndarray]] = []
    n_act = len(actions)
    for t in range(max_steps):
        v = np.repeat(actions[:, 0][None], len(xs), 0).ravel()
        w = np.repeat(actions[:, 1][None], len(xs), 0).ravel()
        parent = np.repeat(np.arange(len(xs)), n_act)
        act = np.tile(np.arange(n_act), len(xs))
        x, y, th = _advance(xs[parent], ys[parent], ths[parent], v, w, dt)
        clear = clearance_many(sim.clear_field, ox, oy, inv_res, x, y)
        for m in np.flatnonzero(active[t]):
            d = np.hypot(x - discs[t, m, 0], y - discs[t, m, 1]) - disc_r[m]
            clear = np.minimum(clear, d)
        ok = clear >= radius
        reached = ok & (np.hypot(x - gx, y - gy) < tol)
        if reached.any():
            k = int(np.flatnonzero(reached)[0])
            seq = [int(act[k])]
            p = int(parent[k])
            for par, a in reversed(history):
                seq.append(int(a[p]))
                p = int(par[p])
            return seq[::-1]
        x, y, th, parent, act = x[ok], y[ok], th[ok], parent[ok], act[ok]
        if len(x) == 0:
            return None
        key = (
            np.floor(x / CELL).astype(np.int64) * 100_003
            + np.floor(y / CELL).astype(np.int64) * 101
            + np.floor((th + math.pi) / (2 * math.pi) * HEADINGS).astype(np.int64)
        )
        _, first = np.unique(key, return_index=True)
        if len(first) > beam:
            h = geo.lookup(dist, x[first], y[first])
            first = first[np.argsort(h, kind="stable")[:beam]]
        xs, ys, ths = x[first], y[first], th[first]
        history.append((parent[first], act[first]))
    return None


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
        seq = solve(core, core.action_table, beam)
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
