"""Compiled observation and reward arithmetic of :class:`~deconav.envs.core.NavCore`.

The same numbers as writing them with NumPy (`tests/test_envs.py` checks it against the
formulas), in one pass over the environments instead of some thirty array operations per step:
at N = 64 those cost more than the simulator step itself.
"""

from __future__ import annotations

import math

from numba import njit

#: Outcome codes in ``info["outcome"]`` (re-exported by :mod:`deconav.envs.core`).
RUNNING, SUCCESS, COLLISION, TIMEOUT = 0, 1, 2, 3


@njit(cache=True)
def observe(
    rows, ranges, goal_dist, heading_err, vel, prev_cmd, clearance, dist, dist_by_row,
    log_scale, range_min, range_max, goal_scale, v_max, w_max,
    shaping, c_progress, c_heading, c_clearance, heading_deadband, clearance_window,
    frame, phi,
):  # fmt: skip
    """The base frame ``[lidar (B), goal, heading, v, w, prev v, prev w]`` and the potentials
    ``(Phi_r, Phi_g, Phi_d)`` of environments ``rows``, into row k of ``frame`` and ``phi``.

    ``dist`` is the progress potential's distance: per environment (the sim's goal distance), or
    per row when ``dist_by_row`` (a geodesic lookup made for these rows).
    """
    beams = ranges.shape[1]
    inv_log = 1.0 / math.log(range_max / range_min)
    inv_range = 1.0 / range_max
    on = 1.0 if shaping else 0.0
    for k in range(rows.shape[0]):
        i = rows[k]
        for b in range(beams):
            r = ranges[i, b]
            frame[k, b] = math.log(r / range_min) * inv_log if log_scale else r * inv_range
        frame[k, beams] = min(goal_dist[i] / goal_scale, 1.0)
        frame[k, beams + 1] = heading_err[i] / math.pi
        frame[k, beams + 2] = vel[i, 0] / v_max
        frame[k, beams + 3] = vel[i, 1] / w_max
        frame[k, beams + 4] = min(max(prev_cmd[i, 0] / v_max, -1.0), 1.0)
        frame[k, beams + 5] = min(max(prev_cmd[i, 1] / w_max, -1.0), 1.0)
        g = abs(heading_err[i])
        delta_g = heading_deadband if g <= heading_deadband else g
        d = dist[k] if dist_by_row else dist[i]
        phi[k, 0] = -on * c_progress * d
        phi[k, 1] = -on * c_heading * delta_g
        phi[k, 2] = on * c_clearance * min(clearance[i], clearance_window)


#: The parameters of :func:`observe`, in order; the caller builds its arguments by name from this
#: list (:func:`deconav.sim.kernels.kernel_args`), and a test checks it against the signature.
OBSERVE_ARGS = (
    "rows", "ranges", "goal_dist", "heading_err", "vel", "prev_cmd", "clearance", "dist",
    "dist_by_row", "log_scale", "range_min", "range_max", "goal_scale", "v_max", "w_max",
    "shaping", "c_progress", "c_heading", "c_clearance", "heading_deadband", "clearance_window",
    "frame", "phi",
)  # fmt: skip


@njit(cache=True)
def step_rewards(
    collided, reached, truncated, phi, phi_next, gamma, terminal_potential_zero,
    goal_reward, collision_penalty, step_penalty,
    reward, base, shaping, outcome, terminated, ep_return, ep_length,
):  # fmt: skip
    """Eq. 10 plus ``gamma * Phi(s') - Phi(s)`` for every environment; ``phi`` becomes
    ``phi_next`` (0 at terminal states if ``terminal_potential_zero``). Collision wins over
    reaching the goal in the same step."""
    for i in range(phi.shape[0]):
        term = collided[i] or reached[i]
        terminated[i] = term
        if collided[i]:
            b = collision_penalty
            outcome[i] = COLLISION
        elif reached[i]:
            b = goal_reward
            outcome[i] = SUCCESS
        else:
            b = step_penalty
            outcome[i] = TIMEOUT if truncated[i] else RUNNING
        base[i] = b
        total = 0.0
        for j in range(3):
            nxt = 0.0 if (terminal_potential_zero and term) else phi_next[i, j]
            f = gamma * nxt - phi[i, j]
            shaping[i, j] = f
            phi[i, j] = nxt
            total += f
        reward[i] = b + total
        ep_return[i] += reward[i]
        ep_length[i] += 1
