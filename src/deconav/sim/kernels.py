"""Compiled hot loop: kinematics, moving discs, collision and lidar for a batch of worlds.

Everything here is numba ``njit`` with ``cache=True`` and works on flat NumPy arrays owned by
:class:`deconav.sim.batch.BatchSim`; the outer loops are ``prange`` over environments, so Python
runs once per batch step, not once per environment.

Randomness uses one SplitMix64 stream per environment (``rng[i]``), so an environment's episode
depends only on its own seed, never on thread scheduling or the batch size.

The lidar stops at the first occupied cell. Where the map's boundary is a few hundred straight
cell sides (every shipped scenario), each beam is intersected with those edges exactly
(:mod:`deconav.sim.edges`); on a map with many more (a noisy scanned floor plan) beams march
through the grid by sphere tracing on the clearance field instead (each step jumps by the
distance to the nearest obstacle, less a cell for safety, then one bisection). Moving discs are
intersected analytically.

The kernels are one file on purpose (it is longer than our usual 500 lines): numba's on-disk
cache is invalidated per source file, so a kernel that called a compiled function from another
file would keep running the old machine code after that file changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Disc motion kinds (DiscSpec.motion); ABSENT: an unused disc row of a layout with fewer discs
# than the batch holds (never active).
BOUNCE, PATROL, WANDER = 0, 1, 2
ABSENT = -1

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_PI = 2.0 * math.pi
_MISS = 1e30  # finite stand-in for "no hit": fast-math may assume there are no infinities
# Fast-math without the no-inf/no-nan assumptions, so NaN and range checks stay exact.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


# ---------------------------------------------------------------------------------------------
# Random numbers


@njit(cache=True, inline="always")
def _uniform(rng, i):
    """Uniform [0, 1) from SplitMix64 stream ``i``."""
    z = rng[i] + _GOLDEN
    rng[i] = z
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _normal(rng, i):
    u1 = 1.0 - _uniform(rng, i)  # (0, 1]
    u2 = _uniform(rng, i)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


# ---------------------------------------------------------------------------------------------
# Map queries


@njit(cache=True, inline="always")
def clearance_at(clear, ox, oy, inv_res, x, y):
    """Bilinear clearance (m) at a world point; 0 off the map."""
    rows, cols = clear.shape
    gx = (x - ox) * inv_res - 0.5
    gy = (y - oy) * inv_res - 0.5
    if gx < -0.5 or gy < -0.5 or gx > cols - 0.5 or gy > rows - 0.5:
        return 0.0
    c0 = min(max(int(math.floor(gx)), 0), cols - 2)
    r0 = min(max(int(math.floor(gy)), 0), rows - 2)
    fx = min(max(gx - c0, 0.0), 1.0)
    fy = min(max(gy - r0, 0.0), 1.0)
    a = clear[r0, c0] * (1.0 - fx) + clear[r0, c0 + 1] * fx
    b = clear[r0 + 1, c0] * (1.0 - fx) + clear[r0 + 1, c0 + 1] * fx
    return a * (1.0 - fy) + b * fy


@njit(cache=True)
def clearance_many(clear, ox, oy, inv_res, xs, ys):
    """Bilinear clearance (m) at many world points (flat arrays), as the simulator reads it."""
    out = np.empty(xs.shape[0])
    for k in range(xs.shape[0]):
        out[k] = clearance_at(clear, ox, oy, inv_res, xs[k], ys[k])
    return out


@njit(cache=True, inline="always")
def _cell_clearance(clear, ox, oy, inv_res, x, y):
    """Clearance of the cell holding (x, y); -1 off the map.

    The clearance field has an occupied frame one cell wide (see :func:`padded_clearance`), so a
    march that starts on the map stops at the frame and never needs this bounds check per step.
    """
    gx = (x - ox) * inv_res
    gy = (y - oy) * inv_res
    rows, cols = clear.shape
    if gx < 0.0 or gy < 0.0 or gx >= cols or gy >= rows:
        return -1.0
    return clear[int(gy), int(gx)]


def march_field(clearance, res):
    """Per cell, the step (in cells) a lidar march may safely take from anywhere in it; 0 in
    obstacles.

    A point of a cell is at most half a diagonal from its centre, and the clearance of a centre
    overestimates the true boundary distance by at most 0.21 cells, so ``clearance - 1 cell`` is
    safe; steps are at least half a cell so a march near a wall still advances.
    """
    steps = np.maximum(clearance / res - 1.0, 0.5)
    return np.ascontiguousarray(np.where(clearance > 0.0, steps, 0.0), dtype=np.float32)


@njit(cache=True)
def _cast_static(march, ox, oy, res, inv_res, x, y, bc, bs, rmax, t, tf, act):
    """Ranges along unit directions ``(bc[b], bs[b])`` to the first occupied cell (or rmax).

    ``march`` is :func:`march_field` of a framed grid. Writes metres into ``t``; ``tf`` and
    ``act`` are scratch rows of the same length. All beams march in lockstep: one march step is
    a dependent chain of loads (latency-bound), so stepping many independent beams in one loop
    lets the CPU overlap them, about 3x faster than one beam after another.
    """
    n_beams = bc.shape[0]
    step = _cell_clearance(march, ox, oy, inv_res, x, y)
    if step <= 0.0:
        for b in range(n_beams):
            t[b] = 0.0  # the sensor itself is inside an obstacle (or off the map)
        return
    # Cell units from here on: g = (x - ox) / res. Inside the occupied frame g >= 1, so int()
    # truncation is floor, and a march that starts on the map ends on it: no bounds checks.
    gx = (x - ox) * inv_res
    gy = (y - oy) * inv_res
    tmax = rmax * inv_res
    for b in range(n_beams):
        tf[b] = 0.0
        t[b] = step
        act[b] = b
    n_act = n_beams
    while n_act > 0:
        kept = 0
        for k in range(n_act):
            b = act[k]
            tb = t[b]
            if tb >= tmax:
                # The last stretch may still hold a wall: check the end point itself.
                t[b] = tmax
                if march[int(gy + tmax * bs[b]), int(gx + tmax * bc[b])] > 0.0:
                    t[b] = -1.0  # no hit
                continue
            sb = march[int(gy + tb * bs[b]), int(gx + tb * bc[b])]
            if sb <= 0.0:
                continue  # hit: the boundary lies in (tf, t]
            tf[b] = tb
            t[b] = tb + sb
            act[kept] = b
            kept += 1
        n_act = kept
    for b in range(n_beams):
        if t[b] < 0.0:
            t[b] = rmax
            continue
        lo = tf[b]
        hi = t[b]
        for _ in range(1):  # one bisection: the last step was half a cell, the error 1/8 cell
            mid = 0.5 * (lo + hi)
            if march[int(gy + mid * bs[b]), int(gx + mid * bc[b])] > 0.0:
                lo = mid
            else:
                hi = mid
        t[b] = 0.5 * (lo + hi) * res


# Largest error of :func:`_atan2_approx` (rad), with margin: 0.0038 measured.
_ATAN_ERR = 0.005


@njit(cache=True, inline="always")
def _atan2_approx(y, x):
    """atan2 within ``_ATAN_ERR``: a rational fit of atan on [0, 1], reflected to the octant.

    About 3x cheaper than ``math.atan2``; used only to choose which beams to test exactly.
    """
    ax = abs(x)
    ay = abs(y)
    if ax >= ay:
        if ax == 0.0:
            return 0.0
        z = ay / ax
        a = z * (0.25 * math.pi + 0.273 * (1.0 - z))
    else:
        z = ax / ay
        a = 0.5 * math.pi - z * (0.25 * math.pi + 0.273 * (1.0 - z))
    if x < 0.0:
        a = math.pi - a
    return -a if y < 0.0 else a


@njit(cache=True, inline="always")
def _cast_edges(
    tile_edges, tile_split, tile_start, tile_geom, x, y, th, windowed, bc, bs, ic, is_, rmax, t,
):  # fmt: skip
    """Exact ranges along ``(bc[b], bs[b])`` to the first occupied cell, from the grid's boundary
    edges (see :mod:`deconav.sim.edges`); ``ic``, ``is_`` are ``1 / bc``, ``1 / bs`` (0 where
    the direction component is 0). Writes metres into ``t``, ``rmax`` for a miss.

    The tile holding (x, y) lists its edges in ``tile_edges`` (rows pos, lo, hi, side), the
    vertical ones (the lines x = pos) before ``tile_split``. A horizontal edge is a vertical one
    with x and y swapped, so one routine serves both. ``windowed`` says the beams are evenly
    spaced, beam b at ``th + 2 pi b / B``: then each edge is tested only against the beams in
    its angular window (a few beams per edge at 360). Otherwise every beam is tested.
    """
    for b in range(bc.shape[0]):
        t[b] = rmax
    cols = int(tile_geom[3])
    rows = int(tile_geom[4])
    tc = min(max(int((x - tile_geom[0]) * tile_geom[2]), 0), cols - 1)
    tr = min(max(int((y - tile_geom[1]) * tile_geom[2]), 0), rows - 1)
    k = tr * cols + tc
    j0, j1, j2 = tile_start[k], tile_split[k], tile_start[k + 1]
    pos, lo, hi, side = tile_edges[0], tile_edges[1], tile_edges[2], tile_edges[3]
    if windowed:
        _edges_windowed(pos, lo, hi, side, j0, j1, x, y, th, False, ic, bs, rmax, t)
        _edges_windowed(pos, lo, hi, side, j1, j2, y, x, th, True, is_, bc, rmax, t)
    else:
        _edges_every_beam(pos, lo, hi, side, j0, j1, x, y, ic, bs, t)
        _edges_every_beam(pos, lo, hi, side, j1, j2, y, x, is_, bc, t)


@njit(cache=True, fastmath=_FAST, inline="always")
def _edges_every_beam(pos, lo, hi, side, j0, j1, u, v, inv, dirs, t):
    """Edges ``j0..j1-1``, each the line ``u = pos`` for ``lo <= v <= hi``, against every beam:
    beam b crosses the line after ``(pos - u) * inv[b]`` metres, at ``v + that * dirs[b]``.

    Branch-free per beam, so the beam loop compiles to vector code; two edges per pass over the
    beams halve the loads and stores of ``t`` (2.2x faster than one edge per pass at 24 beams,
    bitwise the same ranges: the minimum does not depend on the order). An odd last edge is
    paired with itself: testing an edge twice leaves the minimum as it is.
    """
    n_beams = t.shape[0]
    for j in range(j0, j1, 2):
        k = min(j + 1, j1 - 1)
        g0, lo0, hi0, s0 = pos[j] - u, lo[j], hi[j], side[j]
        g1, lo1, hi1, s1 = pos[k] - u, lo[k], hi[k], side[k]
        for b in range(n_beams):
            tt = t[b]
            ib = inv[b]
            tb = g0 * ib
            h = v + tb * dirs[b]
            hit = (s0 * ib > 0.0) & (tb >= 0.0) & (h >= lo0) & (h <= hi0) & (tb < tt)
            tt = tb if hit else tt
            tb = g1 * ib
            h = v + tb * dirs[b]
            hit = (s1 * ib > 0.0) & (tb >= 0.0) & (h >= lo1) & (h <= hi1) & (tb < tt)
            t[b] = tb if hit else tt


@njit(cache=True)
def _edges_windowed(pos, lo, hi, side, j0, j1, u, v, th, swapped, inv, dirs, rmax, t):
    """:func:`_edges_every_beam` for evenly spaced beams: each edge is tested against the beams
    between the bearings of its two ends, found approximately, with a beam of slack each side.
    ``swapped``: the edges are horizontal (u is y), so bearings are atan2(gap, along)."""
    n_beams = t.shape[0]
    spacing = _TWO_PI / n_beams
    slack = 1 + int(_ATAN_ERR / spacing)  # beams each side, so that rounding drops no hit
    for j in range(j0, j1):
        gap, lo_j, hi_j, s = pos[j] - u, lo[j], hi[j], side[j]
        if gap * s < 0.0 or abs(gap) > rmax or lo_j - v > rmax or v - hi_j > rmax:
            continue  # seen from its occupied side, or out of range
        if swapped:
            a0 = _atan2_approx(gap, lo_j - v)
            a1 = _atan2_approx(gap, hi_j - v)
        else:
            a0 = _atan2_approx(lo_j - v, gap)
            a1 = _atan2_approx(hi_j - v, gap)
        span = wrap_angle(a1 - a0)
        first = a0 if span >= 0.0 else a1
        b = int(math.floor(wrap_angle(first - th) / spacing)) - slack
        b = b % n_beams  # once per edge; numba follows Python: never negative
        count = min(int(math.ceil(abs(span) / spacing)) + 2 * slack + 1, n_beams)
        for _ in range(count):
            tb = gap * inv[b]
            h = v + tb * dirs[b]
            if s * inv[b] > 0.0 and tb >= 0.0 and h >= lo_j and h <= hi_j and tb < t[b]:
                t[b] = tb
            b += 1
            if b == n_beams:
                b = 0


@njit(cache=True, inline="always")
def _cast_map(
    march, tile_edges, tile_split, tile_start, tile_geom, ox, oy, res, inv_res,
    x, y, th, beam_cos, beam_sin, windowed, rmax, w, act,
):  # fmt: skip
    """Static-map ranges of the beams at ``th + offsets`` from (x, y), into ``w[2]``
    (``windowed``: the offsets are ``2 pi b / B``, see :func:`_cast_edges`).

    ``w`` is ``(6, beams)`` scratch: rows 0-1 get the beam directions (for the disc casts),
    row 2 the ranges. Exact edge tests when the map has an edge index, else the grid march.
    """
    ct = math.cos(th)
    st = math.sin(th)
    bc = w[0]
    bs = w[1]
    t = w[2]
    for b in range(beam_cos.shape[0]):
        bc[b] = ct * beam_cos[b] - st * beam_sin[b]
        bs[b] = st * beam_cos[b] + ct * beam_sin[b]
    if tile_geom[3] == 0.0:  # no edge index: march the grid
        _cast_static(march, ox, oy, res, inv_res, x, y, bc, bs, rmax, t, w[3], act)
        return
    if _cell_clearance(march, ox, oy, inv_res, x, y) <= 0.0:
        for b in range(bc.shape[0]):
            t[b] = 0.0  # the sensor itself is inside an obstacle (or off the map)
        return
    ic = w[4]
    is_ = w[5]
    for b in range(bc.shape[0]):
        ic[b] = 1.0 / bc[b] if bc[b] != 0.0 else 0.0
        is_[b] = 1.0 / bs[b] if bs[b] != 0.0 else 0.0
    _cast_edges(
        tile_edges, tile_split, tile_start, tile_geom, x, y, th, windowed, bc, bs, ic, is_,
        rmax, t,
    )  # fmt: skip


@njit(cache=True, inline="always")
def _cast_disc_beams(x, y, bc, bs, cx, cy, r, t):
    """Shorten ranges ``t`` where beams ``(bc, bs)`` from (x, y) hit the disc (cx, cy, r) first."""
    fx = x - cx
    fy = y - cy
    cc = fx * fx + fy * fy - r * r
    if cc <= 0.0:
        for b in range(bc.shape[0]):
            t[b] = 0.0  # the sensor is inside the disc
        return
    for b in range(bc.shape[0]):
        p = fx * bc[b] + fy * bs[b]  # negative when the beam points toward the centre
        disc = p * p - cc
        if p < 0.0 and disc >= 0.0:
            hit = -p - math.sqrt(disc)
            if hit < t[b]:
                t[b] = hit


# Above this many beams a disc is tested only against the beams in its angular window (one
# atan2 and asin per disc); below it testing every beam is cheaper.
WINDOW_BEAMS = 64


@njit(cache=True)
def _cast_disc_window(x, y, th, bc, bs, cx, cy, r, rmax, t):
    """:func:`_cast_disc_beams` for evenly spaced beams (beam b at ``th + 2 pi b / B``): only the
    beams within the disc's angular half-width ``asin(r / d)`` of its bearing can hit it."""
    n_beams = bc.shape[0]
    dx = cx - x
    dy = cy - y
    d = math.hypot(dx, dy)
    if d <= r:
        for b in range(n_beams):
            t[b] = 0.0  # the sensor is inside the disc
        return
    if d - r >= rmax:
        return  # out of range: every beam already reads at most rmax
    half = math.asin(r / d)
    spacing = _TWO_PI / n_beams
    bearing = math.atan2(dy, dx) - th
    k0 = int(math.floor((bearing - half) / spacing)) - 1  # one beam of slack each side, so
    k1 = int(math.ceil((bearing + half) / spacing)) + 1  # rounding never drops a tangent hit
    count = min(k1 - k0 + 1, n_beams)
    fx = -dx
    fy = -dy
    cc = d * d - r * r
    for j in range(count):
        b = (k0 + j) % n_beams  # numba follows Python: never negative
        p = fx * bc[b] + fy * bs[b]
        disc = p * p - cc
        if p < 0.0 and disc >= 0.0:
            hit = -p - math.sqrt(disc)
            if hit < t[b]:
                t[b] = hit


