"""Property tests of BatchSim: collisions, moving discs, determinism, episode starts, kinematics.

Truth is computed here independently of the simulator: exact point-to-cell-square distances on
the occupancy grid (a k-d tree over occupied cells, not the clearance field), analytic disc
distances, a fine Runge-Kutta integration of the unicycle and scipy connectivity labels.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.spatial import cKDTree

from deconav.envs.scenario import load_scenario
from deconav.errors import DecoNavError
from deconav.sim import BatchSim, EpisodeSpec, RobotSpec, WorldSpec, rasterize, set_sim_threads

SCENARIOS = ("env1-static", "env1-dynamic", "env2-static", "env2-dynamic")


@functools.cache
def world_of(name: str) -> WorldSpec:
    return load_scenario(name).world


@functools.cache
def sim_of(name: str, n: int, slot: int = 0) -> BatchSim:
    """Shared simulators (re-seeded by each test): building them is the slow part."""
    return BatchSim(world_of(name), n, seed=0)


class StaticTruth:
    """Exact distance from points to the union of occupied cell squares (off the map = 0).

    Distances beyond ``cap`` (m) are reported as ``cap``: the tests only look at near obstacles.
    """

    def __init__(self, grid, cap=0.5):
        self.res = res = grid.resolution
        self.cap = cap
        occ = np.pad(grid.occupied, 1, constant_values=True)  # off the map counts as occupied
        self.ox, self.oy = grid.origin[0] - res, grid.origin[1] - res
        self.shape = occ.shape
        rows, cols = np.nonzero(occ)
        self.x0 = self.ox + cols * res  # lower-left corners of occupied squares
        self.y0 = self.oy + rows * res
        self.tree = cKDTree(np.c_[self.x0 + 0.5 * res, self.y0 + 0.5 * res])

    def __call__(self, x, y):
        x = np.atleast_1d(np.asarray(x, float))
        y = np.atleast_1d(np.asarray(y, float))
        dc, idx = self.tree.query(np.c_[x, y], k=32)
        # A square's distance is its centre's distance less 0.5..0.71 cells, so only centres
        # within 0.21 cells of the nearest one can hold the nearest square.
        near = dc[:, 0] < self.cap + self.res
        assert np.all(dc[near, -1] > dc[near, 0] + 0.21 * self.res), "raise k"
        x0, y0 = self.x0[idx], self.y0[idx]
        dx = np.maximum(np.maximum(x0 - x[:, None], x[:, None] - x0 - self.res), 0.0)
        dy = np.maximum(np.maximum(y0 - y[:, None], y[:, None] - y0 - self.res), 0.0)
        d = np.minimum(np.hypot(dx, dy).min(axis=1), self.cap)
        w, h = self.shape[1] * self.res, self.shape[0] * self.res
        off = (x < self.ox) | (y < self.oy) | (x >= self.ox + w) | (y >= self.oy + h)
        return np.where(off, 0.0, d)


@functools.cache
def truth_of(name: str) -> StaticTruth:
    return StaticTruth(world_of(name).grid)


def disc_gaps(sim: BatchSim) -> np.ndarray:
    """(n, m) distance from each robot centre to each active disc's edge (inf if inactive)."""
    d = np.hypot(*(sim.pose[:, None, :2] - sim.disc_pos).transpose(2, 0, 1)) - sim.disc_radius
    return np.where(sim.disc_active, d, np.inf)


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------
# Collisions and moving discs


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    cmd_seed=st.integers(0, 2**31 - 1),
    v_lo=st.floats(0.0, 0.3),
    w_scale=st.floats(0.0, 4.0),
)
def test_no_step_ends_inside_an_obstacle_unreported(seed, cmd_seed, v_lo, w_scale):
    name = "env2-dynamic"
    sim, truth = sim_of(name, 8), truth_of(name)
    cr = sim.world.robot.collision_radius
    half = 0.5 * sim.res
    sim.seed(seed)
    sim.reset()
    rng = np.random.default_rng(cmd_seed)
    hist_min = sim.clearance.copy()
    for _ in range(60):
        cmd = np.c_[rng.uniform(v_lo, 0.3, 8), rng.uniform(-w_scale, w_scale, 8)]
        sim.step(cmd)
        static = truth(sim.pose[:, 0], sim.pose[:, 1])
        discs = disc_gaps(sim).min(axis=1, initial=np.inf)
        # Inside an obstacle (static map within half a cell, discs exactly): reported.
        must = (static < cr - half) | (discs < cr)
        assert np.all(sim.collided[must]), (sim.pose[must], static[must], discs[must])
        # And no phantom collisions well clear of everything.
        free = (static > cr + 2 * half) & (discs > cr + 1e-9)
        assert not np.any(sim.collided[free])
        # clearance is the distance to the nearest obstacle, min_clear its running minimum.
        near = np.maximum(np.minimum(static, discs), 0.0)
        close = near < 0.45
        np.testing.assert_allclose(sim.clearance[close], near[close], atol=sim.res)
        hist_min = np.minimum(hist_min, sim.clearance)
        np.testing.assert_allclose(sim.min_clear, hist_min)
        done = sim.collided | sim.reached | sim.truncated
        if done.any():
            sim.reset(done)
            assert not sim.collided[done].any() and np.all(sim.steps[done] == 0)
            hist_min[done] = sim.clearance[done]


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_driving_straight_ends_in_a_collision_at_contact(seed):
    """In a closed 5 m room a straight full-speed run must collide within 7.1 m (33 s), and the
    first reported collision is at contact with a wall, a block or a disc."""
    name = "env2-dynamic"
    sim, truth = sim_of(name, 8), truth_of(name)
    cr, half = sim.world.robot.collision_radius, 0.5 * sim.res
    sim.seed(seed)
    sim.reset()
    sim.goal[:] = 100.0  # never reached
    first = np.full(8, -1)
    for k in range(170):
        sim.step(np.tile([1.0, 0.0], (8, 1)))  # clipped to v_max
        new = sim.collided & (first < 0)
        first[new] = k
        if new.any():
            static = truth(sim.pose[new, 0], sim.pose[new, 1])
            discs = disc_gaps(sim)[new].min(axis=1, initial=np.inf)
            # Reported no later than one step past contact: the robot closes in by at most
            # v_max * dt per step, a disc by at most 0.3 m/s * dt more.
            dt = sim.world.episode.dt
            closing = sim.world.robot.v_max * dt + 0.3 * dt
            contact = np.minimum(static - cr - half, discs - cr)
            assert np.all(contact < 0.0)
            assert np.all(contact > -closing - 2 * half)
        if (first >= 0).all():
            break
    assert (first >= 0).all(), "a robot drove 7.5 m straight through a closed room"
    assert not sim.truncated.any() and not sim.reached.any()


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
@example(seed=2**31 - 1)  # a disc wedged in a corner once stood still here for good
def test_moving_discs_stay_in_the_room_and_out_of_walls(seed):
    name = "env2-dynamic"
    sim, truth = sim_of(name, 8), truth_of(name)
    sim.seed(seed)
    sim.reset()
    r = np.broadcast_to(sim.disc_radius, sim.disc_active.shape)
    start = sim.disc_pos.copy()
    travelled = np.zeros(sim.disc_active.shape)
    for _ in range(250):
        before = sim.disc_pos.copy()
        sim.step(np.zeros((8, 2)))  # a parked robot: the discs do the moving
        travelled += np.hypot(*(sim.disc_pos - before).transpose(2, 0, 1))
        act = sim.disc_active
        pos = sim.disc_pos[act]
        assert np.all(np.abs(pos) < 2.5 - 0.1)  # inner faces of the room at +-2.5 m
        clear = truth(pos[:, 0], pos[:, 1])
        assert np.all(clear >= r[act] - sim.res), pos[clear < r[act] - sim.res]
    assert np.all(sim.disc_active)
    # Every disc moved (speeds are 0.1..0.3 m/s) and no faster than its top speed.
    assert np.all(travelled > 1.0)  # at least 10 s of the 50 s at the slowest speed
    assert np.all(travelled <= 0.3 * 0.2 * 250 + 1e-9)
    assert not np.allclose(start, sim.disc_pos)


