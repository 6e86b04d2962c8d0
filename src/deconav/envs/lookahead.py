"""Lookahead: for how long could the robot stay clear after each discrete action?

    for every action a = (v, w) of the action table:
        take a, then hold a continuation c for the rest of the H steps
        (c = a itself, or with ``switch`` the best of all actions)
        -- the simulator's unicycle arc and acceleration limits --
        while each tracked disc moves on at its current velocity
        --> survived_a = steps before the robot comes within the collision distance of the map
            or of a disc (H if never), the best over the continuations
    observation += [survived_a / H for every a]
    with turnback: observation += the same, if every tracked disc may turn back at any moment
    with scan: the current scan's returns that neither the static map nor a tracked disc
        explains are static obstacles too (what the robot sees of the clutter)

Holding each velocity is what a dynamic-window planner (Fox, Burgard and Thrun, "The dynamic
window approach to collision avoidance", 1997) checks before it scores it, here against the discs'
constant-velocity prediction (velocity obstacles, Fiorini and Shiller 1998). With ``switch`` the
question becomes the one a safety shield asks: is there a way out after this action? The policy
gets the numbers, not a choice: it still decides, from one frame, what to do with them. It uses
the tracker of ``obstacle_tracks`` (discs active and within lidar range, occlusion ignored) and
the static map's clearance field, so like ``path_hint`` it is a map-based cue, not the paper's
observation. Cost: ``A * H`` arc steps per environment and step (up to ``A * A * H`` with
``switch``; a continuation that survives the whole horizon ends the search for its action, one
that can no longer raise either number is dropped); without binding acceleration limits each
step of a held command is a rotation and shift of a path computed once per call.

A constant-velocity prediction is wrong exactly where it matters most: a worker who turns back at
the end of a route, or a cart off a wall, closes on a robot that was following or passing behind
it, faster than the robot (0.22 m/s) can get away. ``turnback`` adds a second, cautious number per
action: the survival if each tracked disc may reverse at any moment of the horizon, so that it
may be anywhere between ``p - u t`` and ``p + u t`` (a set that contains the prediction, so this
number is never the larger). The policy gets both and learns how much caution pays.

A constant-velocity prediction also carries a disc through walls, where a cart pushed into one
turns away. ``reflect`` moves each predicted disc with the simulator's own bounce (``bounce``:
reflected off the static map's clearance gradient), computed once per environment and step, as
the discs' future does not depend on the robot's action. The scenarios' carts move exactly so,
so for them the prediction is the truth; workers on routes still turn at waypoints it cannot know.

On a site the static map is the known plan, so the clutter (pallets, stacks, scaffolds) reaches
the lookahead only if ``scan`` adds the returns of the current scan as points: a return within
``1.5 res`` of the plan's walls is the plan's, one within ``disc_radius + scan_tolerance`` of a
tracked disc's centre is that disc's, and every other return within reach of the horizon is a
point the robot must keep ``collision_radius`` from. The beams of a scan are at most
``range * 2 pi / beams`` apart, so an obstacle the lidar sees at all leaves no gap the robot's
collision disc fits through within that reach (72 beams: 8 cm at 1 m). What no beam sees (behind
another obstacle) is not there for the lookahead, as for a robot.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# The simulator's own motion (robot and discs) and clearance lookup.
from deconav.sim.kernels import bounce, clearance_at, unicycle_step


@njit(cache=True)
def _clear(x, y, t, clear, ox, oy, inv_res, collision_radius, n_seen, future, start, vel, reach2,
           dt, back, points, n_points):  # fmt: skip
    """Whether the robot at (x, y) is clear after t steps: ``(on the prediction, if discs may
    turn back)``. A tracked disc j is predicted at ``future[j, t]`` (p + u t dt, or bounced off
    walls with ``reflect``); one that may turn back at any moment is anywhere on the segment from
    p - u t dt to p + u t dt (the union over the moments). Compared squared against
    ``reach2[j] = (collision radius + disc radius)**2``: no square roots. The turn-back value is
    computed only when ``back`` asks for it (False otherwise)."""
    if clearance_at(clear, ox, oy, inv_res, x, y) < collision_radius:
        return False, False
    r2 = collision_radius * collision_radius
    for q in range(n_points):
        dx = x - points[q, 0]
        dy = y - points[q, 1]
        if dx * dx + dy * dy < r2:
            return False, False
    ok = True
    for j in range(n_seen):
        dx = x - future[j, t, 0]
        dy = y - future[j, t, 1]
        if dx * dx + dy * dy < reach2[j]:
            ok = False
            break
    if not (back and ok):
        return ok, False
    span = dt * t
    for j in range(n_seen):
        px = start[j, 0]
        py = start[j, 1]
        ux = vel[j, 0]
        uy = vel[j, 1]
        uu = ux * ux + uy * uy
        tau = 0.0
        if uu > 1e-18:  # nearest point of the segment: p + u tau, |tau| <= span
            tau = min(max(((x - px) * ux + (y - py) * uy) / uu, -span), span)
        dx = x - px - ux * tau
        dy = y - py - uy * tau
        if dx * dx + dy * dy < reach2[j]:
            return True, False
    return True, True


@njit(cache=True)
def action_survival(
    rows, pose, vel, actions, horizon, switch, turnback, reflect, dt, v_max, w_max, dv_max,
    dw_max, env_slot, clear, origin, res, inv_res, collision_radius, disc_pos, disc_vel,
    disc_radius, seen, scan, ranges, beam_cos, beam_sin, range_max, scan_tolerance, out,
):  # fmt: skip
    """Write ``survived / horizon`` of every action (columns) for environments ``rows`` into
    row k of ``out``; ``seen[k, m]`` says whether disc m is tracked for row k. With ``turnback``
    the columns ``A..2A-1`` are the same if every tracked disc may turn back at any moment; with
    ``reflect`` the predicted discs bounce off the static map as the simulator's carts do.
    Environment i's map is slot ``env_slot[i]`` of ``clear`` and ``origin``, its disc radii
    ``disc_radius[i]`` (:class:`~deconav.sim.BatchSim`'s layout). With ``scan`` the returns of
    ``ranges[i]`` (beam directions ``beam_cos``, ``beam_sin`` from the heading) that neither the
    map nor a tracked disc explains are obstacles too (the module docstring)."""
    n_act = actions.shape[0]
    n_disc = disc_pos.shape[1]
    # The tracked discs of one environment, compacted: their predicted paths (the same for every
    # action, so computed once), start, velocity and squared reach.
    future = np.empty((n_disc, horizon + 1, 2))
    start = np.empty((n_disc, 2))
    u_disc = np.empty((n_disc, 2))
    reach2 = np.empty(n_disc)
    explain2 = np.empty(n_disc)  # squared distance within which a return is the disc's
    points = np.empty((ranges.shape[1] if scan else 0, 2))
    # A point farther than this from the robot cannot meet it within the horizon.
    reach = horizon * dt * v_max + collision_radius + 1e-9
    p = np.empty((1, 1, 2))  # bounce's layout: (environment, disc, xy)
    u = np.empty((1, 1, 2))
    # Where acceleration limits never bind, the path of a held command from any pose is that pose
    # composed with one fixed path per command: step each once from the origin here, then rotate
    # and shift it (no sine or cosine per step in the search).
    fixed = dv_max >= v_max and dw_max >= 2.0 * w_max
    path = np.zeros((n_act, horizon + 1, 2))
    if fixed:
        for c in range(n_act):
            x, y, th, v, w = 0.0, 0.0, 0.0, 0.0, 0.0
            for t in range(1, horizon + 1):
                x, y, th, v, w = unicycle_step(x, y, th, v, w, actions[c, 0], actions[c, 1],
                                                dt, v_max, w_max, dv_max, dw_max)  # fmt: skip
                path[c, t, 0] = x
                path[c, t, 1] = y
    for k in range(rows.shape[0]):
        i = rows[k]
        clear_s, ox, oy = clear[env_slot[i]], origin[env_slot[i], 0], origin[env_slot[i], 1]
        n_seen = 0
        for m in range(n_disc):
            if not seen[k, m]:
                continue
            j = n_seen
            n_seen += 1
            start[j] = disc_pos[i, m]
            u_disc[j] = disc_vel[i, m]
            reach2[j] = (collision_radius + disc_radius[i, m]) ** 2
            e = disc_radius[i, m] + scan_tolerance
            explain2[j] = e * e
            p[0, 0] = disc_pos[i, m]
            u[0, 0] = disc_vel[i, m]
            for t in range(1, horizon + 1):
                if reflect:
                    bounce(0, 0, clear_s, ox, oy, res, inv_res, p, u, disc_radius[i, m], dt)
                    future[j, t] = p[0, 0]
                else:
                    future[j, t, 0] = start[j, 0] + u_disc[j, 0] * (dt * t)
                    future[j, t, 1] = start[j, 1] + u_disc[j, 1] * (dt * t)
        n_points = 0
        if scan:
            n_points = _scan_points(i, pose, ranges, beam_cos, beam_sin, range_max, reach,
                                    clear_s, ox, oy, res, inv_res, n_seen, start, explain2,
                                    points)  # fmt: skip
        for a in range(n_act):
            x1, y1, th1, v1, w1 = unicycle_step(
                pose[i, 0], pose[i, 1], pose[i, 2], vel[i, 0], vel[i, 1],
                actions[a, 0], actions[a, 1], dt, v_max, w_max, dv_max, dw_max,
            )  # fmt: skip
            best = 0
            best_back = 0
            if horizon >= 1:
                ok, ok_back = _clear(x1, y1, 1, clear_s, ox, oy, inv_res, collision_radius, n_seen,
                                     future, start, u_disc, reach2, dt, turnback, points,
                                     n_points)  # fmt: skip
                if ok:
                    best = 1
                    if ok_back:
                        best_back = 1
            if best == 1:
                first_back = best_back  # 0 or 1: clear after the first step or not
                cos1 = math.cos(th1)
                sin1 = math.sin(th1)
                for jj in range(n_act if switch else 1):
                    c = (a + jj) % n_act  # a itself first
                    x, y, th, v, w = x1, y1, th1, v1, w1
                    survived = 1
                    survived_back = first_back
                    for t in range(2, horizon + 1):
                        if fixed:
                            px = path[c, t - 1, 0]
                            py = path[c, t - 1, 1]
                            x = x1 + cos1 * px - sin1 * py
                            y = y1 + sin1 * px + cos1 * py
                        else:
                            x, y, th, v, w = unicycle_step(
                                x, y, th, v, w, actions[c, 0], actions[c, 1],
                                dt, v_max, w_max, dv_max, dw_max,
                            )  # fmt: skip
                        # The turn-back set holds the prediction: it fails no later, so it is
                        # tested only while it has held at every step so far.
                        ok, ok_back = _clear(x, y, t, clear_s, ox, oy, inv_res, collision_radius,
                                             n_seen, future, start, u_disc, reach2, dt,
                                             turnback and survived_back == t - 1, points,
                                             n_points)  # fmt: skip
                        if not ok:
                            break
                        survived = t
                        if ok_back:
                            survived_back = t
                        elif best == horizon and survived_back <= best_back:
                            break  # this continuation can no longer raise either number
                    best = max(best, survived)
                    best_back = max(best_back, survived_back)
                    if (best_back if turnback else best) == horizon:
                        break
            out[k, a] = best / horizon
            if turnback:
                out[k, n_act + a] = best_back / horizon


@njit(cache=True)
def _scan_points(i, pose, ranges, beam_cos, beam_sin, range_max, reach, clear, ox, oy, res,
                 inv_res, n_seen, start, explain2, points):  # fmt: skip
    """Write into ``points`` the returns of environment ``i``'s scan within ``reach`` of the
    robot that neither the map (within 1.5 cells) nor a tracked disc explains; return their
    count. The ``n_seen`` tracked discs: centres ``start``, a return nearer than the square
    root of ``explain2`` is the disc's."""
    x, y = pose[i, 0], pose[i, 1]
    c, s = math.cos(pose[i, 2]), math.sin(pose[i, 2])
    n = 0
    for b in range(ranges.shape[1]):
        r = ranges[i, b]
        if not r < range_max or r > reach:  # no return (NaN too), or out of reach
            continue
        px = x + r * (c * beam_cos[b] - s * beam_sin[b])
        py = y + r * (s * beam_cos[b] + c * beam_sin[b])
        if clearance_at(clear, ox, oy, inv_res, px, py) < 1.5 * res:
            continue  # the plan's wall
        explained = False
        for j in range(n_seen):
            dx = px - start[j, 0]
            dy = py - start[j, 1]
            if dx * dx + dy * dy < explain2[j]:
                explained = True
                break
        if not explained:
            points[n, 0] = px
            points[n, 1] = py
            n += 1
    return n


#: The parameters of :func:`action_survival`, in order (see ``observe.OBSERVE_ARGS``).
ACTION_SURVIVAL_ARGS = (
    "rows", "pose", "vel", "actions", "horizon", "switch", "turnback", "reflect", "dt", "v_max",
    "w_max", "dv_max", "dw_max", "env_slot", "clear", "origin", "res", "inv_res",
    "collision_radius",
    "disc_pos", "disc_vel", "disc_radius", "seen", "scan", "ranges", "beam_cos", "beam_sin",
    "range_max", "scan_tolerance", "out",
)  # fmt: skip