@njit(cache=True, inline="always")
def wrap_angle(a):
    """``a`` wrapped to [-pi, pi). Angles here are at most a turn or two out, so subtracting
    turns beats a floating-point modulo; far-out (or non-finite) values take the modulo."""
    if -math.pi <= a < math.pi:
        return a
    if -3.0 * math.pi <= a < 3.0 * math.pi:
        a = a - _TWO_PI if a >= math.pi else a + _TWO_PI
        if -math.pi <= a < math.pi:
            return a
    return (a + math.pi) % _TWO_PI - math.pi


# ---------------------------------------------------------------------------------------------
# Per-environment pieces shared by step and reset


@njit(cache=True)
def _sense(
    i, slot, pose, goal, clear, march, tile_edges, tile_split, tile_start, tile_geom,
    ox, oy, res, inv_res,
    disc_pos, disc_active, disc_radius,
    beam_cos, beam_sin, range_min, range_max, noise_std, dropout, rng, work, act,
    ranges, clearance, goal_dist, heading_err,
):  # fmt: skip
    """Observe environment ``i`` into ``ranges[i]``, ``clearance[i]``, ``goal_dist[i]`` and
    ``heading_err[i]``, with ``work[slot]`` and ``act[slot]`` as the lidar's scratch: one row
    per chunk of environments stays in L1 (a row per environment cost about 2 % at 256)."""
    x = pose[i, 0]
    y = pose[i, 1]
    th = pose[i, 2]
    n_disc = disc_pos.shape[1]
    cl = clearance_at(clear, ox, oy, inv_res, x, y)
    for m in range(n_disc):
        if disc_active[i, m]:
            dx, dy, r = x - disc_pos[i, m, 0], y - disc_pos[i, m, 1], disc_radius[i, m]
            if dx * dx + dy * dy > (cl + r) * (cl + r) * (1.0 + 1e-9):
                continue  # farther than the walls: hypot - r >= cl (the margin covers rounding)
            dd = math.hypot(dx, dy) - r
            if dd < cl:
                cl = dd
    clearance[i] = max(cl, 0.0)
    dx = goal[i, 0] - x
    dy = goal[i, 1] - y
    goal_dist[i] = math.hypot(dx, dy)
    heading_err[i] = wrap_angle(math.atan2(dy, dx) - th)
    windowed = beam_cos.shape[0] >= WINDOW_BEAMS
    _cast_map(
        march, tile_edges, tile_split, tile_start, tile_geom, ox, oy, res, inv_res,
        x, y, th, beam_cos, beam_sin, windowed, range_max, work[slot], act[slot],
    )  # fmt: skip
    bc = work[slot, 0]
    bs = work[slot, 1]
    t = work[slot, 2]
    for m in range(n_disc):
        if disc_active[i, m]:
            cx, cy, r = disc_pos[i, m, 0], disc_pos[i, m, 1], disc_radius[i, m]
            if windowed:
                _cast_disc_window(x, y, th, bc, bs, cx, cy, r, range_max, t)
            else:
                _cast_disc_beams(x, y, bc, bs, cx, cy, r, t)
    for b in range(beam_cos.shape[0]):
        r = t[b]
        if noise_std > 0.0 and r < range_max:
            r += noise_std * _normal(rng, i)
        if dropout > 0.0 and _uniform(rng, i) < dropout:
            r = range_max  # no return, as a real scanner reports a dropped beam
        ranges[i, b] = min(max(r, range_min), range_max)


