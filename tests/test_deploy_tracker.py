"""The lidar tracker against the simulator's true disc positions and velocities."""

from __future__ import annotations

import math

import numpy as np

from deconav.deploy.navigator import Navigator
from deconav.deploy.simfeed import TurtleBotScan, sim_obstacles, sim_odometry, sim_scan
from deconav.envs.core import NavCore
from deconav.envs.scenario import load_scenario
from deconav.envs.tracking import LidarTracker
from deconav.sim import BatchSim
from test_env_tracker import OPEN_PATROL

MODEL = "models/env1-dynamic/ppo-sca-lookahead"


def test_tracks_follow_the_true_discs():
    # The lookahead model drives env1-dynamic (true disc states fed); the tracker runs beside it
    # on the same 72-ray scans. Every track near a disc that the scan hits is compared with it.
    nav = Navigator(MODEL)
    core = NavCore("env1-dynamic", 1, seed=0, **nav.policy.env_options())
    pos_err, vel_err, false_tracks, tracks_seen, seen, found = [], [], 0, 0, 0, 0
    for episode in range(3):
        core.sim.seed_env(0, 100 + episode)
        core.reset()
        nav.reset()
        tracker = LidarTracker(core.world, 0.2)
        for t in range(120):
            scan = sim_scan(core, 0, 0.2 * t)
            points = nav.resampler.points(scan)
            tracks = tracker.update(points, core.sim.pose[0], 0.2 * t)
            truth = sim_obstacles(core, 0)
            nav.command(scan, sim_odometry(core, 0), core.sim.goal[0], obstacles=truth)
            x, y, th = core.sim.pose[0]
            c, s = math.cos(th), math.sin(th)
            world = np.c_[x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1]]  # fmt: skip
            for dx, dy, vx, vy, r in truth:
                if not np.any(np.hypot(world[:, 0] - dx, world[:, 1] - dy) < r + 0.02):
                    continue  # no return from this disc in this scan
                seen += 1
                d = np.hypot(tracks[:, 0] - dx, tracks[:, 1] - dy)
                if len(d) and d.min() < 0.3:
                    found += 1
                    k = int(d.argmin())
                    pos_err.append(d[k])
                    if tracker.hits[tracker.confirmed][k] >= 4:
                        vel_err.append(math.hypot(tracks[k, 2] - vx, tracks[k, 3] - vy))
            if len(truth) and len(tracks):
                near = np.hypot(*(tracks[:, None, :2] - truth[None, :, :2]).transpose(2, 0, 1))
                false_tracks += int(np.sum(near.min(axis=1) > 0.3))
            tracks_seen += len(tracks)
            if core.step(np.array([nav.action or 0]))["terminated"][0]:
                break
    assert seen > 200
    print(
        "STATS",
        found / seen,
        np.median(pos_err),
        np.percentile(pos_err, 90),
        np.median(vel_err),
        np.percentile(vel_err, 90),
        false_tracks / tracks_seen,
    )
    # Measured 2026-12-18 (centres fitted, fit_disc; two discs in one cluster split; a disc
    # seen by one ray placed where the other rays passed): 0.94 of the hit discs tracked (a new
    # one is reported when seen twice); position error median 0.06 mm, 90th percentile 0.019 m
    # (discs seen by one ray); velocity error after 4 hits median 0.2 mm/s, 90th percentile
    # 0.055 m/s; no track 0.3 m from every disc. Fitted, unsplit, the returns alone: 0.037 m
    # and 0.13 m/s; before the fit (returns pushed one radius along their rays and averaged):
    # 0.15 m and 0.22 m/s.
    assert found / seen >= 0.9
    assert np.median(pos_err) < 0.01 and np.percentile(pos_err, 90) < 0.04
    assert np.median(vel_err) < 0.03 and np.percentile(vel_err, 90) < 0.1
    assert false_tracks <= 0.02 * tracks_seen


def test_no_tracks_from_walls_with_a_noisy_scanner():
    # env1-static has walls and blocks only: a 360-ray scan with 1 % noise and 1 % dropouts,
    # from poses all over the room, never makes a track.
    core = NavCore("env1-static", 16, seed=3)
    core.reset()
    tb = TurtleBotScan(seed=1)
    tracker = [LidarTracker(core.world, 0.2) for _ in range(16)]
    nav = Navigator("models/env1-static/ppo-s")
    rng = np.random.default_rng(0)
    for t in range(40):
        for i in range(16):
            points = nav.resampler.points(tb(core, i))
            assert len(tracker[i].update(points, core.sim.pose[i], 0.2 * t)) == 0
        core.step(rng.integers(0, 15, 16))
        core.reset(core.sim.collided | core.sim.reached)


