"""Why a learned policy collides in a dynamic scene: with the static map, or with a moving disc,
and if a disc, which of the two closed the gap.

    python benchmarks/collision_causes.py env1-dynamic models/env1-dynamic/ppo-sca --episodes 500

At the step of each collision (the seeded held-out suite of ``deconav eval``, suite seed 0) the
nearest obstacle is classified:

- ``static``: the map itself is closer than the collision distance (a wall, block or column);
- ``robot drove in``: a disc, and the robot's speed toward it exceeded the disc's speed toward
  the robot (the policy steered into it or did not brake);
- ``disc ran in``: a disc that came at the robot faster than the robot moved toward it (from the
  side or behind: a robot that cannot reverse can only avoid these early).

Prints the counts and shares, where the disc was (ahead: within 60 degrees of the heading) and
the hit disc's motion (patrol, bounce, wander), the share of collisions with the robot standing
(v = 0), and with ``--plot x.png`` a map with a dot at each collision.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from deconav.agents.policy import load_policy
from deconav.envs.core import COLLISION, RUNNING, NavCore
from deconav.sim.kernels import clearance_many
from deconav.sim.world import MOTIONS


def collision_causes(scenario: str, controller: str, episodes: int, seed: int = 0) -> dict:
    policy = load_policy(controller)
    seeds = [seed + k for k in range(episodes)]
    core = NavCore(scenario, episodes, seed=seeds, **policy.env_options())
    core.reset()
    sim = core.sim
    radius = sim.world.robot.collision_radius
    ox, oy = sim.origin
    running = np.ones(episodes, dtype=bool)
    counts = {"static": 0, "robot drove in": 0, "disc ran in": 0}
    by_motion = {MOTIONS[k]: 0 for k in sorted(set(sim.disc_kind[0].tolist()))}
    ahead = standing = 0
    where = []  # (x, y, cause) of every collision, for the map
    n_coll = n_done = 0
    while running.any():
        out = core.step(policy.act_batch(core.obs))
        ended = running & (out["outcome"] != RUNNING)
        for i in np.flatnonzero(ended & (out["outcome"] == COLLISION)):
            n_coll += 1
            x, y, th = sim.pose[i]
            static = clearance_many(sim.clear_field, ox, oy, 1.0 / sim.res,
                                    np.array([x]), np.array([y]))[0]  # fmt: skip
            standing += int(sim.vel[i, 0] == 0.0)
            if static < radius:
                counts["static"] += 1
                where.append((float(x), float(y), "static"))
                continue
            active = np.flatnonzero(sim.disc_active[i])
            rel = sim.disc_pos[i, active] - [x, y]
            gap = np.hypot(*rel.T) - sim.disc_radius[i, active]
            m = int(np.argmin(gap))
            u = rel[m] / max(np.hypot(*rel[m]), 1e-9)  # robot -> disc
            robot_in = sim.vel[i, 0] * (math.cos(th) * u[0] + math.sin(th) * u[1])
            disc_in = -float(sim.disc_vel[i, active[m]] @ u)
            counts["robot drove in" if robot_in >= disc_in else "disc ran in"] += 1
            motion = MOTIONS[sim.disc_kind[i, active[m]]]
            by_motion[motion] += 1
            where.append((float(x), float(y), motion))
            bearing = math.atan2(u[1], u[0]) - th
            if abs((bearing + math.pi) % (2 * math.pi) - math.pi) <= math.radians(60):
                ahead += 1
        n_done += int(ended.sum())
        running &= ~ended
    discs = counts["robot drove in"] + counts["disc ran in"]
    return {
        "scenario": scenario,
        "controller": controller,
        "episodes": episodes,
        "collisions": n_coll,
        "collision_rate": n_coll / episodes,
        "causes": counts,
        "shares": {k: (v / n_coll if n_coll else 0.0) for k, v in counts.items()},
        "disc_ahead_share": ahead / discs if discs else 0.0,
        "disc_collisions_by_motion": by_motion,
        "standing_share": standing / n_coll if n_coll else 0.0,
        "where": where,
    }


def plot_collisions(scenario: str, result: dict, out: str) -> None:
    """The map, the patrol routes, and a dot where each collision happened (by cause)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from deconav.envs.scenario import load_scenario

    world = load_scenario(scenario).world
    grid = world.grid
    fig, ax = plt.subplots(figsize=(5, 5), dpi=120)
    ax.imshow(np.where(grid.occupied, 0.15, 1.0), origin="lower", extent=grid.extent,
              cmap="gray", vmin=0, vmax=1)  # fmt: skip
    for d in world.discs:
        if d.motion == "patrol":
            wp = np.array(list(d.waypoints) + list(d.waypoints[:1]))
            ax.plot(wp[:, 0], wp[:, 1], "--", color="tab:blue", lw=1)
    colours = {"static": "black", "patrol": "tab:blue", "bounce": "tab:red", "wander": "tab:green"}
    for cause, colour in colours.items():
        pts = np.array([(x, y) for x, y, c in result["where"] if c == cause]).reshape(-1, 2)
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], s=10, color=colour, label=f"{cause} ({len(pts)})")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{result['collisions']} collisions in {result['episodes']} episodes", fontsize=9)
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario")
    p.add_argument("controller", help="run directory or model file of a learned policy")
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plot", help="also draw where the collisions were into this .png")
    a = p.parse_args()
    result = collision_causes(a.scenario, a.controller, a.episodes, a.seed)
    if a.plot:
        plot_collisions(a.scenario, result, a.plot)
    result.pop("where")
    print(json.dumps(result, indent=1))