@njit(cache=True, inline="always")
def _disc_clear(clear, ox, oy, inv_res, x, y, r):
    return clearance_at(clear, ox, oy, inv_res, x, y) >= r


@njit(cache=True)
def bounce(i, m, clear, ox, oy, res, inv_res, disc_pos, disc_vel, r, dt):
    """Move a disc at constant velocity; reflect off the static map (it never enters a wall)."""
    x = disc_pos[i, m, 0]
    y = disc_pos[i, m, 1]
    nx = x + disc_vel[i, m, 0] * dt
    ny = y + disc_vel[i, m, 1] * dt
    if _disc_clear(clear, ox, oy, inv_res, nx, ny, r):
        disc_pos[i, m, 0] = nx
        disc_pos[i, m, 1] = ny
        return
    # Reflect about the wall normal, estimated from the clearance gradient at the new point.
    h = res
    gx = clearance_at(clear, ox, oy, inv_res, nx + h, ny) - clearance_at(
        clear, ox, oy, inv_res, nx - h, ny
    )
    gy = clearance_at(clear, ox, oy, inv_res, nx, ny + h) - clearance_at(
        clear, ox, oy, inv_res, nx, ny - h
    )
    norm = math.hypot(gx, gy)
    vx = disc_vel[i, m, 0]
    vy = disc_vel[i, m, 1]
    if norm > 1e-12:
        gx /= norm
        gy /= norm
        dot = vx * gx + vy * gy
        if dot < 0.0:
            vx -= 2.0 * dot * gx
            vy -= 2.0 * dot * gy
        else:  # grazing a corner: turn back
            vx, vy = -vx, -vy
    else:
        vx, vy = -vx, -vy
    # In a corner the reflected step can be blocked too: then back the way it came, then sideways
    # (without this a disc could stay wedged for good, its velocity flipping between two walls).
    ux = disc_vel[i, m, 0]
    uy = disc_vel[i, m, 1]
    for k in range(4):
        if k == 1:
            vx, vy = -ux, -uy
        elif k == 2:
            vx, vy = -uy, ux
        elif k == 3:
            vx, vy = uy, -ux
        nx = x + vx * dt
        ny = y + vy * dt
        if _disc_clear(clear, ox, oy, inv_res, nx, ny, r):
            disc_vel[i, m, 0] = vx
            disc_vel[i, m, 1] = vy
            disc_pos[i, m, 0] = nx
            disc_pos[i, m, 1] = ny
            return
    disc_vel[i, m, 0] = -ux  # boxed in this step: try the way back first next time
    disc_vel[i, m, 1] = -uy


