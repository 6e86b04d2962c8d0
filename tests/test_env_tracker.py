"""The env option ``obstacle_source: tracker``: observations from a lidar tracker per environment
(``envs/tracking.py``) instead of the simulator's true disc states."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from deconav.agents.config import train_config
from deconav.agents.ppo import train
from deconav.cli import main as cli_main
from deconav.deploy.simfeed import drive_episodes
from deconav.envs.core import NavCore
from deconav.evaluation.evaluate import evaluate

# An empty 6 m room; one wide disc (0.3 m) patrols a straight 5 m leg 0.7 m in front of the
# robot's start region: nothing occludes it, its velocity is constant but at the leg's ends, and
# 72 beams put 5-9 returns on it, so a tracker can follow it closely.
OPEN_PATROL = """\
name: open-patrol
description: an empty room, one disc patrolling a straight leg in front of the robot
map:
  resolution: 0.025
  bounds: [-3.1, -3.1, 3.1, 3.1]
  shapes:
    - {type: rectangle, center: [0.0, 3.05], size: [6.2, 0.1]}
    - {type: rectangle, center: [0.0, -3.05], size: [6.2, 0.1]}
    - {type: rectangle, center: [3.05, 0.0], size: [0.1, 6.2]}
    - {type: rectangle, center: [-3.05, 0.0], size: [0.1, 6.2]}
episode:
  dt: 0.2
  max_steps: 400
  start_regions: [[-0.2, -1.9, 0.2, -1.7]]
  goal_regions: [[-0.2, 2.4, 0.2, 2.6]]
moving_obstacles:
  - {motion: patrol, radius: 0.3, speed: [0.2, 0.3], count: 1,
     waypoints: [[-2.5, -1.1], [2.5, -1.1]]}