# --------------------------------------------------------------------------------------------
# Determinism


def run(sim: BatchSim, seed, steps=25, cmd_seed=0):
    sim.seed(seed)
    sim.reset()
    rng = np.random.default_rng(cmd_seed)
    n = sim.num_envs
    out = []
    for _ in range(steps):
        # Every env gets the same command, drawn independently of the batch size.
        cmd = np.tile([rng.uniform(0.0, 0.25), rng.uniform(-3.0, 3.0)], (n, 1))
        sim.step(cmd)
        out.append(
            {k: getattr(sim, k).copy() for k in
             ("pose", "goal", "ranges", "disc_pos", "collided", "reached", "path_len")}
        )  # fmt: skip
        sim.reset(sim.collided | sim.reached | sim.truncated)  # an all-False mask is a no-op
        out[-1]["after_reset"] = (sim.pose.copy(), sim.goal.copy(), sim.disc_pos.copy())
    return out


def same(a, b, env_a=slice(None), env_b=slice(None)):
    assert len(a) == len(b)
    for sa, sb in zip(a, b, strict=True):
        assert sa.keys() == sb.keys()
        for key in sa:
            va, vb = sa[key], sb[key]
            if key == "after_reset":
                for xa, xb in zip(va, vb, strict=True):
                    np.testing.assert_array_equal(xa[env_a], xb[env_b])
            else:
                np.testing.assert_array_equal(va[env_a], vb[env_b], err_msg=key)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**40))
