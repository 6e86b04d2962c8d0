"""Scenarios (shipped and user-written), their episode sampling, and the command line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import skfmm

from deconav.cli import main
from deconav.envs import builtin_names, load_scenario
from deconav.errors import DecoNavError
from deconav.sim import BatchSim

PAPER = ["env1-static", "env1-dynamic", "env2-static", "env2-dynamic"]


def test_builtin_scenarios_listed():
    assert set(PAPER) <= set(builtin_names())
    sc = load_scenario("env2-dynamic")
    assert sc.world.num_discs == 4
    assert sc.world.grid.width == pytest.approx(5.2)
    assert load_scenario("env1-dynamic").world.num_discs == 3


def geodesic_from(grid, inflate: float, goal: np.ndarray) -> np.ndarray:
    """Shortest-path distance to ``goal`` over the grid inflated by ``inflate`` (fast marching)."""
    X, Y = grid.cell_centers()
    phi = np.hypot(X - goal[0], Y - goal[1]) - grid.resolution
    blocked = grid.clearance < inflate
    return np.asarray(skfmm.distance(np.ma.MaskedArray(phi, blocked), dx=grid.resolution))


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER)
def test_episodes_solvable_with_time_to_spare(name):
    """Start/goal clear, far enough apart, connected; the step limit is at least twice the time
    the optimal path needs at full speed (design section 5)."""
    sc = load_scenario(name)
    w = sc.world
    sim = BatchSim(w, 60, seed=123)
    sim.reset()
    ep = w.episode
    res = w.grid.resolution
    for i in range(sim.num_envs):
        start, goal = sim.pose[i, :2], sim.goal[i]
        assert np.hypot(*(start - goal)) >= ep.min_goal_distance
        dist = geodesic_from(w.grid, w.robot.collision_radius, goal)
        r, c = w.grid.world_to_cell(*start)
        length = dist[r, c]
        assert not np.ma.is_masked(length), f"{name}: episode {i} start not connected to goal"
        steps_needed = float(length) / (w.robot.v_max * ep.dt)
        assert 2 * steps_needed <= ep.max_steps, (name, i, float(length))
        assert sim.clearance[i] >= ep.spawn_clearance - res


def test_user_scenario_from_map_server(tmp_path):
    from deconav.sim import rasterize, save_map_server

    grid = rasterize((-1.5, -1.5, 1.5, 1.5), 0.05, [
        {"type": "rectangle", "center": [0, 1.45], "size": [3, 0.1]},
        {"type": "rectangle", "center": [0, -1.45], "size": [3, 0.1]},
        {"type": "rectangle", "center": [1.45, 0], "size": [0.1, 3]},
        {"type": "rectangle", "center": [-1.45, 0], "size": [0.1, 3]},
    ])  # fmt: skip
    save_map_server(grid, tmp_path / "map.yaml")
    # A bare map_server file is a scenario ...
    sc = load_scenario(str(tmp_path / "map.yaml"))
    assert np.array_equal(sc.world.grid.occupied, grid.occupied)
    # ... and a scenario can use it with start and goal regions.
    (tmp_path / "site.yaml").write_text(
        "map: {map_server: map.yaml}\n"
        "episode: {min_goal_distance: 1.0, start_regions: [[-1, -1, -0.5, 1]],"
        " goal_regions: [[0.5, -1, 1, 1]]}\n"
    )
    sim = BatchSim(load_scenario(str(tmp_path / "site.yaml")).world, 32, seed=0)
    sim.reset()
    assert np.all(sim.pose[:, 0] <= -0.5 + 0.05) and np.all(sim.goal[:, 0] >= 0.5 - 0.05)


BAD = {
    "malformed.yaml": ("map: [unclosed", "not valid YAML"),
    "section.yaml": ("maps: {}\n", "maps"),
    "field.yaml": ("extends: env1-static\nrobot: {v_maxx: 1}\n", "robot.v_maxx"),
    "type.yaml": ("extends: env1-static\nlidar: {beams: many}\n", "lidar.beams"),
    "shape.yaml": (
        "map: {resolution: 0.05, bounds: [0, 0, 2, 2], shapes: [{type: blob}]}\n",
        "map.shapes[0].type",
    ),
    "missing_map.yaml": ("map: {map_server: nowhere.yaml}\n", "nowhere.yaml"),
    "patrol.yaml": (
        "extends: env1-static\nmoving_obstacles: [{motion: patrol, waypoints: [[-1.5, 0.8], "
        "[0, 0.8]]}]\n",
        "moving_obstacles[0].waypoints[0]",
    ),
}


@pytest.mark.parametrize("fname", sorted(BAD))
def test_bad_scenarios_name_file_and_field(tmp_path, fname):
    text, needle = BAD[fname]
    path = tmp_path / fname
    path.write_text(text)
    with pytest.raises(DecoNavError) as err:
        load_scenario(str(path))
    assert fname in str(err.value) or "nowhere.yaml" in str(err.value)
    assert needle in str(err.value)


def test_corrupt_map_image(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P5 not really an image")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(DecoNavError, match=r"m\.yaml: image: cannot read image"):
        load_scenario(str(tmp_path / "m.yaml"))


def test_cli_errors_exit_2_with_one_line(tmp_path, capsys):
    assert (
        main(["render", "no-such-scenario", "goal-seeker", "--out", str(tmp_path / "a.png")]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no-such-scenario" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: [unclosed")
    assert main(["render", str(bad), "goal-seeker", "--out", str(tmp_path / "a.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert "bad.yaml" in err and err.count("\n") == 0
    assert main(["render", "env1-static", "nobody", "--out", str(tmp_path / "a.png")]) == 2
    assert "nobody" in capsys.readouterr().err
    assert main(["train", "--steps", "10"]) == 2  # no scenario and nothing to resume
    assert "SCENARIO" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert "config.yaml" in err and err.count("\n") == 0


def test_cli_scenarios_lists_every_scenario():
    out = subprocess.run(
        [sys.executable, "-m", "deconav.cli", "scenarios"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for name in builtin_names():
        assert name in out


@pytest.mark.slow
def test_cli_render_writes_gif_and_png(tmp_path, capsys):
    assert main(["render", "env1-static", "goal-seeker", "--out", str(tmp_path / "e.gif")]) == 0
    assert main(["render", "env2-dynamic", "goal-seeker", "--out", str(tmp_path / "e.png")]) == 0
    import imageio.v3 as iio

    gif = iio.imread(tmp_path / "e.gif")
    assert gif.ndim == 4 and gif.shape[0] > 5  # an animation, one frame per step
    assert iio.imread(tmp_path / "e.png").ndim == 3
    assert "success" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["eval", "render", "imitate"])
def test_help_names_every_registered_controller(command, capsys, monkeypatch):
    """The help reads the registry: a controller added there is listed without a second edit."""
    import re

    from deconav.evaluation import rollout

    monkeypatch.setitem(rollout.CONTROLLERS, "zz-new-planner", rollout.CONTROLLERS["astar"])
    assert main([command, "-h"]) == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps long help lines
    text = re.sub(r"- ", "-", text)  # ... and may wrap at a hyphen
    for name in rollout.CONTROLLERS:
        assert name in text, name