@njit(cache=True)
def _sample_point(cands, rng, i, res):
    """A uniform point inside a random candidate cell (cells are ``res`` wide)."""
    k = int(_uniform(rng, i) * cands.shape[0])
    if k >= cands.shape[0]:
        k = cands.shape[0] - 1
    return (
        cands[k, 0] + (_uniform(rng, i) - 0.5) * res,
        cands[k, 1] + (_uniform(rng, i) - 0.5) * res,
    )


# ---------------------------------------------------------------------------------------------
# Batch kernels


@njit(cache=True, fastmath=_FAST)
def unicycle_step(x, y, th, v, w, cmd_v, cmd_w, dt, v_max, w_max, dv_max, dw_max):
    """One control period of the robot: ``(x, y, theta, v, w)`` after the command.

    The command is clipped to the velocity limits and, from the current ``(v, w)``, to the
    acceleration limits (``dv_max``, ``dw_max`` per period); the pose follows the exact unicycle
    arc (a line when w = 0). Theta is not wrapped. The simulator and the lookahead
    (:mod:`deconav.envs.lookahead`) both step with this."""
    v = min(max(min(max(cmd_v, 0.0), v_max), v - dv_max), v + dv_max)
    w = min(max(min(max(cmd_w, -w_max), w_max), w - dw_max), w + dw_max)
    if abs(w) > 1e-9:
        th2 = th + w * dt
        x += v / w * (math.sin(th2) - math.sin(th))
        y -= v / w * (math.cos(th2) - math.cos(th))
        return x, y, th2, v, w
    return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th, v, w