def test_same_seed_same_episode(seed):
    name = "env2-dynamic"
    a, b = sim_of(name, 4, 0), sim_of(name, 4, 1)
    assert a is not b
    same(run(a, seed), run(b, seed))
    other = run(b, seed + 1000)
    first = run(a, seed)
    assert not np.array_equal(first[0]["pose"], other[0]["pose"])
    assert not np.array_equal(first[-1]["ranges"], other[-1]["ranges"])


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**40))
def test_episodes_do_not_depend_on_batch_size(seed):
    name = "env2-dynamic"
    one, eight = sim_of(name, 1), sim_of(name, 8)
    big = run(eight, seed)
    same(run(one, seed), big, env_a=slice(0, 1), env_b=slice(0, 1))
    # Environment k of a batch seeded s is the lone environment seeded s + k.
    same(run(one, seed + 5), big, env_a=slice(0, 1), env_b=slice(5, 6))
    # A list of seeds gives the same as the int form.
    eight.seed([seed + i for i in range(8)])
    listed = eight.rng.copy()
    eight.seed(seed)
    np.testing.assert_array_equal(listed, eight.rng)


@pytest.mark.parametrize("n, stepped", [(6, [0, 2, 5]), (40, list(range(1, 40, 2)))])
def test_stepping_some_environments_leaves_the_others_standing(n, stepped):
    """``BatchSim.step(cmd, rows)`` (few rows on this thread, many on the pool): the stepped
    environments advance bitwise as in a full step; the others do not move at all."""
    world = world_of("env2-dynamic")
    full, part = BatchSim(world, n, seed=3), BatchSim(world, n, seed=3)
    full.reset()
    part.reset()
    rows = np.array(stepped)
    still = np.setdiff1d(np.arange(n), rows)
    state = ("pose", "vel", "steps", "rng", "ranges", "clearance", "goal_dist", "heading_err",
             "path_len", "min_clear", "disc_pos", "disc_vel", "collided", "truncated")  # fmt: skip
    before = {k: getattr(part, k).copy() for k in state}
    cmd = np.random.default_rng(0).uniform([0.0, -1.0], [0.26, 1.0], (30, n, 2))
    for c in cmd:
        full.step(c)
        part.step(c, rows)
    for k in state:
        np.testing.assert_array_equal(getattr(part, k)[rows], getattr(full, k)[rows], err_msg=k)
        np.testing.assert_array_equal(getattr(part, k)[still], before[k][still], err_msg=k)


# --------------------------------------------------------------------------------------------
# Starts and goals


@functools.cache
def reachable_labels(name: str):
    """Connected free space for the robot centre, inflated a cell *more* than needed (so a
    connection found here is a real one)."""
    world = world_of(name)
    grid = world.grid
    rad = world.robot.collision_radius / grid.resolution + 1.0
    k = int(math.ceil(rad))
    yy, xx = np.mgrid[-k : k + 1, -k : k + 1]
    disk = np.hypot(xx, yy) <= rad
    occ = np.pad(grid.occupied, k, constant_values=True)
    blocked = ndimage.binary_dilation(occ, structure=disk)[k:-k, k:-k]
    labels, _ = ndimage.label(~blocked)  # 4-connected: no squeezing between diagonal cells
    return labels