def test_a_disc_that_leaves_is_dropped():
    world = load_scenario("env1-dynamic").world
    tracker = LidarTracker(world, 0.2, max_misses=3)
    pose = np.array([-1.5, 0.0, 0.0])

    def returns(cx: float) -> np.ndarray:
        """Base-frame returns of the near side of a 0.15 m disc at (cx, 0) world."""
        a = np.linspace(-0.6, 0.6, 5)
        return np.c_[cx - pose[0] - 0.15 * np.cos(a), 0.15 * np.sin(a)]

    for t in range(8):  # a disc moving away at 0.25 m/s along the room's axis
        tracks = tracker.update(returns(-0.5 + 0.05 * t), pose, 0.2 * t)
        assert len(tracks) == (t >= 1)  # reported once seen twice
    assert abs(tracks[0, 0] - (-0.5 + 0.05 * 7)) < 0.03 and abs(tracks[0, 2] - 0.25) < 0.05
    for t in range(8, 8 + 3):  # out of sight: coasted on its velocity for max_misses scans
        tracks = tracker.update(np.zeros((0, 2)), pose, 0.2 * t)
        assert len(tracks) == 1
    assert len(tracker.update(np.zeros((0, 2)), pose, 0.2 * 11)) == 0
    # A track predicted beyond the lidar's range is dropped at once.
    tracker.reset()
    far = LidarTracker(world, 0.2, max_misses=100)
    for t in range(6):
        far.update(returns(-0.5 + 0.2 * t), pose, 0.2 * t)  # 1 m/s away
    steps = 0
    while len(far.update(np.zeros((0, 2)), pose, 0.2 * (6 + steps))):
        steps += 1
    # From about 0.5 m, 1 m/s: beyond 3.5 m + 0.15 m of range after about 2.2 s.
    assert 8 <= steps <= 14


def _near_side_returns(centre, radius: float, beams: int) -> np.ndarray:
    """Base-frame returns of a disc at ``centre`` (base frame) for a ``beams``-ray scan from the
    origin: each ray's first crossing of the circle (ray-circle intersection, exact)."""
    return _returns_of_discs(np.asarray(centre, float)[None], radius, beams)


def test_disc_centre_is_the_circle_through_its_returns():
    # Exact returns of a 0.15 m disc at 0.5-2.5 m ahead: with two or more returns the centre is the
    # disc's to 1e-9 m. Pushing each return 0.15 m along its ray and averaging (the estimate
    # before fit_disc) lands beyond the disc, by up to 0.15 (1 - cos phi) per return.
    world = load_scenario("env1-dynamic").world
    tracker = LidarTracker(world, 0.2)
    pose = np.array([-1.5, 0.0, 0.0])  # facing down the room's free middle: no map return
    rng = np.random.default_rng(0)
    tested, pushed_err = 0, []
    for _ in range(100):
        r, b = rng.uniform(0.5, 2.5), rng.uniform(-0.15, 0.15)
        centre = r * np.array([math.cos(b), math.sin(b)])
        points = _near_side_returns(centre, 0.15, 360)
        z = tracker.detect(points, pose)
        assert len(z) == 1
        assert np.hypot(*(z[0] - pose[:2] - centre)) < 1e-9
        d = np.linalg.norm(points, axis=1, keepdims=True)
        pushed_err.append(np.linalg.norm((points + 0.15 * points / d).mean(0)) - r)
        tested += 1
    assert tested == 100 and np.median(pushed_err) > 0.01  # what the fit removes: a far bias


def test_a_cluster_that_is_no_disc_keeps_its_first_estimate():
    # Returns along a straight wall missing from the map: no circle of the radius fits them, and
    # the fit may not move the estimate by more than the radius from the pushed mean.
    from deconav.envs.tracking import fit_disc

    wall = np.c_[np.full(9, 1.0), np.linspace(-0.4, 0.4, 9)]
    start = wall.mean(0) + [0.15, 0.0]
    x, y = fit_disc(wall, start[0], start[1], 0.15)
    assert math.hypot(x - start[0], y - start[1]) <= 0.15