@njit(cache=True, fastmath=_FAST)
def _step_envs(
    lo, hi, cmd, pose, vel, goal, steps, rng, path_len, min_clear,
    env_slot, clear, march, tile_edges, tile_split, tile_start, tile_geom, origin, res, inv_res,
    v_max, w_max, dv_max, dw_max, dt, collision_radius, goal_tol, max_steps,
    disc_pos, disc_vel, disc_wp_idx, disc_active, disc_appear, disc_speed,
    disc_kind, disc_radius, disc_wp, disc_wp_count, disc_turn_std,
    beam_cos, beam_sin, range_min, range_max, noise_std, dropout, work, act,
    ranges, clearance, goal_dist, heading_err, collided, reached, truncated,
):  # fmt: skip
    """Advance environments ``lo..hi-1`` by one control period and sense their new state.

    ``cmd[i] = (v, w)`` in m/s and rad/s, already validated; it is clipped to the limits here.
    The static map of environment ``i`` is slot ``env_slot[i]`` of the stacks ``clear``,
    ``march``, ``tile_*`` and ``origin`` (one slot for a single-map batch); the disc specs
    (``disc_kind`` ... ``disc_wp_count``) are per environment, ``[i, m]``.
    """
    for i in range(lo, hi):
        n_disc = disc_pos.shape[1]
        s = env_slot[i]
        clear_s, ox, oy = clear[s], origin[s, 0], origin[s, 1]
        x, y, th2, v, w = unicycle_step(
            pose[i, 0], pose[i, 1], pose[i, 2], vel[i, 0], vel[i, 1], cmd[i, 0], cmd[i, 1],
            dt, v_max, w_max, dv_max, dw_max,
        )  # fmt: skip
        vel[i, 0] = v
        vel[i, 1] = w
        path_len[i] += v * dt  # arc length driven
        pose[i, 0] = x
        pose[i, 1] = y
        pose[i, 2] = wrap_angle(th2)
        steps[i] += 1

        # Moving and appearing obstacles.
        for m in range(n_disc):
            r = disc_radius[i, m]
            if not disc_active[i, m]:
                if disc_appear[i, m] >= 0 and steps[i] >= disc_appear[i, m]:
                    # Material is not dropped onto the robot: wait until it has moved away.
                    if (
                        math.hypot(x - disc_pos[i, m, 0], y - disc_pos[i, m, 1])
                        > r + collision_radius + 0.3
                    ):
                        disc_active[i, m] = True
                continue
            kind = disc_kind[i, m]
            if kind == PATROL:
                k = disc_wp_idx[i, m]
                tx = disc_wp[i, m, k, 0] - disc_pos[i, m, 0]
                ty = disc_wp[i, m, k, 1] - disc_pos[i, m, 1]
                dist = math.hypot(tx, ty)
                hop = disc_speed[i, m] * dt
                if dist <= hop:
                    disc_pos[i, m, 0] = disc_wp[i, m, k, 0]
                    disc_pos[i, m, 1] = disc_wp[i, m, k, 1]
                    disc_wp_idx[i, m] = (k + 1) % disc_wp_count[i, m]
                    if dist == 0.0:  # a repeated waypoint: pausing there (a worker at work)
                        disc_vel[i, m, 0] = 0.0
                        disc_vel[i, m, 1] = 0.0
                elif dist > 0.0:
                    disc_pos[i, m, 0] += tx / dist * hop
                    disc_pos[i, m, 1] += ty / dist * hop
                    disc_vel[i, m, 0] = tx / dist * disc_speed[i, m]
                    disc_vel[i, m, 1] = ty / dist * disc_speed[i, m]
            elif kind == BOUNCE or kind == WANDER:
                if kind == WANDER:
                    vx = disc_vel[i, m, 0]
                    vy = disc_vel[i, m, 1]
                    turn = disc_turn_std[i, m] * math.sqrt(dt) * _normal(rng, i)
                    ang = math.atan2(vy, vx) + turn
                    sp = disc_speed[i, m]
                    disc_vel[i, m, 0] = sp * math.cos(ang)
                    disc_vel[i, m, 1] = sp * math.sin(ang)
                bounce(i, m, clear_s, ox, oy, res, inv_res, disc_pos, disc_vel, r, dt)

        _sense(
            i, lo, pose, goal, clear_s, march[s], tile_edges[s], tile_split[s], tile_start[s],
            tile_geom[s], ox, oy, res, inv_res, disc_pos, disc_active, disc_radius,
            beam_cos, beam_sin, range_min, range_max, noise_std, dropout, rng, work, act,
            ranges, clearance, goal_dist, heading_err,
        )  # fmt: skip
        if clearance[i] < min_clear[i]:
            min_clear[i] = clearance[i]
        collided[i] = clearance[i] < collision_radius
        reached[i] = (not collided[i]) and goal_dist[i] < goal_tol
        truncated[i] = (not collided[i]) and (not reached[i]) and steps[i] >= max_steps