@pytest.mark.parametrize("name", SCENARIOS)
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_starts_and_goals_are_valid(name, seed):
    sim, truth = sim_of(name, 64), truth_of(name)
    ep, grid = sim.world.episode, sim.world.grid
    sim.seed(seed)
    sim.reset()
    sx, sy, gx, gy = sim.pose[:, 0], sim.pose[:, 1], sim.goal[:, 0], sim.goal[:, 1]
    assert np.all(truth(sx, sy) >= ep.spawn_clearance - grid.resolution)
    assert np.all(truth(gx, gy) >= ep.spawn_clearance - grid.resolution)
    assert np.all(np.hypot(gx - sx, gy - sy) >= ep.min_goal_distance)
    assert np.all(np.abs(sim.pose[:, 2]) <= math.pi)
    # Clear of the moving discs present at the start.
    assert np.all(disc_gaps(sim) >= ep.spawn_clearance)
    assert not sim.collided.any() and not sim.reached.any()
    np.testing.assert_allclose(sim.goal_dist, np.hypot(gx - sx, gy - sy))
    # Same connected component of the (over-)inflated free space.
    labels = reachable_labels(name)
    (rs, cs), (rg, cg) = grid.world_to_cell(sx, sy), grid.world_to_cell(gx, gy)
    ls, lg = labels[rs, cs], labels[rg, cg]
    assert np.all(ls > 0) and np.all(lg > 0)
    np.testing.assert_array_equal(ls, lg)
    # Starts are spread over the map, not one spot.
    assert np.unique(np.round(sim.pose[:, :2], 1), axis=0).shape[0] > 32


def test_start_and_goal_regions_are_honoured():
    base = world_of("env1-static")
    ep = EpisodeSpec(start_regions=[(-1.8, -1.8, -1.2, 1.8)], goal_regions=[(1.2, -1.8, 1.8, 1.8)])
    world = WorldSpec(base.grid, base.robot, base.lidar, ep)
    sim = BatchSim(world, 64, seed=3)
    sim.reset()
    half = 0.5 * base.grid.resolution  # a point is drawn anywhere in a chosen cell
    assert np.all((sim.pose[:, 0] >= -1.8 - half) & (sim.pose[:, 0] <= -1.2 + half))
    assert np.all((sim.goal[:, 0] >= 1.2 - half) & (sim.goal[:, 0] <= 1.8 + half))


# --------------------------------------------------------------------------------------------
# Kinematics


@functools.cache
def open_world(max_steps: int = 500, accel: float = math.inf, alpha: float = math.inf):
    grid = rasterize((-5.0, -5.0, 5.0, 5.0), 0.05, [])
    robot = RobotSpec(accel_max=accel, alpha_max=alpha)
    ep = EpisodeSpec(max_steps=max_steps, min_goal_distance=1.0)
    return WorldSpec(grid, robot=robot, episode=ep)


@functools.cache
def open_sim(n: int = 1, **kw) -> BatchSim:
    return BatchSim(open_world(**kw), n, seed=0)