def test_a_disc_seen_by_one_ray_is_uncertain_across_it():
    # One return at 2 m straight ahead and no other: along the ray the centre is known (meas_std
    # and the range noise, and where on the disc the ray hit), across it anywhere within a
    # radius. The ray's offset b uniform in (-r, r): the centre pi r / 4 behind the return on
    # average, variance r^2 / 3 across. Three returns: no direction is singled out.
    world = load_scenario("env1-dynamic").world
    tracker = LidarTracker(world, 0.2, meas_std=0.04, range_noise=0.01)
    pose = np.array([-1.5, 0.0, 0.0])
    r = 0.15
    (z,), (cov,) = tracker.measure(np.array([[1.85, 0.0]]), pose)
    np.testing.assert_allclose(z, [-1.5 + 1.85 + math.pi * r / 4, 0.0], atol=1e-3)
    along = 0.04**2 + (0.01 * np.hypot(*(z - pose[:2]))) ** 2
    np.testing.assert_allclose(cov[1, 1], along + r * r / 3, rtol=2e-3)  # 41 samples
    np.testing.assert_allclose(cov[0, 0], along + r * r * (2 / 3 - math.pi**2 / 16), rtol=0.01)
    _, (cov3,) = tracker.measure(_near_side_returns(np.array([2.0, 0.3]), 0.15, 360), pose)
    assert cov3[0, 1] == 0.0 and cov3[0, 0] == cov3[1, 1] < 0.04**2 + (0.01 * 2.0) ** 2


BEAMS72 = np.arange(72) * (2 * math.pi / 72)


def _scan_returns(sim, pose, discs) -> np.ndarray:
    """The simulator's 72-ray scan of its map and ``discs (m, 3)`` from ``pose``: the returns
    in the base frame (pose heading 0)."""
    r = sim.scan(pose[:1], pose[1:2], pose[2:3], np.asarray(discs, float), BEAMS72)[0]
    hit = r < sim.world.lidar.range_max
    return np.c_[r[hit] * np.cos(BEAMS72[hit]), r[hit] * np.sin(BEAMS72[hit])]


def _feasible(hit, ends, r: float, tol: float):
    """Brute force: the centres behind a return at ``hit`` (sensor at the origin) whose disc no
    ray's segment to its return enters, over 10,001 offsets across the ray; and the offsets."""
    u = hit / np.linalg.norm(hit)
    n = np.array([-u[1], u[0]])
    off = np.linspace(-r, r, 10001)[1:-1]
    cand = hit + np.sqrt(r * r - off**2)[:, None] * u + off[:, None] * n
    clear = np.ones(len(cand), dtype=bool)
    for e in ends:
        t = np.clip(cand @ e / (e @ e), 0.0, 1.0)
        clear &= np.hypot(*(t[:, None] * e - cand).T) >= r - tol
    return cand, off, clear, n


def test_a_disc_seen_by_one_ray_is_placed_where_the_other_rays_passed():
    # The simulator's 72 rays (5 deg apart) in env1, a 0.15 m disc 1.6-2.6 m ahead that exactly
    # one ray hits; the rays beside it pass it and return from the walls and blocks behind.
    # Without them the centre is anywhere within 0.15 m across the one ray; with them it is the
    # mean of a brute-force feasible set (10,001 offsets, no return's ray entering the disc),
    # and the truth lies within its spread.
    world = load_scenario("env1-dynamic").world
    sim = BatchSim(world, 1, seed=0)
    tracker = LidarTracker(world, 0.2, range_noise=0.0, meas_std=0.0)
    pose = np.array([-1.0, 0.0, 0.0])  # facing down the room's free middle, walls behind
    rng = np.random.default_rng(1)
    r, spread, tested = 0.15, [], 0
    while tested < 60:
        d, b = rng.uniform(1.6, 2.6), rng.uniform(-0.12, 0.12)
        centre = d * np.array([math.cos(b), math.sin(b)])  # base frame
        points = _scan_returns(sim, pose, [[*(pose[:2] + centre), r]])
        mine = np.abs(np.hypot(*(points - centre).T) - r) < 1e-6
        if mine.sum() != 1:
            continue
        tested += 1
        (z,), (cov,) = tracker.measure(points, pose)  # the walls' returns are the map's
        cand, off, clear, n = _feasible(points[mine][0], points, r, 0.005)
        hit = points[mine][0]
        assert clear[np.abs(off - (centre - hit) @ n).argmin()]  # the truth is feasible
        assert np.hypot(*(z - pose[:2] - cand[clear].mean(0))) < 2 * r / 41  # a sample's width
        sigma = math.sqrt(n @ cov @ n)
        np.testing.assert_allclose(sigma, (cand[clear] @ n).std(), atol=2 * r / 41)
        assert abs((centre - z + pose[:2]) @ n) <= math.sqrt(3.0) * sigma + 2 * r / 41
        spread.append(sigma)
    # Measured 2026-12-18: the spread across the ray, median 0.032 m, against r / sqrt(3) =
    # 0.087 m from the return alone. Its mean is the hit ray itself when both neighbours passed
    # (a symmetric set); it moves when one did not (next test).
    assert np.median(spread) < 0.6 * r / math.sqrt(3)