"""

OPTIONS = dict(beams=72, obstacle_tracks=3, action_lookahead=20)
STAY = 2  # the action (v, w) = (0, 0): the robot watches the disc pass


def test_tracker_observations_match_the_true_discs_on_a_clear_scene(tmp_path):
    path = tmp_path / "open-patrol.yaml"
    path.write_text(OPEN_PATROL)
    n = 8
    truth, tracked = (
        NavCore(str(path), n, seed=list(range(n)), obstacle_source=source, **OPTIONS)
        for source in ("truth", "tracker")
    )
    for core in (truth, tracked):
        core.reset()
    lay, r_max, v_scale = truth.layout, truth.world.lidar.range_max, truth.track_speed
    pos_err, vel_err, look_diff, seen_equal, extra = [], [], [], [], 0
    for t in range(60):
        a = truth.obs[:, lay["obstacle_tracks"]].reshape(n, 3, 5)
        b = tracked.obs[:, lay["obstacle_tracks"]].reshape(n, 3, 5)
        if t >= 4:  # a track is reported from its second scan; its velocity needs a few more
            seen_equal += list(a[:, 0, 0] == b[:, 0, 0])
            extra += int(np.sum(b[:, 1:, 0]))
            both = (a[:, 0, 0] == 1) & (b[:, 0, 0] == 1)
            pos_err += list(np.hypot(*(a[both, 0, 1:3] - b[both, 0, 1:3]).T) * r_max)
            vel_err += list(np.hypot(*(a[both, 0, 3:5] - b[both, 0, 3:5]).T) * v_scale)
            la = lay["action_lookahead"]
            look_diff += list(np.abs(truth.obs[both, la] - tracked.obs[both, la]).ravel())
        for core in (truth, tracked):
            core.step(np.full(n, STAY))
    # The simulator moves the same whatever the observation: both cores ran the same scenes.
    np.testing.assert_array_equal(truth.sim.disc_pos, tracked.sim.disc_pos)
    pos_err, vel_err, look_diff = map(np.asarray, (pos_err, vel_err, look_diff))
    assert np.all(seen_equal) and len(pos_err) > 400
    assert extra <= 0.15 * len(seen_equal)  # measured: a second track in 47 of 448 frames
    # Measured 2026-12-18 with the fitted centres (fit_disc) and one-ray discs placed where
    # the other rays passed (place_by_free_rays): centre error median 1e-7 m, 90th percentile
    # 6e-4 m (float32 observations); velocity error median 1e-6 m/s, 90th percentile 0.007 m/s;
    # the 20-step lookahead's values equal in 99.9 % of entries (mean difference 0.0001). With
    # the returns alone: 1e-3 m, 0.012 m/s, 99.4 %. Before the fit (returns pushed one radius
    # along their rays and averaged, which lands beyond the disc): 0.048 and 0.083 m, 0.083 and
    # 0.17 m/s, 95 % equal.
    assert np.median(pos_err) < 0.005 and np.percentile(pos_err, 90) < 0.02
    assert np.median(vel_err) < 0.01 and np.percentile(vel_err, 90) < 0.05
    assert np.mean(look_diff == 0) > 0.99 and np.mean(look_diff) < 0.002
    assert np.unique(truth.obs[:, lay["action_lookahead"]]).size > 3  # the lookahead varies


@pytest.mark.parametrize("scenario", ["env1-dynamic", "site-dynamic"])
def test_core_state_restores_the_trackers_bit_for_bit(scenario):
    # On a site the other core starts on other floors: the state brings the floors back, and
    # with them each tracker's plan.
    opts = dict(OPTIONS, obstacle_source="tracker")
    a = NavCore(scenario, 6, seed=5, **opts)
    b = NavCore(scenario, 6, seed=99, **opts)
    a.reset()
    b.reset()
    rng = np.random.default_rng(0)

    def run(core, actions):
        obs = []
        for act in actions:
            out = core.step(act)
            if (done := out["terminated"] | out["truncated"]).any():
                core.reset(done)
            obs.append(core.obs.copy())
        return np.array(obs)

    run(a, rng.integers(0, 15, (25, 6)))
    state = a.get_state()
    assert len(state["tracker.x"]) > 0  # tracks in flight: the state is not trivially empty
    b.set_state(state)
    later = rng.integers(0, 15, (30, 6))
    np.testing.assert_array_equal(run(a, later), run(b, later))
    truth = NavCore(scenario, 6, seed=5, **OPTIONS)
    with pytest.raises(ValueError, match="tracker"):
        truth.set_state(state)


def test_training_on_tracker_output_resumes_bit_for_bit(tmp_path):
    changes = {**OPTIONS, "action_lookahead": 4, "obstacle_source": "tracker"}
    tiny = {"num_envs": 8, "n_steps": 32, "hidden_sizes": [32, 32], "update_epochs": 2,
            "num_minibatches": 2, "eval_episodes": 4, "eval_every": 10**6, "tensorboard": False}  # fmt: skip
    cfg = train_config("ppo-sca", overrides={**tiny, "total_steps": 5 * 256, **changes})
    straight, split = tmp_path / "straight", tmp_path / "split"
    train("env1-dynamic", cfg, straight, progress=False)
    train("env1-dynamic", cfg, split, progress=False, max_iterations=2)
    train("env1-dynamic", None, split, resume=True, progress=False)
    a = torch.load(straight / "model.pt", weights_only=True)["model"]
    b = torch.load(split / "model.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.mark.parametrize(
    "sets, problem",
    [
        (["obstacle_source=radar"], "env.obstacle_source: use 'truth' or 'tracker'"),
        (["obstacle_source=tracker"], "env.obstacle_source: 'tracker' needs obstacle_tracks"),
    ],
)
def test_bad_obstacle_source_is_one_line(tmp_path, capsys, sets, problem):
    argv = ["train", "env1-dynamic", "--out", str(tmp_path / "run")]
    for s in sets:
        argv += ["--set", s]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0]
    assert not (tmp_path / "run").exists()


def test_navigator_on_sim_scans_takes_eval_actions_for_a_tracker_trained_model():
    # The navigator's own lidar tracker on the simulator's scans, against the model on the
    # env's observation (its TrackerBatch): the same tracks, so the same action at every step.
    model = "models/env1-dynamic/ppo-sca-lookahead-tracker"
    driven = drive_episodes(model, range(6))
    assert driven.commands > 200 and driven.mismatches == 0
    ev = evaluate("env1-dynamic", model, episodes=6, seed=0)
    np.testing.assert_array_equal(driven.outcome, ev.episodes.outcome)


@pytest.mark.parametrize("source", ["truth", "tracker"])
def test_a_reset_of_no_environment_changes_nothing(source):
    # The usual loop resets where episodes ended, and in most steps none did: an all-False mask
    # is a no-op (it used to fail reshaping the obstacle tracks of zero rows).
    core = NavCore("env1-dynamic", 4, seed=0, obstacle_source=source, **OPTIONS)
    core.reset()
    core.step(np.full(4, STAY))
    obs, state = core.obs.copy(), core.get_state()
    core.reset(np.zeros(4, dtype=bool))
    np.testing.assert_array_equal(core.obs, obs)
    for key, value in core.get_state().items():
        np.testing.assert_array_equal(value, state[key])


# Generated floors without clutter or dropped material: the known plan is the whole static map,
# so every return off a floor's plan is a worker's or a cart's.
CLEAR_SITE = """\
name: clear-site
description: site-dynamic floors without clutter
extends: site-dynamic
clutter: {pallets: 0, stacks: 0, sheets: 0, scaffolds: 0, buckets: 0, drums: 0,
          partial_walls: 0}
