"""Held-action lookahead: for how long could each discrete action be held without a collision?

    for every action a = (v, w) of the action table:
        hold a for up to H steps (the simulator's unicycle arc and acceleration limits)
        while each tracked disc moves on at its current velocity
        --> survived_a = steps before the robot comes within the collision distance of the map
            or of a disc (H if never)
    observation += [survived_a / H for every a]

This is what a dynamic-window planner (Fox, Burgard and Thrun, "The dynamic window approach to
collision avoidance", 1997) computes for each velocity before it scores it, here with the discs'
constant-velocity prediction (velocity obstacles, Fiorini and Shiller 1998). The policy gets the
numbers, not a choice: it still decides, from one frame, what to do with them. It uses the same
tracker as ``obstacle_tracks`` (discs active and within lidar range, occlusion ignored) and the
static map's clearance field, so like ``path_hint`` it is a map-based cue, not the paper's
observation. Cost: ``A * H`` arc steps per environment and step, in one compiled pass.
"""

from __future__ import annotations

import math

from numba import njit

from deconav.sim.kernels import _clearance_at  # the simulator's own map lookup


@njit(cache=True)
def held_action_survival(
    rows, pose, vel, actions, horizon, dt, v_max, w_max, dv_max, dw_max,
    clear, ox, oy, inv_res, collision_radius, disc_pos, disc_vel, disc_radius, seen, out,
):  # fmt: skip
    """Write ``survived / horizon`` of every action (columns) for environments ``rows`` into
    row k of ``out``; ``seen[k, m]`` says whether disc m is tracked for row k."""
    n_act = actions.shape[0]
    n_disc = disc_pos.shape[1]
    for k in range(rows.shape[0]):
        i = rows[k]
        for a in range(n_act):
            x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
            v, w = vel[i, 0], vel[i, 1]
            survived = 0
            for t in range(1, horizon + 1):
                # The simulator's command clipping and exact arc (sim.kernels._step_envs).
                v = min(max(min(max(actions[a, 0], 0.0), v_max), v - dv_max), v + dv_max)
                w = min(max(min(max(actions[a, 1], -w_max), w_max), w - dw_max), w + dw_max)
                if abs(w) > 1e-9:
                    th2 = th + w * dt
                    x += v / w * (math.sin(th2) - math.sin(th))
                    y -= v / w * (math.cos(th2) - math.cos(th))
                    th = th2
                else:
                    x += v * dt * math.cos(th)
                    y += v * dt * math.sin(th)
                gap = _clearance_at(clear, ox, oy, inv_res, x, y)
                for m in range(n_disc):
                    if seen[k, m]:
                        cx = disc_pos[i, m, 0] + disc_vel[i, m, 0] * dt * t
                        cy = disc_pos[i, m, 1] + disc_vel[i, m, 1] * dt * t
                        gap = min(gap, math.hypot(x - cx, y - cy) - disc_radius[m])
                if gap < collision_radius:
                    break
                survived = t
            out[k, a] = survived / horizon
