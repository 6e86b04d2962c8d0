"""The sensor-level navigator: scan resampling, stop conditions, and the same actions as
``deconav eval`` when fed the simulator's raw scans, poses and goals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deconav.deploy.navigator import DRIVING, GOAL_REACHED, INVALID, STALE, Navigator, Odometry
from deconav.deploy.scan import InvalidScan, LaserScan, ScanGeometryError, ScanResampler
from deconav.deploy.simfeed import drive_episodes
from deconav.errors import DecoNavError
from deconav.evaluation.evaluate import evaluate

STATIC = "models/env1-static/ppo-s"
LOOKAHEAD = "models/env1-dynamic/ppo-sca-lookahead"


def _scan(ranges, angle_min=0.0, inc=None, lo=0.12, hi=3.5, stamp=None):
    ranges = np.asarray(ranges, dtype=float)
    inc = 2 * math.pi / len(ranges) if inc is None else inc
    return LaserScan(ranges, angle_min, inc, lo, hi, stamp)


def test_thin_leg_between_model_beams_is_kept():
    # A 360-ray scan of free space with one ray at 7 deg hitting a leg at 0.8 m: halfway between
    # the 24-beam model's beams 0 (0 deg) and 1 (15 deg), it belongs to beam 0's sector.
    r = np.full(360, np.inf)
    r[7] = 0.8
    out = ScanResampler(24, 0.12, 3.5)(_scan(r))
    assert out[0] == pytest.approx(0.8) and np.all(out[1:] == np.float32(3.5))
    r[7], r[8] = np.inf, 0.8  # 8 deg is nearer beam 1
    out = ScanResampler(24, 0.12, 3.5)(_scan(r))
    assert out[1] == pytest.approx(0.8) and out[0] == np.float32(3.5)


def test_nearest_reading_wins_and_ros_conventions():
    # Rays of sector 0 (here 3 rays per 15 deg beam of 24: -7.5 .. 7.5 deg): the nearest return.
    r = np.full(72, 2.0)
    r[0], r[1], r[71] = 1.0, np.nan, 0.0  # NaN and 0 carry nothing; 1.0 is nearest
    out = ScanResampler(24, 0.12, 3.5)(_scan(r))
    assert out[0] == pytest.approx(1.0) and out[1] == pytest.approx(2.0)
    r = np.full(72, np.inf)
    r[3] = -np.inf  # too close to measure: range_min
    r[6] = 0.05  # below the scanner's range_min: invalid, ignored
    r[9] = 9.0  # beyond the scanner's range_max: no return
    out = ScanResampler(24, 0.12, 3.5)(_scan(r))
    assert out[1] == pytest.approx(0.12) and out[2] == out[3] == np.float32(3.5)
    # A reading beyond the model's range reads its range_max (a 12 m scanner, a 3.5 m model).
    r = np.full(72, 6.0)
    assert np.all(ScanResampler(24, 0.12, 3.5)(_scan(r, hi=12.0)) == np.float32(3.5))


def test_sector_of_invalid_readings_only_is_an_invalid_scan():
    r = np.full(72, 2.0)
    r[[0, 1, 71]] = [np.nan, 0.0, np.nan]
    with pytest.raises(InvalidScan, match="beam 0"):
        ScanResampler(24, 0.12, 3.5)(_scan(r))


def test_field_of_view_that_misses_model_beams_is_refused():
    # A 270 deg scanner (Hokuyo style, -135..135 deg) cannot fill the beams behind the robot.
    n = 1081
    scan = _scan(np.full(n, 2.0), -0.75 * math.pi, 1.5 * math.pi / (n - 1))
    with pytest.raises(ScanGeometryError, match="without a ray"):
        ScanResampler(24, 0.12, 3.5)(scan)
    # Too coarse for the model: 24 rays for 72 beams.
    with pytest.raises(ScanGeometryError, match="72 beams"):
        ScanResampler(72, 0.12, 3.5)(_scan(np.full(24, 2.0)))
    # Any start angle of a full circle: -pi..pi rays fill the same sectors.
    r = np.full(360, np.inf)
    r[180 + 30] = 1.0  # +30 deg: beam 2
    out = ScanResampler(24, 0.12, 3.5)(_scan(r, -math.pi))
    assert out[2] == pytest.approx(1.0) and np.sum(out < 3.5) == 1


def test_offset_scanner_returns_are_moved_to_the_robot_centre():
    # A scanner 0.1 m behind the centre, facing forward: a wall point 1.1 m ahead of the
    # scanner is 1.0 m ahead of the centre; one 1 m to the scanner's left is at
    # atan2(1, 0.1) from the centre, sqrt(1.01) m away.
    r = np.full(360, np.inf)
    r[0], r[90] = 1.1, 1.0
    res = ScanResampler(72, 0.12, 3.5, laser_pose=(-0.1, 0.0, 0.0))
    out = res(_scan(r))
    assert out[0] == pytest.approx(1.0, abs=1e-6)
    beam = round(math.degrees(math.atan2(1.0, -0.1)) / 5) % 72
    assert out[beam] == pytest.approx(math.sqrt(1.01), abs=1e-6)


def test_stale_invalid_and_goal_reached_stop_the_robot():
    nav = Navigator(STATIC)
    free = _scan(np.full(24, np.inf), stamp=10.0)
    odom = Odometry(0.0, 0.0, 0.0, 0.0, 0.0, stamp=10.0)
    assert nav.command(free, odom, (1.5, 0.0), now=10.1) != (0.0, 0.0)
    assert nav.status == DRIVING
    assert nav.command(free, odom, (1.5, 0.0), now=10.6) == (0.0, 0.0)
    assert nav.status == STALE and "scan is 0.600 s old" in nav.reason
    nan = _scan(np.full(24, np.nan), stamp=10.6)
    odom.stamp = 10.6
    assert nav.command(nan, odom, (1.5, 0.0), now=10.6) == (0.0, 0.0) and nav.status == INVALID
    assert nav.command(free, odom, (0.2, 0.1)) == (0.0, 0.0) and nav.goal_reached
    assert nav.status == GOAL_REACHED


def test_frame_stack_and_previous_command_are_kept_between_calls():
    nav = Navigator(STATIC)
    odom = Odometry(0.0, 0.0, 0.0)
    v, w = nav.command(_scan(np.full(24, 2.0)), odom, (1.5, 0.5))
    obs = nav.observation
    b = 24
    assert obs[b + 4] == pytest.approx(0.0) and obs[b + 5] == pytest.approx(0.0)
    nav.command(_scan(np.full(24, 2.0)), odom, (1.5, 0.5))
    obs = nav.observation
    assert obs[b + 4] == pytest.approx(v / 0.22) and obs[b + 5] == pytest.approx(w / 2.84)
    nav.command(_scan(np.full(24, 2.0)), odom, (-1.5, 0.5))  # a new goal: a new episode
    assert nav.observation[b + 4] == 0.0


@pytest.mark.parametrize("model", [STATIC, "models/env2-static/ppo-sca", LOOKAHEAD])
def test_navigator_takes_the_actions_of_eval(model):
    # Fed only raw scans (inf for no return), odometry, goals (and, for the lookahead model,
    # the discs' true states), the navigator takes eval's action at every step, so its
    # episodes are eval's. 200 episodes of every shipped model: benchmarks/navigator_bar.py.
    scenario = model.split("/")[1]
    driven = drive_episodes(model, range(6))
    assert driven.commands > 150 and driven.mismatches == 0
    ev = evaluate(scenario, model, episodes=6)
    np.testing.assert_array_equal(driven.outcome, ev.episodes.outcome)
    np.testing.assert_array_equal(driven.steps, ev.episodes.steps)


def test_goal_inside_an_obstacle_is_refused_for_a_path_hint_model():
    nav = Navigator("models/env2-static/ppo-s")  # reads the geodesic path hint of its map
    free = _scan(np.full(24, np.inf))
    start = nav.core.sim.start_cands[0]
    with pytest.raises(DecoNavError, match=r"goal \[0.0, 0.0\]: not in the free space"):
        nav.command(free, Odometry(float(start[0]), float(start[1]), 0.0), (0.0, 0.0))


def test_a_ddpg_action_does_not_depend_on_the_batch_it_is_computed_in():
    """A navigator asks for one row, eval for hundreds: DDPG's actions (continuous, so a last
    float32 bit would show) are the same either way, on observations of every kind."""
    from deconav.agents.policy import load_policy

    policy = load_policy("models/env2-static/ddpg")
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 1.0, (300, policy.obs_dim)).astype(np.float32)
    batch = policy.act_batch(obs)
    rows = np.concatenate([policy.act_batch(obs[i : i + 1]) for i in range(len(obs))])
    assert batch.dtype == np.float32 and np.array_equal(batch, rows)
    assert len(np.unique(batch[:, 1])) > 100  # not a constant action
