"""A batch where every environment drives its own floor (issue 23 item 4).

Truth: each environment of a many-layout batch must behave, bit for bit, as a one-environment
simulator of its own layout with the same random stream: its lidar sees its own map, its discs
move on its own map, and its starts and goals come from its own free space.
"""

from __future__ import annotations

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
