"""Lookahead: for how long could the robot stay clear after each discrete action?

    for every action a = (v, w) of the action table:
        take a, then hold a continuation c for the rest of the H steps
        (c = a itself, or with ``switch`` the best of all actions)
        -- the simulator's unicycle arc and acceleration limits --
        while each tracked disc moves on at its current velocity
        --> survived_a = steps before the robot comes within the collision distance of the map
            or of a disc (H if never), the best over the continuations
    observation += [survived_a / H for every a]

Holding each velocity is what a dynamic-window planner (Fox, Burgard and Thrun, "The dynamic
window approach to collision avoidance", 1997) checks before it scores it, here against the discs'
constant-velocity prediction (velocity obstacles, Fiorini and Shiller 1998). With ``switch`` the
question becomes the one a safety shield asks: is there a way out after this action? The policy
gets the numbers, not a choice: it still decides, from one frame, what to do with them. It uses
the tracker of ``obstacle_tracks`` (discs active and within lidar range, occlusion ignored) and
the static map's clearance field, so like ``path_hint`` it is a map-based cue, not the paper's
observation. Cost: ``A * H`` arc steps per environment and step (up to ``A * A * H`` with
``switch``; a continuation that survives the whole horizon ends the search for its action).
"""

from __future__ import annotations

import math

from numba import njit

from deconav.sim.kernels import _clearance_at  # the simulator's own map lookup


@njit(cache=True)
def _arc_step(x, y, th, v, w, cmd_v, cmd_w, dt, v_max, w_max, dv_max, dw_max):
    """The simulator's command clipping and exact arc (as ``sim.kernels._step_envs``)."""
    v = min(max(min(max(cmd_v, 0.0), v_max), v - dv_max), v + dv_max)
    w = min(max(min(max(cmd_w, -w_max), w_max), w - dw_max), w + dw_max)
    if abs(w) > 1e-9:
        th2 = th + w * dt
        x += v / w * (math.sin(th2) - math.sin(th))
        y -= v / w * (math.cos(th2) - math.cos(th))
        th = th2
    else:
        x += v * dt * math.cos(th)
        y += v * dt * math.sin(th)
    return x, y, th, v, w


@njit(cache=True)
def _clear(x, y, t, dt, clear, ox, oy, inv_res, collision_radius, i, k, disc_pos, disc_vel,
           disc_radius, seen):  # fmt: skip
    """True if the robot at (x, y) after t steps is clear of the map and the predicted discs."""
    gap = _clearance_at(clear, ox, oy, inv_res, x, y)
    for m in range(disc_pos.shape[1]):
        if seen[k, m]:
            cx = disc_pos[i, m, 0] + disc_vel[i, m, 0] * dt * t
            cy = disc_pos[i, m, 1] + disc_vel[i, m, 1] * dt * t
            gap = min(gap, math.hypot(x - cx, y - cy) - disc_radius[m])
    return gap >= collision_radius


@njit(cache=True)
def action_survival(
    rows, pose, vel, actions, horizon, switch, dt, v_max, w_max, dv_max, dw_max,
    clear, ox, oy, inv_res, collision_radius, disc_pos, disc_vel, disc_radius, seen, out,
):  # fmt: skip
    """Write ``survived / horizon`` of every action (columns) for environments ``rows`` into
    row k of ``out``; ``seen[k, m]`` says whether disc m is tracked for row k."""
    n_act = actions.shape[0]
    for k in range(rows.shape[0]):
        i = rows[k]
        for a in range(n_act):
            x1, y1, th1, v1, w1 = _arc_step(
                pose[i, 0], pose[i, 1], pose[i, 2], vel[i, 0], vel[i, 1],
                actions[a, 0], actions[a, 1], dt, v_max, w_max, dv_max, dw_max,
            )  # fmt: skip
            best = 0
            if horizon >= 1 and _clear(x1, y1, 1, dt, clear, ox, oy, inv_res, collision_radius,
                                       i, k, disc_pos, disc_vel, disc_radius, seen):  # fmt: skip
                best = 1
                for j in range(n_act if switch else 1):
                    c = (a + j) % n_act  # a itself first
                    x, y, th, v, w = x1, y1, th1, v1, w1
                    survived = 1
                    for t in range(2, horizon + 1):
                        x, y, th, v, w = _arc_step(
                            x, y, th, v, w, actions[c, 0], actions[c, 1],
                            dt, v_max, w_max, dv_max, dw_max,
                        )  # fmt: skip
                        if not _clear(x, y, t, dt, clear, ox, oy, inv_res, collision_radius,
                                      i, k, disc_pos, disc_vel, disc_radius, seen):  # fmt: skip
                            break
                        survived = t
                    best = max(best, survived)
                    if best == horizon:
                        break
            out[k, a] = best / horizon