#: The parameters of :func:`_step_envs` after ``lo, hi``, in order: the drivers take them as
#: ``*args``, and callers build the tuple by name with :func:`kernel_args` (a test checks this
#: list against the signature: two arrays of one type swapped would compile silently).
STEP_ARGS = (
    "cmd", "pose", "vel", "goal", "steps", "rng", "path_len", "min_clear",
    "env_slot", "clear", "march", "tile_edges", "tile_split", "tile_start", "tile_geom", "origin",
    "res", "inv_res", "v_max", "w_max", "dv_max", "dw_max", "dt", "collision_radius", "goal_tol",
    "max_steps",
    "disc_pos", "disc_vel", "disc_wp_idx", "disc_active", "disc_appear", "disc_speed",
    "disc_kind", "disc_radius", "disc_wp", "disc_wp_count", "disc_turn_std",
    "beam_cos", "beam_sin", "range_min", "range_max", "noise_std", "dropout", "work", "act",
    "ranges", "clearance", "goal_dist", "heading_err", "collided", "reached", "truncated",
)  # fmt: skip


def kernel_args(names: tuple[str, ...], values: dict) -> tuple:
    """``values[name]`` for each of ``names``, in order: a kernel's positional arguments matched
    by name (a missing one raises ``KeyError`` naming it)."""
    return tuple(values[name] for name in names)


# The drivers below run a body over a batch, on numba's thread pool or on the calling thread.
# Both exist because a parallel launch costs more than it saves for a few environments (4x at
# N = 1), and switching the pool to one thread per call (set_num_threads) costs as much again.
# The bodies take a range of environments, not one: a call with ~50 array arguments costs
# reference counting on every array, which per environment cost 10-14 % at 24 beams (numba will
# not inline a call of more than 30 arguments, and a tuple-argument inline lost flags on the
# pool). The caller picks ``chunks``, a few per thread (numba.get_num_threads() inside a kernel
# would stop it from being cached). Arguments are the body's, after the range.


@njit(cache=True, inline="always")
def _chunk_bounds(n, c, chunks):
    return c * n // chunks, (c + 1) * n // chunks


