"""The Gymnasium contract: env checkers, spaces, seeding, same-step autoreset, frame stacking."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import deconav.envs  # noqa: F401  (registers the ids)
from deconav.envs import DecoNavEnv, DecoNavVectorEnv, builtin_names

SCENARIOS = builtin_names()


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_gymnasium_and_sb3_checkers(scenario, action_type):
    env = gym.make(f"deconav/{scenario}-v0", action_type=action_type).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checkers warn about contract violations
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


def test_spaces_match_design():
    env = DecoNavEnv("env1-static")
    assert env.action_space == gym.spaces.Discrete(15)
    assert env.observation_space.shape == (24 + 6,)
    env = DecoNavEnv("env1-static", action_type="continuous", beams=360, frame_stack=3)
    assert env.action_space.shape == (2,)
    assert env.observation_space.shape == (3 * 366,)


def test_observation_content():
    env = DecoNavEnv("env2-static")
    obs, info = env.reset(seed=5)
    sim = env.core.sim
    assert obs in env.observation_space
    np.testing.assert_allclose(obs[:24], sim.ranges[0] / 3.5, rtol=1e-6)
    assert obs[24] == pytest.approx(min(info["goal_distance"] / env.core.goal_scale, 1.0))
    assert obs[25] == pytest.approx(sim.heading_err[0] / np.pi)
    assert np.all(obs[26:] == 0.0)  # standing still, no previous command
    obs, *_ = env.step(12)  # (0.22, 0)
    np.testing.assert_allclose(obs[26:], [1.0, 0.0, 1.0, 0.0])


def test_frame_stack_shifts_oldest_first():
    env = DecoNavEnv("env1-static", frame_stack=3)
    obs0, _ = env.reset(seed=0)
    f = env.core.frame_dim
    assert np.array_equal(obs0[:f], obs0[f : 2 * f])
    obs1, *_ = env.step(12)
    assert np.array_equal(obs1[: 2 * f], obs0[f:])
    assert not np.array_equal(obs1[2 * f :], obs0[2 * f :])


def test_seeding_reproduces_episodes():
    a, b = DecoNavEnv("env2-dynamic"), DecoNavEnv("env2-dynamic")
    oa, _ = a.reset(seed=42)
    ob, _ = b.reset(seed=42)
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for act in rng.integers(0, 15, 50):
        ra = a.step(int(act))
        rb = b.step(int(act))
        assert np.array_equal(ra[0], rb[0]) and ra[1] == rb[1]
        if ra[2] or ra[3]:
            break
    oc, _ = b.reset(seed=43)
    assert not np.array_equal(oa, oc)


def test_vector_env_matches_single_envs():
    n = 4
    vec = DecoNavVectorEnv("env1-dynamic", num_envs=n)
    obs, _ = vec.reset(seed=10)
    singles = [DecoNavEnv("env1-dynamic") for _ in range(n)]
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=10 + i)
        assert np.array_equal(o, obs[i])
    rng = np.random.default_rng(1)
    for _ in range(20):
        acts = rng.integers(0, 15, n)
        obs, rew, term, trunc, info = vec.step(acts)
        for i, env in enumerate(singles):
            if env._needs_reset:
                continue
            o, r, te, tr, _ = env.step(int(acts[i]))
            assert r == pytest.approx(rew[i])
            assert (te, tr) == (term[i], trunc[i])
            if te or tr:
                assert np.array_equal(o, info["final_obs"][i])
            else:
                assert np.array_equal(o, obs[i])


def test_same_step_autoreset_and_episode_stats():
    vec = DecoNavVectorEnv("env1-static", num_envs=8, seed=0)
    vec.reset(seed=0)
    ended = 0
    for _ in range(100):
        obs, rew, term, trunc, info = vec.step(np.full(8, 12))  # drive straight: mostly collisions
        done = term | trunc
        if done.any():
            assert np.array_equal(info["_final_obs"], done)
            assert np.array_equal(info["_episode"], done)
            ep = info["episode"]
            assert set(ep["outcome"][done]) <= {1, 2, 3}
            assert np.all(ep["l"][done] >= 1)
            assert np.all(vec.sim.steps[done] == 0)  # already reset in the same step
            assert np.all(obs[done][:, -4:] == 0.0)  # new episode: standing, no command
            ended += done.sum()
    assert ended > 0
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP


def test_make_vec_entry_point():
    envs = gym.make_vec(
        "deconav/env2-dynamic-v0", num_envs=3, vectorization_mode="vector_entry_point"
    )
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 30)
    obs, *_ = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space


def test_actions_nan_rejected_and_out_of_range_clipped():
    env = DecoNavEnv("env1-static", action_type="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    env.step(np.array([5.0, -7.0], dtype=np.float32))
    assert tuple(env.core.sim.vel[0]) == (0.22, -2.84)
    denv = DecoNavEnv("env1-static")
    denv.reset(seed=0)
    with pytest.raises(ValueError, match="out of range"):
        denv.step(15)


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        DecoNavEnv("env1-static").step(0)


def test_render_rgb_array():
    env = DecoNavEnv("env2-dynamic", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank picture


def test_log_lidar_scale_is_monotone_and_in_bounds():
    from deconav.envs.core import NavCore

    lin = NavCore("env2-static", 8, seed=0)
    log = NavCore("env2-static", 8, seed=0, lidar_scale="log")
    lin.reset()
    log.reset()
    b = lin.world.lidar.beams
    r = lin.sim.ranges.astype(float)
    lo, hi = lin.world.lidar.range_min, lin.world.lidar.range_max
    assert np.allclose(log.obs[:, :b], np.log(r / lo) / np.log(hi / lo), atol=1e-6)
    assert (log.obs[:, :b] >= 0).all() and (log.obs[:, :b] <= 1).all()
    order = np.argsort(r, axis=1)  # same order of beams in both scales
    for row in range(8):
        assert np.all(np.diff(log.obs[row, :b][order[row]]) >= -1e-6)
    assert log.single_observation_space.contains(log.obs[0])


def test_obstacle_tracks_in_the_robot_frame_nearest_first():
    """Hand-placed discs: positions and velocities rotated into the robot frame, far ones zero."""
    from deconav.envs.core import NavCore

    core = NavCore("env1-dynamic", 1, seed=0, obstacle_tracks=2)
    core.reset()
    b = core.world.lidar.beams
    assert core.frame_dim == b + 6 + 2 * 5
    assert core.single_observation_space.contains(core.obs[0])
    s = core.sim
    s.pose[0] = (0.0, 0.0, math.pi / 2)  # facing +y
    # Disc 0 ahead at 1 m moving toward the robot; disc 1 to the right at 0.5 m moving right
    # (away, along world +x); disc 2 beyond range (3.5 m from its surface).
    s.disc_pos[0] = [(0.0, 1.0), (0.5, 0.0), (3.8, 0.0)]
    s.disc_vel[0] = [(0.0, -0.3), (0.2, 0.0), (0.0, 0.0)]
    s.disc_active[0] = True
    tracks = core.obstacle_tracks([0]).reshape(2, 5)
    v = core.track_speed
    assert v == pytest.approx(0.3)  # the scenario's fastest disc
    r = core.world.lidar.range_max
    # Nearest first: disc 1 (surface 0.35 m) at robot-frame (0, -0.5), moving to the robot's
    # right (-y); then disc 0 (0.85 m) at (1, 0), moving toward the robot (-x).
    np.testing.assert_allclose(tracks[0], [1, 0, -0.5 / r, 0, -0.2 / v], atol=1e-6)
    np.testing.assert_allclose(tracks[1], [1, 1 / r, 0, -0.3 / v, 0], atol=1e-6)
    s.disc_active[0, 1] = False  # inactive (not yet appeared) and out of range: no track
    s.disc_pos[0, 0] = (0.0, 3.8)
    np.testing.assert_array_equal(core.obstacle_tracks([0]), 0.0)


def test_obstacle_tracks_reach_the_policy_and_static_scenes_give_zeros():
    env = DecoNavEnv("env1-static", obstacle_tracks=3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (24 + 6 + 15,)
    np.testing.assert_array_equal(obs[-15:], 0.0)  # no moving obstacles at all
    env = DecoNavEnv("env1-dynamic", obstacle_tracks=3, frame_stack=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    with pytest.raises(Exception, match="obstacle_tracks"):
        DecoNavEnv("env1-static", obstacle_tracks=-1)


def test_map_pose_observation_by_hand():
    """env2 spans [-2.6, 2.6] m both ways: (1.3, -2.6) at 90 degrees is (0.5, -1, 0, 1)."""
    from deconav.envs.core import NavCore

    core = NavCore("env2-dynamic", 2, seed=0, map_pose=True, path_hint=True, obstacle_tracks=1)
    core.reset()
    b = core.world.lidar.beams
    assert (core.pose_offset, core.track_offset, core.frame_dim) == (b + 7, b + 11, b + 16)
    core.sim.pose[1] = (1.3, -2.6, math.pi / 2)
    frame = core._observe(np.array([1]))[0][0]
    np.testing.assert_allclose(frame[b + 7 : b + 11], [0.5, -1.0, 0.0, 1.0], atol=1e-6)
    env = DecoNavEnv("env2-dynamic", map_pose=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_held_action_lookahead_against_hand_computed_collision_times():
    """Wall and disc ahead at known distances: the steps each action survives, by hand."""
    from deconav.envs.core import NavCore

    core = NavCore("env1-dynamic", 1, seed=0, obstacle_tracks=3, action_lookahead=10)
    core.reset()
    assert core.frame_dim == 24 + 6 + 3 * 5 + 15
    s, rows = core.sim, np.array([0])
    stay, ahead = 2, 12  # (v, w) = (0, 0) and (0.22, 0); index = i_v * 5 + i_w
    s.vel[0] = 0.0
    s.disc_active[0] = False  # first the static map alone
    # 0.486 m from the wall's inner face (y = 2) at 0.044 m per step: the gap is 0.222 m after
    # 6 steps and 0.178 m after 7, under the 0.2 m collision distance.
    s.pose[0] = (0.0, 1.514, math.pi / 2)
    survival = core.action_survival(rows)[0]
    assert survival[stay] == 1.0
    assert survival[ahead] == pytest.approx(0.6)
    # Half speed covers 0.22 m in 10 steps; full-speed tight turns (radius 0.147 m) curl away.
    assert survival[7] == survival[10] == survival[14] == 1.0
    # A disc 0.8 m ahead coming at 0.3 m/s (0.06 m per step), collision at 0.35 m centre
    # distance: standing, the gap is 0.23 m after 7 steps, 0.17 after 8; driving at it (0.104 m
    # per step together), 0.234 m after 4 and 0.13 after 5.
    s.pose[0] = (0.0, 0.0, 0.0)
    s.disc_pos[0] = [(0.8, 0.0), (0.0, -1.5), (-1.5, 0.0)]
    s.disc_vel[0] = [(-0.3, 0.0), (0.0, 0.0), (0.0, 0.0)]
    s.disc_active[0] = [True, False, False]
    survival = core.action_survival(rows)[0]
    assert survival[stay] == pytest.approx(0.7)
    assert survival[ahead] == pytest.approx(0.4)
    s.disc_active[0, 0] = False  # an untracked disc is not predicted
    assert core.action_survival(rows)[0][stay] == 1.0
    # With a switch after the first step, a step toward the wall has a way out (turn on the
    # spot), and no action ever scores less than held throughout.
    s.pose[0] = (0.0, 1.514, math.pi / 2)
    core.config.lookahead_switch = True
    assert core.action_survival(rows)[0][ahead] == 1.0
    rng = np.random.default_rng(0)
    for _ in range(30):
        core.step(rng.integers(0, 15, 1))
        core.config.lookahead_switch = False
        held = core.action_survival(rows)
        core.config.lookahead_switch = True
        assert np.all(core.action_survival(rows) >= held)
    env = DecoNavEnv("env1-dynamic", obstacle_tracks=3, action_lookahead=10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    with pytest.raises(Exception, match="action_lookahead"):
        DecoNavEnv("env1-dynamic", action_lookahead=5, action_type="continuous")


def test_turnback_lookahead_against_hand_computed_collision_times():
    """A disc walking away may turn back: the cautious columns see it, the prediction does not."""
    from deconav.envs.core import NavCore

    core = NavCore(
        "env1-dynamic", 1, seed=0, obstacle_tracks=3, action_lookahead=10, lookahead_turnback=True
    )
    core.reset()
    assert core.frame_dim == 24 + 6 + 3 * 5 + 2 * 15
    s, rows = core.sim, np.array([0])
    stay, ahead, n_act = 2, 12, 15
    s.vel[0] = 0.0
    # Robot at the origin facing +x, a disc 0.8 m behind it walking away at 0.3 m/s. Turned back
    # at once it closes 0.06 m per step: centre distance 0.32 m < 0.35 m after 8 steps, so 7
    # survived standing; driving away at 0.044 m per step it closes 0.016 m per step, which
    # takes 28 steps, more than the horizon. Constant velocity: never a collision.
    s.pose[0] = (0.0, 0.0, 0.0)
    s.disc_pos[0] = [(-0.8, 0.0), (0.0, -1.5), (-1.5, 0.0)]
    s.disc_vel[0] = [(-0.3, 0.0), (0.0, 0.0), (0.0, 0.0)]
    s.disc_active[0] = [True, False, False]
    survival = core.action_survival(rows)[0]
    assert survival[stay] == survival[ahead] == 1.0
    assert survival[n_act + stay] == pytest.approx(0.7)
    assert survival[n_act + ahead] == 1.0
    # Coming at the robot (0.8 m ahead, 0.3 m/s) both agree: the prediction is in the set.
    s.disc_pos[0, 0] = (0.8, 0.0)
    survival = core.action_survival(rows)[0]
    assert survival[stay] == survival[n_act + stay] == pytest.approx(0.7)
    assert survival[ahead] == survival[n_act + ahead] == pytest.approx(0.4)
    # On random states, with and without the switch: the first columns are the plain lookahead's,
    # and the cautious ones never exceed them.
    plain = NavCore("env1-dynamic", 1, seed=0, obstacle_tracks=3, action_lookahead=10)
    plain.reset()  # as many resets as core: the same episodes follow
    rng = np.random.default_rng(1)
    for switch in (False, True):
        core.reset()
        plain.reset()
        core.config.lookahead_switch = plain.config.lookahead_switch = switch
        for _ in range(40):
            a = rng.integers(0, 15, 1)
            core.step(a)
            plain.step(a)
            both = core.action_survival(rows)[0]
            np.testing.assert_array_equal(both[:n_act], plain.action_survival(rows)[0])
            assert np.all(both[n_act:] <= both[:n_act])
    with pytest.raises(Exception, match="lookahead_turnback"):
        DecoNavEnv("env1-dynamic", lookahead_turnback=True)


def test_reflecting_lookahead_by_hand_and_against_the_simulator(held_until_collision):
    """A cart driving into a wall comes back: by hand, and the simulator agrees step for step."""
    from deconav.envs.core import NavCore

    opts = dict(obstacle_tracks=3, action_lookahead=20, lookahead_reflect=True)
    core = NavCore("env1-dynamic", 1, seed=0, **opts)
    plain = NavCore("env1-dynamic", 1, seed=0, obstacle_tracks=3, action_lookahead=20)
    core.reset()
    plain.reset()
    assert core.frame_dim == plain.frame_dim  # one value per action, as without it
    stay, rows = 2, np.array([0])
    # Robot standing at (0, 1), a cart (r = 0.15 m) 0.5 m behind it at (0, 1.5), driving at the
    # wall (inner face y = 2) at 0.3 m/s, 0.06 m per step: at y = 1.80 after 5 steps, the 6th
    # would touch the wall (1.86 > 1.85), so it reflects to 1.74; then 1.68, ... 1.38 after 12
    # and 1.32 after 13, under the 0.35 m collision distance: 12 of 20 steps survived.
    for c in (core, plain):
        s = c.sim
        s.vel[0] = 0.0
        s.pose[0] = (0.0, 1.0, 0.0)
        s.disc_pos[0] = [(0.0, 1.5), (0.0, -1.5), (-1.5, 0.0)]
        s.disc_vel[0] = [(0.0, 0.3), (0.0, 0.0), (0.0, 0.0)]
        s.disc_active[0] = [True, False, False]
    assert plain.action_survival(rows)[0][stay] == 1.0  # constant velocity: through the wall
    assert core.action_survival(rows)[0][stay] == pytest.approx(0.6)
    # Every disc of env1-dynamic bounces, so for a held action the prediction is the simulator's
    # future: each action, held from a saved state, collides exactly when the lookahead said.
    horizon, checked = 20, 0
    rng = np.random.default_rng(3)
    core.reset()
    for _ in range(60):
        core.step(rng.integers(0, 15, 1))
        if core.sim.collided[0] or core.sim.reached[0] or core.sim.truncated[0]:
            core.reset()
            continue
        seen = core.tracked_discs(rows)[1][0]
        if not np.array_equal(seen, core.sim.disc_active[0]):
            continue  # a disc out of lidar range is not predicted
        predicted = core.action_survival(rows)[0] * horizon
        for a in range(15):
            survived = held_until_collision(core, a, horizon)
            if survived is not None:
                assert predicted[a] == pytest.approx(survived), a
                checked += 1
    assert checked > 300
    with pytest.raises(Exception, match="lookahead_reflect"):
        DecoNavEnv("env1-dynamic", lookahead_reflect=True)


def _survival_reference(core, k, reflect):
    """The lookahead's definition, step by step in Python: for each action and continuation,
    the steps clear of the map and of every tracked disc on its prediction (survived) and on its
    turn-back set (survived_back, a prefix of the same steps); the best of each over the
    continuations."""
    from deconav.sim.kernels import bounce, clearance_at, unicycle_step

    s, cfg, robot = core.sim, core.config, core.world.robot
    H, dt, cr = cfg.action_lookahead, core.world.episode.dt, robot.collision_radius
    acts = core.action_table
    seen = np.flatnonzero(core.tracked_discs(np.array([k]))[1][0])
    p0, u0, r = s.disc_pos[k, seen], s.disc_vel[k, seen], s.disc_radius[k, seen]
    future = [p0 + u0 * dt * t for t in range(H + 1)]
    if reflect:
        p, u = p0[None].copy(), u0[None].copy()
        for t in range(1, H + 1):
            for j in range(len(seen)):
                bounce(0, j, s.clear_field, *s.origin, s.res, 1 / s.res, p, u, r[j], dt)
            future[t] = p[0].copy()

    def clear(x, y, t):
        if clearance_at(s.clear_field, s.origin[0], s.origin[1], 1 / s.res, x, y) < cr:
            return False, False
        pairs = zip(future[t], r, strict=True)
        ok = all(math.hypot(x - fx, y - fy) - rj >= cr for (fx, fy), rj in pairs)
        back = True
        for (px, py), (ux, uy), rj in zip(p0, u0, r, strict=True):
            uu = ux * ux + uy * uy
            tau = min(max(((x - px) * ux + (y - py) * uy) / uu, -dt * t), dt * t) if uu else 0.0
            back = back and math.hypot(x - px - ux * tau, y - py - uy * tau) - rj >= cr
        return ok, ok and back

    limits = (dt, robot.v_max, robot.w_max, s.dv_max, s.dw_max)
    out = np.zeros(2 * len(acts))
    for a, (va, wa) in enumerate(acts):
        state = unicycle_step.py_func(*s.pose[k], *s.vel[k], va, wa, *limits)
        ok, back = clear(state[0], state[1], 1)
        best = best_back = 0
        if ok:
            for vc, wc in acts if cfg.lookahead_switch else [(va, wa)]:
                x = state
                survived, survived_back, alive_back = 1, int(back), back
                for t in range(2, H + 1):
                    x = unicycle_step.py_func(*x, vc, wc, *limits)
                    ok_t, back_t = clear(x[0], x[1], t)
                    if not ok_t:
                        break
                    survived = t
                    alive_back = alive_back and back_t
                    survived_back = t if alive_back else survived_back
                best, best_back = max(best, survived), max(best_back, survived_back)
        out[a], out[len(acts) + a] = best / H, best_back / H
    return out


@pytest.mark.parametrize("reflect, accel", [(False, False), (True, False), (False, True)])
def test_switching_turnback_lookahead_equals_its_definition(reflect, accel):
    """The compiled search (pruned, squared distances, held paths composed from one path per
    command) against the plain definition above, step by step, on random states of env2-dynamic
    with every option on; with acceleration limits the paths are stepped as they go."""
    from deconav.envs.core import NavCore

    opts = dict(obstacle_tracks=3, action_lookahead=20, lookahead_switch=True)
    core = NavCore("env2-dynamic", 4, seed=5, lookahead_turnback=True, lookahead_reflect=reflect,
                   **opts)  # fmt: skip
    if accel:  # 0.5 m/s^2 and 3 rad/s^2 at 0.2 s a step: commands take a few steps to reach
        core.sim.dv_max, core.sim.dw_max = 0.1, 0.6
    core.reset()
    from deconav.sim.kernels import clearance_many

    rng = np.random.default_rng(2)
    s, rows, compared, cautious_below = core.sim, np.arange(4), 0, 0
    while compared < 60:
        core.step(rng.integers(0, 15, 4))
        # Put each robot 0.5-1.2 m from one of its discs (where the search has work to do), on
        # free ground, at a random heading and speed.
        for k in rows:
            m = rng.integers(s.disc_pos.shape[1])
            ang, dist = rng.uniform(-math.pi, math.pi), rng.uniform(0.5, 1.2)
            x, y = s.disc_pos[k, m] + dist * np.array([math.cos(ang), math.sin(ang)])
            gap = clearance_many(s.clear_field, *s.origin, 1 / s.res, np.array([x]), np.array([y]))
            near = np.hypot(*(s.disc_pos[k] - (x, y)).T) - s.disc_radius[k]
            if gap[0] > 0.3 and near.min() > 0.3:
                s.pose[k] = (x, y, rng.uniform(-math.pi, math.pi))
                s.vel[k] = (rng.uniform(0, 0.22), rng.uniform(-1, 1))
        got = core.action_survival(rows)
        for k in rows:
            want = _survival_reference(core, k, reflect)
            np.testing.assert_allclose(got[k], want, atol=1e-6)
            compared += 1
            cautious_below += int((want[15:] < want[:15]).any())
    assert cautious_below >= 10  # the turn-back columns were exercised


@pytest.mark.parametrize("reward", [{}, {"gamma": 0.99, "terminal_potential_zero": True}])
def test_compiled_observation_and_reward_match_the_numpy_formulas(reward):
    """NavCore computes frames, potentials and rewards in compiled passes; here they are
    recomputed from the simulator's state with the formulas of deconav.envs.reward."""
    from deconav.envs.core import NavCore
    from deconav.envs.reward import base_reward, potential_terms

    core = NavCore("env2-dynamic", 32, seed=3, reward=reward, frame_stack=2)
    core.reset()
    cfg, sim, f = core.config.reward, core.sim, core.frame_dim
    lid = core.world.lidar
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(60):
        phi = core.phi.copy()
        actions = rng.integers(0, 15, 32)
        out = core.step(actions)
        cmd = core.action_table[actions]
        frame = np.c_[
            sim.ranges / lid.range_max,
            np.minimum(sim.goal_dist / core.goal_scale, 1.0),
            sim.heading_err / math.pi,
            sim.vel / (core.v_max, core.w_max),
            np.clip(cmd / (core.v_max, core.w_max), -1, 1),
        ]
        np.testing.assert_allclose(core.obs[:, -f:], frame, rtol=1e-6, atol=1e-7)
        nxt = np.stack(potential_terms(cfg, sim.goal_dist, sim.heading_err, sim.clearance), -1)
        terminated = sim.collided | sim.reached
        if cfg.terminal_potential_zero:
            nxt[terminated] = 0.0
        shaping = cfg.gamma * nxt - phi
        base = base_reward(cfg, sim.reached, sim.collided)
        np.testing.assert_allclose(out["reward_base"], base)
        np.testing.assert_allclose(np.c_[out["reward_progress"], out["reward_heading"],
                                         out["reward_clearance"]], shaping, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(out["reward"], base + shaping.sum(axis=1), atol=1e-12)
        assert np.array_equal(out["terminated"], terminated)
        np.testing.assert_allclose(core.phi, nxt, atol=1e-12)
        done = out["terminated"] | out["truncated"]
        ended += int(done.sum())
        if done.any():
            core.reset(done)
            fresh = np.stack(
                potential_terms(cfg, sim.goal_dist, sim.heading_err, sim.clearance), -1
            )
            np.testing.assert_allclose(core.phi[done], fresh[done], atol=1e-12)
            assert np.array_equal(core.obs[done][:, :f], core.obs[done][:, f:])  # both frames
    assert ended > 0  # resets were exercised


@pytest.mark.parametrize(
    "code",
    [
        "import deconav\nassert 'deconav.envs' not in sys.modules  # registering is light\n"
        "env = gym.make('deconav/env1-static-v0')",
        "env = gym.make('deconav:deconav/env1-static-v0')  # Gymnasium imports the package",
    ],
)
def test_gym_make_after_import_deconav_or_by_module_syntax(code):
    """In a fresh interpreter: the ids exist after a plain ``import deconav``, and Gymnasium's
    ``module:id`` syntax finds them without any import."""
    import subprocess
    import sys

    head = "import sys\nimport gymnasium as gym\n"
    tail = "\nobs, _ = env.reset(seed=0)\nprint(obs.shape)\n"
    out = subprocess.run([sys.executable, "-c", head + code + tail], capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    assert out.strip() == "(30,)"


def test_a_step_with_an_active_mask_observes_those_environments_as_a_full_step_does():
    """``NavCore.step(actions, active=mask)`` (an evaluation's running episodes): the active
    environments' observations, rewards and simulator state are bitwise those of a full step;
    the others stand as they were (observation, pose, time, moving obstacles)."""
    from deconav.envs.core import NavCore

    opts = dict(obstacle_tracks=3, action_lookahead=10, path_hint=True)
    full, part = (NavCore("env2-dynamic", 6, seed=2, **opts) for _ in range(2))
    full.reset()
    part.reset()
    rng = np.random.default_rng(1)
    active = np.array([True, False, True, True, False, True])
    for _ in range(40):
        a = rng.integers(0, 15, 6)
        before = part.obs.copy()
        sim_before = {k: getattr(part.sim, k).copy() for k in ("pose", "steps", "disc_pos")}
        out_full, out_part = full.step(a), part.step(a, active=active)
        np.testing.assert_array_equal(part.obs[active], full.obs[active])
        np.testing.assert_array_equal(out_part["reward"][active], out_full["reward"][active])
        np.testing.assert_array_equal(part.obs[~active], before[~active])
        for k, was in sim_before.items():
            np.testing.assert_array_equal(
                getattr(part.sim, k)[active], getattr(full.sim, k)[active]
            )
            np.testing.assert_array_equal(getattr(part.sim, k)[~active], was[~active])
