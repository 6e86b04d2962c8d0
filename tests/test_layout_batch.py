"""A batch where every environment drives its own floor (issue 23 item 4).

Truth: each environment of a many-layout batch must behave, bit for bit, as a one-environment
simulator of its own layout with the same random stream: its lidar sees its own map, its discs
move on its own map, and its starts and goals come from its own free space.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from deconav.envs import load_scenario
from deconav.envs.sites import HELD_OUT_SEED, episode_scenario
from deconav.sim import BatchSim

SEEDS = [3, 11, 12, 40, HELD_OUT_SEED + 5]


@pytest.fixture(scope="module")
def worlds():
    sc = load_scenario("site-dynamic")
    return sc, [episode_scenario(sc, s).world for s in SEEDS]


def _commands(rng, n):
    return np.c_[rng.uniform(0, 0.22, n), rng.uniform(-1.5, 1.5, n)]


def _same(multi: BatchSim, i: int, one: BatchSim) -> None:
    m = one.disc_pos.shape[1]
    for name in ("pose", "vel", "goal", "ranges", "clearance", "collided", "reached", "steps"):
        np.testing.assert_array_equal(getattr(multi, name)[i], getattr(one, name)[0], err_msg=name)
    for name in ("disc_pos", "disc_vel", "disc_active"):
        np.testing.assert_array_equal(getattr(multi, name)[i, :m], getattr(one, name)[0])
    assert not multi.disc_active[i, m:].any()  # the rows this layout does not use


def test_every_environment_steps_as_a_simulator_of_its_own_layout(worlds):
    sc, ws = worlds
    multi = BatchSim(sc.world, len(ws), layouts=ws, max_discs=8)
    multi.seed(SEEDS)
    ones = [BatchSim(w, 1, seed=s) for w, s in zip(ws, SEEDS, strict=True)]
    assert len({w.grid.shape for w in ws}) > 1  # floors of different sizes share the stacks
    multi.reset()
    for one in ones:
        one.reset()
    rng = np.random.default_rng(0)
    for _ in range(250):
        cmd = _commands(rng, len(ws))
        multi.step(cmd)
        for i, one in enumerate(ones):
            one.step(cmd[i : i + 1])
            _same(multi, i, one)
        done = multi.collided | multi.reached | multi.truncated
        multi.reset(done)
        for i in np.flatnonzero(done):
            ones[i].reset()


def test_a_replaced_layout_starts_on_the_new_floor_and_leaves_the_others(worlds):
    sc, ws = worlds
    a = BatchSim(sc.world, len(ws), layouts=ws, max_discs=8)
    b = BatchSim(sc.world, len(ws), layouts=ws, max_discs=8)
    for sim in (a, b):
        sim.seed(SEEDS)
        sim.reset()
    rng = np.random.default_rng(1)
    for _ in range(20):
        cmd = _commands(rng, len(ws))
        a.step(cmd)
        b.step(cmd)
    new = episode_scenario(sc, 77).world
    one = BatchSim(new, 1)
    one.rng[0] = b.rng[2]
    b.set_layout(2, new)
    b.reset(np.arange(len(ws)) == 2)
    one.reset()
    _same(b, 2, one)
    assert b.layout(2).world is new and a.layout(2).world is ws[2]
    for _ in range(30):
        cmd = _commands(rng, len(ws))
        a.step(cmd)
        b.step(cmd)
        one.step(cmd[2:3])
    _same(b, 2, one)
    for i in (0, 1, 3, 4):  # untouched environments go on bit for bit
        np.testing.assert_array_equal(a.pose[i], b.pose[i])
        np.testing.assert_array_equal(a.ranges[i], b.ranges[i])


def test_layouts_must_share_the_batch_rules(worlds):
    import dataclasses

    sc, ws = worlds
    other = dataclasses.replace(ws[1], lidar=dataclasses.replace(ws[1].lidar, beams=36))
    with pytest.raises(ValueError, match="lidar differs"):
        BatchSim(sc.world, 2, layouts=[ws[0], other])
    with pytest.raises(ValueError, match="holds 0"):
        BatchSim(sc.world, 2, layouts=[ws[0], ws[1]], max_discs=0)
    single = BatchSim(ws[0], 2)
    with pytest.raises(Exception, match="shares one map"):
        single.set_layout(0, ws[1])


# -- NavCore on a site scenario ------------------------------------------------------------------

OPTIONS = dict(path_hint=True, obstacle_tracks=2, action_lookahead=4, lookahead_turnback=True,
               lookahead_reflect=True, map_pose=True, frame_stack=2)  # fmt: skip
REWARD = {"progress_metric": "geodesic", "geodesic_resolution": 0.1}


def test_a_site_core_observes_every_floor_as_a_core_of_that_floor_alone():
    """Observations (path hint on the known plan, tracks, lookahead, map pose) and rewards of
    each environment of one batch equal a one-environment core of its own floor, bitwise."""
    from deconav.envs import NavCore

    sc = load_scenario("site-dynamic")
    multi = NavCore(sc, len(SEEDS), seed=SEEDS, layout_seeds=SEEDS, reward=REWARD, **OPTIONS)
    ones = [NavCore(episode_scenario(sc, s), 1, seed=[s], reward=REWARD, **OPTIONS) for s in SEEDS]
    assert multi.config.reward.progress_metric == "geodesic"
    multi.reset()
    for one in ones:
        one.reset()
    live = np.ones(len(SEEDS), dtype=bool)
    rng = np.random.default_rng(3)
    for _ in range(80):
        a = rng.integers(0, 15, len(SEEDS))
        out = multi.step(a)
        for i, one in enumerate(ones):
            o = one.step(a[i : i + 1])
            if live[i]:
                np.testing.assert_array_equal(multi.obs[i], one.obs[0])
                assert out["reward"][i] == o["reward"][0]
        live &= out["outcome"] == 0
    assert live.any()  # still compared at the end


def _floor_seeds(core) -> list[int]:
    return [f.seed for f in core.site_layouts.floors]


def test_training_floors_come_in_order_below_the_held_out_range_and_change_on_schedule():
    from deconav.envs import NavCore
    from deconav.envs.layouts import base_seed

    core = NavCore("site-static", 3, seed=0, layout_episodes=2)
    core.seed_layouts(7)
    base = base_seed(7)
    assert _floor_seeds(core) == [base, base + 1, base + 2]
    core.reset()  # episode 1 on each floor
    core.reset(np.array([True, False, True]))  # episode 2 for envs 0 and 2
    assert _floor_seeds(core) == [base, base + 1, base + 2]
    core.reset(np.array([False, True, True]))  # env 1: episode 2; env 2: a new floor
    assert _floor_seeds(core) == [base, base + 1, base + 3]
    np.testing.assert_array_equal(core.sim.layout(2).world.grid.occupied,
                                  episode_scenario(core.scenario, base + 3).world.grid.occupied)  # fmt: skip
    assert all(s < HELD_OUT_SEED for s in _floor_seeds(core))
    other = NavCore("site-static", 3, seed=0, layout_episodes=2)
    other.seed_layouts(8)
    assert _floor_seeds(other)[0] != base
    core.site_layouts.close()
    other.site_layouts.close()


def test_a_site_core_continues_bit_for_bit_from_its_state():
    """A checkpoint's state (floors, counters, maps, sim) restored into a fresh core continues
    exactly, floor changes included."""
    from deconav.envs import NavCore

    def make():
        core = NavCore("site-dynamic", 3, seed=0, layout_episodes=1, path_hint=True, reward=REWARD)
        core.seed_layouts(5)
        core.reset()
        return core

    a = make()
    rng = np.random.default_rng(4)
    actions = rng.integers(0, 15, (400, 3))

    def run(core, steps):
        for a_t in steps:
            out = core.step(a_t)
            done = out["terminated"] | out["truncated"]
            if done.any():
                core.reset(done)

    run(a, actions[:150])
    state = a.get_state()
    b = make()
    b.set_state(state)
    run(a, actions[150:])
    run(b, actions[150:])
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.sim.pose, b.sim.pose)
    assert _floor_seeds(a) == _floor_seeds(b) and a.site_layouts.counter > 3  # floors changed
    for core in (a, b):
        core.site_layouts.close()


def test_an_evaluation_of_a_site_equals_its_episodes_run_one_by_one():
    from deconav.envs import NavCore
    from deconav.envs.episodes import optimal_lengths, run_seeded_episodes

    sc = load_scenario("site-dynamic")

    def act(obs):  # a deterministic policy that reads the observation
        return (np.abs(obs[:, :24]).sum(1) * 1000).astype(np.int64) % 15

    batch = run_seeded_episodes(sc, act, SEEDS)
    for k, s in enumerate(SEEDS):
        one = NavCore(episode_scenario(sc, s), 1, seed=[s])
        one.reset()
        outcome = 0
        while not outcome:
            outcome = int(one.step(act(one.obs))["outcome"][0])
        assert (outcome, int(one.sim.steps[0])) == (batch.outcome[k], batch.steps[k])
    again = dataclasses.replace(batch, optimal=None)  # L* with each floor drawn again
    np.testing.assert_array_equal(optimal_lengths(sc, again), batch.optimal)


# -- the moving layer's two rules ------------------------------------------------------------------


def test_a_pausing_worker_reports_zero_velocity_and_a_moving_one_its_motion(worlds):
    sc, ws = worlds
    sim = BatchSim(sc.world, len(ws), layouts=ws, max_discs=8)
    sim.seed(SEEDS)
    sim.reset()
    dt = sc.world.episode.dt
    paused = moving = 0
    for _ in range(300):
        before = sim.disc_pos.copy()
        sim.step(np.zeros((len(ws), 2)))
        kept = sim.disc_active & (sim.disc_kind == 1)  # patrols: workers, carts, material
        moved = np.hypot(*(sim.disc_pos - before).transpose(2, 0, 1))
        speed = np.hypot(*sim.disc_vel.transpose(2, 0, 1))
        still = kept & (moved == 0.0) & (sim.disc_speed > 0)
        assert (speed[still] == 0.0).all()  # a worker at a work spot stands still
        going = kept & (moved > 1e-9)
        assert (speed[going] * dt >= moved[going] - 1e-9).all()
        paused += still.sum()
        moving += going.sum()
        sim.reset(sim.collided | sim.reached | sim.truncated)
    assert paused > 50 and moving > 50


def test_material_is_never_dropped_at_the_goal():
    """A drop whose spot lies at the goal is left out of the episode (its spot is its own: a
    random cell instead could be a door)."""
    sc = load_scenario("site-dynamic")
    ws = [episode_scenario(sc, s).world for s in range(60)]
    sim = BatchSim(sc.world, len(ws), layouts=ws, max_discs=8)
    sim.seed(0)
    tol = sc.world.episode.goal_tolerance + sc.world.robot.collision_radius + 0.1
    cancelled = 0
    for _ in range(30):
        sim.reset()
        drop = (sim.disc_kind == 1) & (sim.disc_appear_lo >= 0)  # material with a drop spot
        near = np.hypot(*(sim.disc_pos - sim.goal[:, None]).transpose(2, 0, 1))
        near -= sim.disc_radius + tol
        assert (sim.disc_appear[drop & (near <= 0)] == -1).all()
        cancelled += int((drop & (near <= 0)).sum())
        spot = sim.disc_wp[:, :, 0]  # a drop never moves off its spot
        np.testing.assert_array_equal(sim.disc_pos[drop], spot[drop])
    assert cancelled > 0  # the rule was exercised


def test_the_trainer_refuses_evaluation_floors_from_the_held_out_range(tmp_path, capsys):
    from deconav.cli import main

    out = tmp_path / "run"
    args = ["train", "site-static", "--algo", "ppo-s", "--steps", "1000", "--out", str(out)]
    assert main([*args, "--set", f"eval_seed={HELD_OUT_SEED - 50}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eval_seed" in err[0] and "held out" in err[0]
    assert not out.exists()