@njit(cache=True, parallel=True, fastmath=_FAST)
def step_kernel(chunks, *args):
    """:func:`_step_envs` for every environment, in parallel, as ``chunks`` ranges."""
    n = args[0].shape[0]
    for c in prange(chunks):
        lo, hi = _chunk_bounds(n, c, chunks)
        _step_envs(lo, hi, *args)


@njit(cache=True, fastmath=_FAST)
def step_kernel_serial(chunks, *args):
    """:func:`_step_envs` for every environment, on this thread (``chunks`` is ignored)."""
    _step_envs(0, args[0].shape[0], *args)


@njit(cache=True, parallel=True, fastmath=_FAST)
def step_rows_kernel(chunks, rows, *args):
    """:func:`_step_envs` for environments ``rows`` (indices) only, in parallel, as ``chunks``
    ranges of ``rows``; the others stand as they are. No serial twin: one compiled on this
    thread alone rounded the clearance differently in the last bit (fastmath contracts by
    context), this one gives the full step's values bitwise (tested)."""
    n = rows.shape[0]
    for c in prange(chunks):
        lo, hi = _chunk_bounds(n, c, chunks)
        for k in range(lo, hi):
            _step_envs(rows[k], rows[k] + 1, *args)


@njit(cache=True)
def _reset_envs(
    rows, lo, hi, pose, vel, goal, steps, rng, path_len, min_clear,
    env_slot, clear, march, tile_edges, tile_split, tile_start, tile_geom, origin, res, inv_res,
    cands, cand_range, min_goal_dist, spawn_clearance, goal_tol,
    collision_radius,
    disc_pos, disc_vel, disc_wp_idx, disc_active, disc_appear, disc_speed,
    disc_kind, disc_radius, disc_wp, disc_wp_count, disc_speed_lo, disc_speed_hi,
    disc_appear_lo, disc_appear_hi,
    beam_cos, beam_sin, range_min, range_max, noise_std, dropout, work, act,
    ranges, clearance, goal_dist, heading_err, collided, reached, truncated,
):  # fmt: skip
    """Start a new episode in environments ``rows[lo:hi]``, then sense them.

    Order: moving obstacles first, then a start clear of them, then a goal at least
    ``min_goal_dist`` away. Start and goal cells come from the reachable free space (the
    candidates were prepared by :class:`BatchSim`: rows ``cand_range[slot, kind]`` of
    ``cands[slot]``, kinds start, goal, disc), so every episode can be solved. A disc of kind
    ``ABSENT`` stays inactive and draws no random numbers.
    The static map of environment ``i`` is slot ``env_slot[i]`` of the stacks ``clear``,
    ``march``, ``tile_*`` and ``origin`` (one slot for a single-map batch); the disc specs
    (``disc_kind`` ... ``disc_wp_count``) are per environment, ``[i, m]``.
    """
    for k in range(lo, hi):
        i = rows[k]
        n_disc = disc_pos.shape[1]
        s = env_slot[i]
        clear_s, ox, oy = clear[s], origin[s, 0], origin[s, 1]
        start_cands = cands[s, cand_range[s, 0, 0] : cand_range[s, 0, 1]]
        goal_cands = cands[s, cand_range[s, 1, 0] : cand_range[s, 1, 1]]
        disc_cands = cands[s, cand_range[s, 2, 0] : cand_range[s, 2, 1]]
        for m in range(n_disc):
            if disc_kind[i, m] == ABSENT:
                disc_active[i, m] = False
                disc_appear[i, m] = -1
                continue
            r = disc_radius[i, m]
            lo_v, hi_v = disc_speed_lo[i, m], disc_speed_hi[i, m]
            sp = lo_v + (hi_v - lo_v) * _uniform(rng, i)
            disc_speed[i, m] = sp
            if disc_kind[i, m] == PATROL:
                wp, n_wp = disc_wp[i, m], disc_wp_count[i, m]
                k = int(_uniform(rng, i) * n_wp) % n_wp
                k2 = (k + 1) % n_wp
                f = _uniform(rng, i)
                disc_pos[i, m, 0] = wp[k, 0] + f * (wp[k2, 0] - wp[k, 0])
                disc_pos[i, m, 1] = wp[k, 1] + f * (wp[k2, 1] - wp[k, 1])
                disc_wp_idx[i, m] = k2
                disc_vel[i, m, 0] = 0.0
                disc_vel[i, m, 1] = 0.0
            else:
                px, py = disc_cands[0, 0], disc_cands[0, 1]
                for _ in range(100):
                    px, py = _sample_point(disc_cands, rng, i, res)
                    if clearance_at(clear_s, ox, oy, inv_res, px, py) >= r:
                        break
                disc_pos[i, m, 0] = px
                disc_pos[i, m, 1] = py
                ang = _TWO_PI * _uniform(rng, i)
                disc_vel[i, m, 0] = sp * math.cos(ang)
                disc_vel[i, m, 1] = sp * math.sin(ang)
            if disc_appear_lo[i, m] >= 0:
                span = disc_appear_hi[i, m] - disc_appear_lo[i, m] + 1
                disc_appear[i, m] = disc_appear_lo[i, m] + int(_uniform(rng, i) * span)
                disc_active[i, m] = False
            else:
                disc_appear[i, m] = -1
                disc_active[i, m] = True

        # Start: clear of the static map (by construction) and of every present disc.
        sx, sy = _sample_point(start_cands, rng, i, res)  # also defines sx, sy for numba
        for _ in range(1000):
            sx, sy = _sample_point(start_cands, rng, i, res)
            ok = clearance_at(clear_s, ox, oy, inv_res, sx, sy) >= spawn_clearance
            for m in range(n_disc):
                if disc_active[i, m]:
                    gap = math.hypot(sx - disc_pos[i, m, 0], sy - disc_pos[i, m, 1])
                    if gap < disc_radius[i, m] + spawn_clearance + 0.2:
                        ok = False
            if ok:
                break
        gx, gy = sx, sy
        best = -1.0
        for _ in range(1000):
            cx, cy = _sample_point(goal_cands, rng, i, res)
            if clearance_at(clear_s, ox, oy, inv_res, cx, cy) < spawn_clearance:
                continue
            dd = math.hypot(cx - sx, cy - sy)
            if dd > best:
                best = dd
                gx, gy = cx, cy
            if dd >= min_goal_dist:
                break
        goal[i, 0] = gx
        goal[i, 1] = gy
        pose[i, 0] = sx
        pose[i, 1] = sy
        pose[i, 2] = _TWO_PI * _uniform(rng, i) - math.pi
        vel[i, 0] = 0.0
        vel[i, 1] = 0.0
        steps[i] = 0
        path_len[i] = 0.0
        # Appearing material never lands on the goal (the episode must stay solvable): material
        # dropped at a spot of its own (a patrol disc) is not dropped this episode, as another
        # cell could be a door; other appearing discs move to another free cell.
        for m in range(n_disc):
            if disc_appear[i, m] >= 0:
                for _ in range(100):
                    gap = math.hypot(gx - disc_pos[i, m, 0], gy - disc_pos[i, m, 1])
                    if gap > disc_radius[i, m] + goal_tol + collision_radius + 0.1:
                        break
                    if disc_kind[i, m] == PATROL:
                        disc_appear[i, m] = -1
                        break
                    px, py = _sample_point(disc_cands, rng, i, res)
                    disc_pos[i, m, 0] = px
                    disc_pos[i, m, 1] = py

        _sense(
            i, rows[lo], pose, goal, clear_s, march[s], tile_edges[s], tile_split[s],
            tile_start[s], tile_geom[s], ox, oy, res, inv_res, disc_pos, disc_active, disc_radius,
            beam_cos, beam_sin, range_min, range_max, noise_std, dropout, rng, work, act,
            ranges, clearance, goal_dist, heading_err,
        )  # fmt: skip
        min_clear[i] = clearance[i]
        collided[i] = False
        reached[i] = False
        truncated[i] = False