def test_a_one_ray_disc_beside_an_occluder_lies_behind_it():
    # A disc 2 m ahead, 0.04 m left of ray 0; the ray 5 deg to its left is blocked at 1 m by a
    # thin post (a return the map lacks), so it says nothing about the disc; the ray to its
    # right passed it. The centre lies left of ray 0, where the true disc is.
    from deconav.envs.tracking import place_by_free_rays

    world = load_scenario("env1-dynamic").world
    sim = BatchSim(world, 1, seed=0)
    tracker = LidarTracker(world, 0.2, range_noise=0.0, meas_std=0.0)
    pose = np.array([-1.0, 0.0, 0.0])
    r, step = 0.15, 2 * math.pi / 72
    centre = 2.0 * np.array([math.cos(0.02), math.sin(0.02)])
    post = 1.0 * np.array([math.cos(step), math.sin(step)])
    points = _scan_returns(sim, pose, [[*(pose[:2] + centre), r], [*(pose[:2] + post), 0.03]])
    mine = np.abs(np.hypot(*(points - centre).T) - r) < 1e-6
    assert mine.sum() == 1 and abs(points[mine][0][1]) < 1e-9  # ray 0 alone hits the disc
    z = tracker.detect(points, pose) - pose[:2]
    z = z[np.hypot(*(z - centre).T).argmin()]
    blind, _ = place_by_free_rays(points[mine][0], np.zeros(2), np.zeros((0, 2)), r, 0.005)
    assert 0.02 < z[1] < 0.1 and abs(blind[1]) < 1e-9
    assert np.hypot(*(z - centre)) < np.hypot(*(blind - centre))


def test_with_no_ray_beside_it_a_one_ray_disc_spreads_uniformly_across_the_ray():
    # Analytic: the ray's offset b uniform in (-r, r) puts the centre sqrt(r^2 - b^2) behind the
    # return, pi r / 4 on average, and b across the ray, of variance r^2 / 3.
    from deconav.envs.tracking import place_by_free_rays

    r = 0.15
    mean, cov = place_by_free_rays(np.array([2.0, 0.0]), np.zeros(2), np.zeros((0, 2)), r, 0.0)
    np.testing.assert_allclose(mean, [2.0 + math.pi * r / 4, 0.0], atol=1e-3)
    np.testing.assert_allclose(cov[1, 1], r * r / 3, rtol=1e-3)
    np.testing.assert_allclose(cov[0, 0], r * r * (2 / 3 - math.pi**2 / 16), rtol=0.05)
    assert abs(cov[0, 1]) < 1e-12


def _returns_of_discs(centres, radius: float, beams: int) -> np.ndarray:
    """Each ray's first crossing of any of the discs ``centres (m, 2)`` (base frame, exact)."""
    out = []
    for a in np.arange(beams) * (2 * math.pi / beams):
        u = np.array([math.cos(a), math.sin(a)])
        best = math.inf
        for c in centres:
            t = float(u @ c)
            disc = t * t - (float(c @ c) - radius**2)
            if disc >= 0.0 and t - math.sqrt(disc) > 0.0:
                best = min(best, t - math.sqrt(disc))
        if best < math.inf:
            out.append(u * best)
    return np.array(out).reshape(-1, 2)