def rk4_unicycle(x, y, th, v, w, dt, n=400):
    """Fine fourth-order integration of x' = v cos th, y' = v sin th, th' = w."""

    def f(s):
        return np.array([v * math.cos(s[2]), v * math.sin(s[2]), w])

    s = np.array([x, y, th], float)
    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def put(sim: BatchSim, x, y, th):
    sim.seed(0)
    sim.reset()
    sim.pose[0] = (x, y, th)
    sim.vel[0] = 0.0
    sim.path_len[0] = 0.0


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
    th=st.floats(-math.pi, math.pi),
    v=st.floats(-0.5, 0.6),
    w=st.one_of(st.just(0.0), st.floats(-6.0, 6.0)),
)
@example(x=0.3, y=-0.2, th=2.0, v=0.22, w=1.5e-9)  # nearly straight: v / w is huge
@example(x=0.0, y=0.0, th=math.pi, v=0.1, w=0.0)
def test_one_step_follows_the_exact_arc_with_clipped_command(x, y, th, v, w):
    sim = open_sim()
    robot, dt = sim.world.robot, sim.world.episode.dt
    put(sim, x, y, th)
    sim.step(np.array([[v, w]]))
    vc = min(max(v, 0.0), robot.v_max)
    wc = min(max(w, -robot.w_max), robot.w_max)
    np.testing.assert_allclose(sim.vel[0], (vc, wc), atol=1e-12)
    ex, ey, eth = rk4_unicycle(x, y, th, vc, wc, dt)
    # 1e-7 m: the arc formula loses ~1e-8 m to cancellation when |w| is tiny.
    assert sim.pose[0, 0] == pytest.approx(ex, abs=1e-7)
    assert sim.pose[0, 1] == pytest.approx(ey, abs=1e-7)
    assert abs(wrap(sim.pose[0, 2] - eth)) < 1e-9
    assert -math.pi <= sim.pose[0, 2] < math.pi
    # Path length grows by the distance driven: between the chord and the arc length.
    chord = math.hypot(ex - x, ey - y)
    assert chord - 1e-7 <= sim.path_len[0] <= vc * dt + 1e-7
    if wc == 0.0:
        assert sim.pose[0, 0] == pytest.approx(x + vc * dt * math.cos(th), abs=1e-12)
        assert sim.pose[0, 1] == pytest.approx(y + vc * dt * math.sin(th), abs=1e-12)
        assert sim.pose[0, 2] == pytest.approx(th, abs=1e-12) or abs(th) == pytest.approx(math.pi)
        assert sim.path_len[0] == pytest.approx(vc * dt, abs=1e-12)
    elif abs(wc) > 1e-3:
        # On the circle of radius v/w about the instantaneous centre of rotation.
        rad = vc / wc
        cx, cy = x - rad * math.sin(th), y + rad * math.cos(th)
        assert math.hypot(sim.pose[0, 0] - cx, sim.pose[0, 1] - cy) == pytest.approx(
            abs(rad), abs=1e-7
        )


def test_straight_line_and_path_length_accumulate():
    sim = open_sim()
    dt = sim.world.episode.dt
    put(sim, -1.0, 0.5, math.radians(30))
    for _ in range(10):
        sim.step(np.array([[0.2, 0.0]]))
    d = 10 * 0.2 * dt
    assert sim.pose[0, 0] == pytest.approx(-1.0 + d * math.cos(math.radians(30)), abs=1e-9)
    assert sim.pose[0, 1] == pytest.approx(0.5 + d * math.sin(math.radians(30)), abs=1e-9)
    assert sim.path_len[0] == pytest.approx(d, abs=1e-9)
    assert sim.steps[0] == 10
    # Turning on the spot adds no path length.
    sim.step(np.array([[0.0, 2.0]]))
    assert sim.path_len[0] == pytest.approx(d, abs=1e-9)
    assert sim.pose[0, 2] == pytest.approx(math.radians(30) + 2.0 * dt, abs=1e-9)
    # A full-speed circle: ten steps of arc, path within the chord/arc bounds.
    before = sim.path_len[0]
    for _ in range(10):
        sim.step(np.array([[0.22, 1.0]]))
    assert 0.22 * dt * 10 * 0.998 <= sim.path_len[0] - before <= 0.22 * dt * 10 + 1e-9


def test_acceleration_limits():
    sim = open_sim(accel=0.5, alpha=2.0)
    dt = sim.world.episode.dt
    put(sim, 0.0, 0.0, 0.0)
    sim.step(np.array([[0.22, 2.84]]))
    np.testing.assert_allclose(sim.vel[0], (0.5 * dt, 2.0 * dt))
    sim.step(np.array([[0.22, 2.84]]))
    np.testing.assert_allclose(sim.vel[0], (0.2, 0.8))
    sim.step(np.array([[0.22, -2.84]]))
    np.testing.assert_allclose(sim.vel[0], (0.22, 0.4))
    sim.step(np.array([[0.0, 0.0]]))
    np.testing.assert_allclose(sim.vel[0], (0.12, 0.0))