#: The parameters of :func:`_reset_envs` after ``rows, lo, hi``, in order (see ``STEP_ARGS``).
RESET_ARGS = (
    "pose", "vel", "goal", "steps", "rng", "path_len", "min_clear",
    "env_slot", "clear", "march", "tile_edges", "tile_split", "tile_start", "tile_geom", "origin",
    "res", "inv_res", "cands", "cand_range", "min_goal_dist", "spawn_clearance",
    "goal_tol", "collision_radius",
    "disc_pos", "disc_vel", "disc_wp_idx", "disc_active", "disc_appear", "disc_speed",
    "disc_kind", "disc_radius", "disc_wp", "disc_wp_count", "disc_speed_lo", "disc_speed_hi",
    "disc_appear_lo", "disc_appear_hi",
    "beam_cos", "beam_sin", "range_min", "range_max", "noise_std", "dropout", "work", "act",
    "ranges", "clearance", "goal_dist", "heading_err", "collided", "reached", "truncated",
)  # fmt: skip


@njit(cache=True, parallel=True)
def reset_kernel(chunks, rows, *args):
    """:func:`_reset_envs` for environments ``rows`` (indices), in parallel, as ``chunks``
    ranges."""
    n = rows.shape[0]
    for c in prange(chunks):
        lo, hi = _chunk_bounds(n, c, chunks)
        _reset_envs(rows, lo, hi, *args)


@njit(cache=True)
def reset_kernel_serial(chunks, rows, *args):
    """:func:`_reset_envs` for environments ``rows`` (indices), on this thread (``chunks`` is
    ignored)."""
    _reset_envs(rows, 0, rows.shape[0], *args)


@njit(cache=True, parallel=True, fastmath=_FAST)
def scan_kernel(
    xs, ys, thetas, march, tile_edges, tile_split, tile_start, tile_geom,
    ox, oy, res, inv_res, disc_xy, disc_r, beam_cos, beam_sin, range_max, work, act, out,
):  # fmt: skip
    """Noise-free scans from arbitrary poses against the static map and fixed discs (for tests,
    planners and rendering). ``work`` is ``(len(xs), 6, beams)`` scratch, ``act`` ``(len(xs),
    beams)``."""
    for i in prange(xs.shape[0]):
        _cast_map(
            march, tile_edges, tile_split, tile_start, tile_geom, ox, oy, res, inv_res,
            xs[i], ys[i], thetas[i], beam_cos, beam_sin, False, range_max, work[i], act[i],
        )  # fmt: skip
        bc = work[i, 0]
        bs = work[i, 1]
        t = work[i, 2]
        for m in range(disc_xy.shape[0]):
            _cast_disc_beams(xs[i], ys[i], bc, bs, disc_xy[m, 0], disc_xy[m, 1], disc_r[m], t)
        for b in range(beam_cos.shape[0]):
            out[i, b] = t[b]