crowd: {workers: [1, 3], worker_speed: [0.1, 0.3], pause: [2.0, 10.0], carts: [0, 1],
        drops: [0, 0]}
"""


def test_on_a_site_each_tracker_reads_its_own_floor_plan(tmp_path):
    # Four environments, each on its own generated floor, a new floor at every episode: a
    # tracker on any plan but its own would track that floor's walls. Every track lies on a
    # true mover, the movers the scan hits are tracked, and after the floors change each
    # tracker holds its new floor's plan.
    path = tmp_path / "clear-site.yaml"
    path.write_text(CLEAR_SITE)
    n = 4
    core = NavCore(str(path), n, seed=list(range(n)), obstacle_source="tracker",
                   layout_episodes=1, **OPTIONS)  # fmt: skip
    core.reset()
    s, rng = core.sim, np.random.default_rng(0)
    beams = core.world.lidar.beams
    angles = np.arange(beams) * (2.0 * np.pi / beams)
    seen = found = tracks = stray = 0
    floors = {i: core.site_layouts.floors[i].seed for i in range(n)}
    for _ in range(150):
        for i in range(n):
            assert core.trackers.trackers[i]._clear is core.site_layouts.floors[i].plan_clearance()
            on = s.disc_active[i]
            discs, tr = s.disc_pos[i, on], core.trackers._tracks[i]
            r = s.ranges[i].astype(np.float64)
            hit = r < core.world.lidar.range_max
            x, y, th = s.pose[i]
            ends = np.c_[x + r[hit] * np.cos(th + angles[hit]), y + r[hit] * np.sin(th + angles[hit])]  # fmt: skip
            for (dx, dy), rad in zip(discs, s.disc_radius[i, on], strict=True):
                if np.any(np.abs(np.hypot(ends[:, 0] - dx, ends[:, 1] - dy) - rad) < 0.02):
                    seen += 1
                    found += bool(len(tr)) and np.hypot(*(tr[:, :2] - [dx, dy]).T).min() < 0.3
            tracks += len(tr)
            if len(tr):
                near = np.hypot(*(tr[:, None, :2] - discs[None]).transpose(2, 0, 1))
                stray += int(np.sum(near.min(axis=1, initial=9.0) > 0.45))
        out = core.step(rng.integers(0, core.single_action_space.n, n))
        if (done := out["terminated"] | out["truncated"]).any():
            core.reset(done)
    changed = sum(core.site_layouts.floors[i].seed != floors[i] for i in range(n))
    print("STATS", seen, found / seen, tracks, stray, changed)
    assert changed >= 2 and seen > 100
    assert found >= 0.9 * seen and stray <= 0.02 * tracks