def test_a_rebound_limit_reaches_the_next_step():
    """The kernels' arguments are built once and kept: rebinding an attribute after a step (as
    a test of the lookahead does with the acceleration limits) must still take effect."""
    sim = BatchSim(open_world(), 1, seed=0)  # not the shared one: its limits change here
    dt = sim.world.episode.dt
    put(sim, 0.0, 0.0, 0.0)
    sim.step(np.array([[0.22, 2.0]]))
    np.testing.assert_allclose(sim.vel[0], (0.22, 2.0))  # no limits: reached at once
    sim.dv_max, sim.dw_max = 0.5 * dt, 2.0 * dt
    put(sim, 0.0, 0.0, 0.0)
    sim.step(np.array([[0.22, 2.0]]))
    np.testing.assert_allclose(sim.vel[0], (0.5 * dt, 2.0 * dt))


# --------------------------------------------------------------------------------------------
# Reaching the goal and running out of time


def test_reached_and_truncated():
    sim = open_sim(3, max_steps=5)
    tol = sim.world.episode.goal_tolerance
    sim.seed(7)
    sim.reset()
    # Env 0: goal just inside the tolerance; env 1 just outside; env 2 far away.
    for i, dist in enumerate((tol - 0.01, tol + 0.01)):
        a = 0.3 + i
        sim.goal[i] = sim.pose[i, :2] + dist * np.array([math.cos(a), math.sin(a)])
    assert np.hypot(*(sim.goal[2] - sim.pose[2, :2])) >= 1.0
    sim.step(np.zeros((3, 2)))
    assert sim.reached.tolist() == [True, False, False]
    assert not sim.collided.any() and not sim.truncated.any()
    np.testing.assert_allclose(sim.goal_dist[:2], (tol - 0.01, tol + 0.01), atol=1e-12)
    expected_err = wrap(np.array([0.3, 1.3]) - sim.pose[:2, 2])
    np.testing.assert_allclose(wrap(sim.heading_err[:2] - expected_err), 0.0, atol=1e-9)
    for step in range(2, 6):
        sim.step(np.zeros((3, 2)))
        assert sim.steps.tolist() == [step] * 3
        assert sim.truncated.tolist() == [False, step >= 5, step >= 5]
        assert sim.reached.tolist() == [True, False, False]
    # A fresh episode clears the flags of the reset environments only.
    sim.reset(np.array([False, True, False]))
    assert sim.truncated.tolist() == [False, False, True]
    assert sim.steps.tolist() == [5, 0, 5]
    assert not sim.reached[1]


def test_one_sim_thread_means_the_calling_thread_and_the_count_is_restorable():
    before = numba.get_num_threads()
    previous = set_sim_threads(1)
    try:
        assert previous == before
        assert BatchSim(open_world(), 64, seed=0)._serial
    finally:
        set_sim_threads(previous)
    assert numba.get_num_threads() == before
    assert BatchSim(open_world(), 64, seed=0)._serial == (before == 1)
    with pytest.raises(DecoNavError, match="sim_threads 0"):
        set_sim_threads(0)


def test_flags_on_the_thread_pool_equal_the_calling_thread():
    """Batches of 16 or more run on numba's pool, split into ranges of environments (37 does not
    divide evenly), smaller ones on the calling thread: the same episodes must give the same
    states and flags either way, timeouts and partial resets included."""
    # Two simulators (open_sim is cached: it would hand back the same one twice).
    pooled, serial = (BatchSim(open_world(max_steps=7), 37, seed=0) for _ in range(2))
    assert pooled._serial == (numba.get_num_threads() == 1)  # the pool, given two cores
    serial._serial = True  # force the calling-thread drivers for the whole batch
    for sim in (pooled, serial):
        sim.seed(list(range(100, 137)))
        sim.reset()
    rng = np.random.default_rng(1)
    saw_timeout = False
    for k in range(12):
        cmd = np.c_[rng.uniform(0, 0.22, 37), rng.uniform(-1, 1, 37)]
        pooled.step(cmd)
        serial.step(cmd)
        for name in ("pose", "ranges", "collided", "reached", "truncated", "steps", "disc_pos"):
            np.testing.assert_array_equal(getattr(pooled, name), getattr(serial, name), name)
        saw_timeout |= bool(pooled.truncated.any())
        if k == 8:  # 20 rows: a partial reset on the pool against the same on this thread
            mask = np.arange(37) % 2 == 0
            mask[:2] = True
            pooled.reset(mask)
            serial.reset(mask)
    assert saw_timeout