def test_two_discs_whose_returns_touch_are_two_centres():
    # Two 0.15 m discs side by side, 0.02-0.2 m apart, 0.8-1.8 m ahead (clear of the blocks):
    # their returns form one cluster (gaps under 0.25 m), and no single circle of the radius
    # fits it. Split in bearing order, each run is one disc's arc: both centres exact from 360
    # rays, and within a radius from 72 (a side seen by one ray). Measured 2026-12-18: worst
    # 2e-15 m and 0.113 m.
    world = load_scenario("env1-dynamic").world
    tracker = LidarTracker(world, 0.2, range_noise=0.0)
    pose = np.array([-1.5, 0.0, 0.0])
    rng = np.random.default_rng(2)
    worst = {360: 0.0, 72: 0.0}
    for _ in range(40):
        d, gap, b = rng.uniform(0.8, 1.8), rng.uniform(0.02, 0.2), rng.uniform(-0.15, 0.15)
        a = d * np.array([math.cos(b), math.sin(b)])
        side = np.array([-math.sin(b), math.cos(b)]) * (0.3 + gap)
        centres = np.array([a, a + side])
        for beams in (360, 72):
            points = _returns_of_discs(centres, 0.15, beams)
            z = tracker.detect(points, pose) - pose[:2]
            assert len(z) == 2, (beams, d, gap)
            err = np.hypot(*(z[:, None] - centres[None]).transpose(2, 0, 1)).min(axis=1)
            worst[beams] = max(worst[beams], float(err.max()))
    assert worst[360] < 1e-6 and worst[72] < 0.15  # a one-ray side: within its radius


def _face_returns(x: float, half: float, beams: int, turn: int) -> np.ndarray:
    """Base-frame returns of a straight face ``x`` from the robot, ``half`` to each side (a
    pallet's side facing it) in the direction of ray ``turn``: each ray's crossing of the
    line (exact)."""
    a = np.arange(beams) * (2.0 * math.pi / beams)
    a = (a + math.pi) % (2.0 * math.pi) - math.pi
    hit = (np.abs(a) < math.pi / 2) & (np.abs(x * np.tan(a)) <= half)
    t = turn * 2.0 * math.pi / beams
    face = np.c_[np.full(hit.sum(), x), x * np.tan(a[hit])]
    return face @ np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])


def test_a_tracker_on_a_plan_that_lacks_the_clutter_tracks_the_discs_only(tmp_path):
    # On a site the map is the known plan, without the stacks: their returns are off the map
    # too. A pallet's face (straight, 1.0-1.6 m wide) fits no disc of a site's radius (0.3 m),
    # nor two, so with clutter_rms (NavCore's) it is left out; a disc, or two touching discs,
    # beside it are still tracked, their centres exact from 360 rays. Without clutter_rms the
    # face is a "disc" as well. (A face up to about 0.6 m long passes for two touching discs:
    # shape alone cannot tell, and 55 % of the clutter's clusters on a site are one return.)
    (tmp_path / "room.yaml").write_text(OPEN_PATROL)  # an empty 6 m room
    world = load_scenario(str(tmp_path / "room.yaml")).world
    pose = np.array([0.0, 0.0, 0.0])
    common = dict(radius=0.3, range_noise=0.0)
    site = LidarTracker(world, 0.2, clutter_rms=NavCore.CLUTTER_RMS, **common)
    plain = LidarTracker(world, 0.2, **common)
    rng = np.random.default_rng(4)
    for _ in range(30):
        side = rng.choice([-1, 1])
        face = _face_returns(rng.uniform(0.8, 1.1), rng.uniform(0.5, 0.8), 360, side * 50)
        d, b = rng.uniform(1.4, 1.8), -side * rng.uniform(0.4, 0.6)  # away from the face
        centres = np.array([[d * math.cos(b), d * math.sin(b)]])
        if rng.random() < 0.5:  # a second disc touching the first
            centres = np.r_[centres, centres + [[0.0, -side * 0.62]]]
        points = np.r_[face, _returns_of_discs(centres, 0.3, 360)]
        z = site.detect(points, pose) - pose[:2]
        assert len(z) == len(centres)
        err = np.hypot(*(z[:, None] - centres[None]).transpose(2, 0, 1)).min(axis=1)
        assert err.max() < 1e-6
        assert len(plain.detect(points, pose)) > len(centres)
