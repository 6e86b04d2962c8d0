"""Issue 25's hostile inputs, one test per class: each must be one line naming the file and field
(exit status 2 from the CLI), refused before long work, or accepted with the right meaning."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from deconav.cli import main
from deconav.envs import DecoNavEnv, DecoNavVectorEnv
from deconav.envs.scenario import load_scenario
from deconav.errors import ConfigError, DecoNavError
from deconav.sim.grid import load_map_server, rasterize
from deconav.sim.limits import MAX_BEAMS, MAX_DISCS, MAX_IMAGE_PIXELS, MAX_MAP_CELLS
from deconav.yaml_io import loads, read_mapping

MODEL = Path(__file__).resolve().parents[1] / "models" / "env1-static" / "ppo-s" / "model.pt"

ROOM = """\
map:
  resolution: 0.05
  bounds: [-2.1, -2.1, 2.1, 2.1]
  shapes:
    - {type: rectangle, center: [0.0, 2.05], size: [4.2, 0.1]}
    - {type: rectangle, center: [0.0, -2.05], size: [4.2, 0.1]}
    - {type: rectangle, center: [2.05, 0.0], size: [0.1, 4.2]}
    - {type: rectangle, center: [-2.05, 0.0], size: [0.1, 4.2]}
"""


def scenario_error(tmp_path: Path, text: str, name: str = "s.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(DecoNavError) as err:
        load_scenario(str(path))
    message = str(err.value)
    assert name in message and "\n" not in message
    return message


def cli_error(capsys, argv: list[str]) -> str:
    """Run ``deconav ARGV`` in this process; it must exit 2 with one line on stderr."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    return err


# -- sizes ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "map_text",
    [
        "{resolution: 0.000001, bounds: [0, 0, 4, 4]}",
        "{resolution: 1e-6, bounds: [0, 0, 4, 4]}",
        "{resolution: 0.05, bounds: [-5e5, -5e5, 5e5, 5e5]}",
        "{resolution: 0.05, bounds: [-1000, -1000, 1000, 1000]}",
    ],
)
def test_huge_maps_refused_before_allocating(tmp_path, map_text):
    t0 = time.perf_counter()
    message = scenario_error(tmp_path, f"map: {map_text}\n")
    assert "map.resolution" in message and f"{MAX_MAP_CELLS:,}" in message
    assert time.perf_counter() - t0 < 1.0


def test_the_largest_map_allowed_loads(tmp_path):
    # 204.8 m square at 5 cm: exactly the cell limit, one wall; rasterised on its window only.
    t0 = time.perf_counter()
    grid = rasterize(
        (0, 0, 204.8, 204.8), 0.05, [{"type": "circle", "center": [5, 5], "radius": 1}]
    )
    assert grid.shape == (4096, 4096) and grid.occupied.sum() > 0
    assert time.perf_counter() - t0 < 10


def test_too_many_beams_and_discs(tmp_path):
    m = scenario_error(tmp_path, ROOM + "lidar: {beams: 100000000}\n")
    assert "lidar.beams" in m and f"{MAX_BEAMS:,}" in m
    m = scenario_error(tmp_path, ROOM + "moving_obstacles: [{radius: 0.05, count: 100000}]\n")
    assert "moving_obstacles[0].count" in m and f"{MAX_DISCS:,}" in m


def write_pgm_header(path: Path, width: int, height: int) -> None:
    path.write_bytes(f"P5\n{width} {height}\n255\n".encode() + b"\0" * 64)


@pytest.mark.parametrize("side", [13000, 100000])
def test_huge_images_refused_from_their_header(tmp_path, side):
    write_pgm_header(tmp_path / "m.pgm", side, side)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"m\.yaml: image: .*limit of 16,777,216") as err:
        load_map_server(tmp_path / "m.yaml")
    assert "\n" not in str(err.value) and time.perf_counter() - t0 < 1.0
    assert MAX_IMAGE_PIXELS == 16_777_216


# -- YAML ----------------------------------------------------------------------------------------


def test_scientific_notation_is_a_number():
    assert loads("a: 1e-6\nb: -5e5\nc: 3E+2\nd: 1.5\ne: 7\nf: .inf\ng: 1e") == {
        "a": 1e-6, "b": -5e5, "c": 300.0, "d": 1.5, "e": 7, "f": float("inf"), "g": "1e",
    }  # fmt: skip


def test_scientific_notation_in_a_scenario(tmp_path):
    plain = tmp_path / "a.yaml"
    plain.write_text(ROOM)
    sci = tmp_path / "b.yaml"
    sci.write_text(
        ROOM.replace("0.05", "5e-2").replace("[-2.1, -2.1, 2.1, 2.1]", "[-21e-1, -2.1, 2.1, 2.1]")
    )
    a, b = load_scenario(str(plain)).world.grid, load_scenario(str(sci)).world.grid
    assert np.array_equal(a.occupied, b.occupied) and a.resolution == b.resolution == 0.05


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[" * 10000, "nested too deeply"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("", "expected a mapping"),
        (
            "a: &a [1,1,1,1,1,1,1,1,1,1]\n"
            + "".join(
                f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n"
                for p, c in zip("abcdefg", "bcdefgh", strict=True)
            ),
            "aliases expanded",
        ),
    ],
)
def test_unusable_yaml_is_one_line(tmp_path, text, needle):
    assert needle in scenario_error(tmp_path, text)


def test_unreadable_yaml_files(tmp_path):
    with pytest.raises(ConfigError, match="is a directory"):
        read_mapping(tmp_path)
    with pytest.raises(DecoNavError, match="is a directory"):
        load_scenario(str(tmp_path))
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ConfigError, match="not UTF-8"):
        read_mapping(tmp_path / "bin.yaml")


# -- accepted nonsense ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ("robot: {v_max: .inf}\n", "robot.v_max"),
        ("robot: {v_max: 50}\n", "robot.v_max"),  # 10 m a step: through any wall
        ("robot: {w_max: .nan}\n", "robot.w_max"),
        ("episode: {spawn_clearance: -1}\n", "episode.spawn_clearance"),
        ("episode: {min_goal_distance: 10}\n", "episode.min_goal_distance"),
        ("episode: {max_steps: 0}\n", "episode.max_steps"),
        ("lidar: {range_max: .inf}\n", "lidar.range_max"),
        ("moving_obstacles: [{radius: 3}]\n", "moving_obstacles[0].radius"),
        ("moving_obstacles: [{radius: 0.15, count: 1000}]\n", "moving_obstacles"),
        ("moving_obstacles: [{radius: 0.15, speed: 5}]\n", "moving_obstacles[0].speed"),
        ("moving_obstacles: [{radius: 0.15, turn_std: -1}]\n", "moving_obstacles[0].turn_std"),
    ],
)
def test_nonsense_values_refused(tmp_path, extra, field):
    assert f": {field}: " in scenario_error(tmp_path, ROOM + extra)


def test_min_goal_distance_honoured_when_accepted(tmp_path):
    # Diagonal of the 4 m room's free space (spawn clearance 0.3 m): 4.8 m; 3.5 m is possible
    # only from near the corners, not from the centre (farthest goal 2.4 m): refused...
    m = scenario_error(tmp_path, ROOM + "episode: {min_goal_distance: 3.5}\n")
    assert "episode.min_goal_distance" in m
    # ... and 2.4 m is possible from everywhere.
    (tmp_path / "ok.yaml").write_text(ROOM + "episode: {min_goal_distance: 2.3}\n")
    env = DecoNavVectorEnv(str(tmp_path / "ok.yaml"), num_envs=64, seed=0)
    env.reset()
    sim = env.core.sim
    assert np.all(np.hypot(*(sim.pose[:, :2] - sim.goal).T) >= 2.3)


@pytest.mark.parametrize(
    ("episode", "field", "needle"),
    [
        ("start_regions: [[10, 10, 11, 11]]", "episode.start_regions[0]", "outside the map"),
        ("start_regions: [[-0.2, -0.2, 0.2, 0.2]]", "episode.start_regions", "inside or against"),
        ("goal_regions: [[1.2, 1.2, 1.8, 1.8]]", "episode.goal_regions", "enclosed"),
    ],
)
def test_bad_regions_name_the_field(tmp_path, episode, field, needle):
    box = "    - {type: rectangle, center: [0, 0], size: [0.6, 0.6]}\n"  # a block in the middle
    text = ROOM + box + f"episode: {{{episode}}}\n"
    if "enclosed" in needle:  # a walled-off room in the corner: free inside, not reachable
        text = (
            ROOM
            + (
                "    - {type: segment, start: [0.9, 0.9], end: [2, 0.9], thickness: 0.1}\n"
                "    - {type: segment, start: [0.9, 0.9], end: [0.9, 2], thickness: 0.1}\n"
            )
            + f"episode: {{{episode}}}\n"
        )
    m = scenario_error(tmp_path, text)
    assert f": {field}: " in m and needle in m


def test_fully_occupied_maps(tmp_path):
    m = scenario_error(
        tmp_path,
        "map: {resolution: 0.1, bounds: [0, 0, 2, 2], shapes: [{type: rectangle, center: [1, 1], "
        "size: [3, 3]}]}\n",
    )
    assert ": map: " in m and "no free space" in m
    # A white map (free) read with negate: 1 is all occupied: the message names negate.
    from PIL import Image

    Image.fromarray(np.full((20, 20), 254, np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\nnegate: 1\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: negate: no pixel of m\.pgm is free"):
        load_scenario(str(tmp_path / "m.yaml"))


def test_map_server_unknown_keys_and_modes(tmp_path):
    from PIL import Image

    # Column values: 0 (occupied), 10 (raw: 10 % occupied), 150 (raw: not an occupancy), 254.
    img = np.tile(np.array([0, 10, 150, 254], np.uint8), (3, 1))
    Image.fromarray(img).save(tmp_path / "m.pgm")
    y = tmp_path / "m.yaml"
    y.write_text("image: m.pgm\nresolution: 0.1\nfree_thresh: 0.196\nresolutoin: 1\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: resolutoin: unknown field"):
        load_map_server(y)
    y.write_text("image: m.pgm\nresolution: 0.1\nmode: bogus\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: mode: use one of trinary, scale, raw"):
        load_map_server(y)
    # trinary: p = (255 - v) / 255 -> 1.0, 0.96, 0.41, 0.004: only 254 is free.
    y.write_text("image: m.pgm\nresolution: 0.1\n")
    assert load_map_server(y).occupied[0].tolist() == [True, True, True, False]
    # raw: p = v / 100 -> 0, 0.1, unknown, unknown: 0 and 10 are free.
    y.write_text("image: m.pgm\nresolution: 0.1\nmode: raw\n")
    assert load_map_server(y).occupied[0].tolist() == [False, False, True, True]
    s = tmp_path / "s.yaml"
    s.write_text("map: {map_server: m.yaml, resolution: 0.05}\n")
    with pytest.raises(ConfigError, match=r"s\.yaml: map\.resolution: unknown beside map_server"):
        load_scenario(str(s))


# -- command line --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "env1-static", "--seed", "-1", "--steps", "64"],
        ["eval", "env1-static", "goal-seeker", "--seed", "-1", "--episodes", "2"],
        ["render", "env1-static", "goal-seeker", "--seed", "-1", "--out", "x.png"],
        ["eval", "env1-static", "goal-seeker", "--episodes", "0"],
        ["eval", "env1-static", "goal-seeker", "--episodes", "-3"],
        ["eval", "env1-static", "goal-seeker", "--workers", "0"],
        ["train", "env1-static", "--steps", "abc"],
    ],
)
def test_bad_numbers_refused_by_the_parser(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    err = cli_error(capsys, argv)
    assert "argument --" in err
    assert list(tmp_path.iterdir()) == []  # nothing written: no stub run directory


def test_output_places_checked_before_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    cases = [
        (
            ["render", "env1-static", "goal-seeker", "--out", str(afile / "e.gif")],
            "not a directory",
        ),
        (["render", "env1-static", "goal-seeker", "--out", str(tmp_path)], "--out"),
        (["train", "env1-static", "--steps", "64", "--out", str(afile)], "not a directory"),
        (["eval", "env1-static", "goal-seeker", "--report", str(tmp_path)], "is a directory"),
        (["reproduce", "--profile", "smoke", "--out", str(afile)], "not a directory"),
    ]
    if not _writable(Path("/sys")):
        cases.append(
            (
                ["render", "env1-static", "goal-seeker", "--out", "/sys/deconav-e.gif"],
                "cannot write",
            )
        )
    for argv, needle in cases:
        t0 = time.perf_counter()
        assert needle in cli_error(capsys, argv)
        assert time.perf_counter() - t0 < 2.0  # refused before any episode ran


def _writable(place: Path) -> bool:
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=place):
            return True
    except OSError:
        return False


def test_controller_and_shield_option_messages(tmp_path, capsys):
    err = cli_error(
        capsys, ["eval", "env1-static", str(tmp_path / "runs/nothing"), "--episodes", "1"]
    )
    assert "no such model file or run directory" in err
    err = cli_error(capsys, ["eval", "env1-static", str(tmp_path), "--episodes", "1"])
    assert "no model.pt in this directory" in err
    err = cli_error(capsys, ["eval", "env1-static", str(MODEL), "--shield-option", "horizon=abc"])
    assert "--shield-option horizon='abc'" in err
    err = cli_error(capsys, ["eval", "env1-static", str(MODEL), "--shield-option", "radius=3"])
    assert "--shield-option radius: unknown" in err


@pytest.mark.parametrize(
    ("corrupt", "needle"),
    [
        (lambda d: d.pop("model"), "model: missing"),
        (lambda d: d.__setitem__("config", [1, 2]), "config: expected a mapping"),
        (lambda d: d.__setitem__("obs_dim", -4), "obs_dim: expected a positive size"),
        (lambda d: next(iter(d["model"].values())).fill_(float("nan")), "NaN or infinite"),
        (lambda d: d.__setitem__("format", "other/1"), "format: expected"),
    ],
)
def test_bad_model_files_are_one_line(tmp_path, capsys, corrupt, needle):
    saved = torch.load(MODEL, weights_only=True)
    corrupt(saved)
    path = tmp_path / "m.pt"
    torch.save(saved, path)
    err = cli_error(capsys, ["eval", "env1-static", str(path), "--episodes", "2"])
    assert "m.pt" in err and needle in err


def test_truncated_model_file(tmp_path, capsys):
    path = tmp_path / "m.pt"
    path.write_bytes(MODEL.read_bytes()[:1000])
    err = cli_error(capsys, ["render", "env1-static", str(path), "--out", str(tmp_path / "a.png")])
    assert "m.pt: not a readable model file" in err


def test_a_good_model_still_evaluates(tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(MODEL.parent, run)
    assert main(["eval", "env1-static", str(run), "--episodes", "2"]) == 0
    assert "2 episodes" in capsys.readouterr().out


# -- Gymnasium API -------------------------------------------------------------------------------


def test_discrete_actions_must_be_whole_numbers():
    env = DecoNavEnv("env1-static")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 3.7: discrete actions are whole numbers"):
        env.step(3.7)
    for ok in (3, np.int64(3), 3.0, np.array(3), np.array([3])):
        env.step(ok)
    with pytest.raises(ValueError, match="shape"):
        env.step([1, 2])


def test_vector_env_action_shapes():
    cont = DecoNavVectorEnv("env1-static", num_envs=4, seed=0, action_type="continuous")
    cont.reset()
    with pytest.raises(ValueError, match=r"expected shape \(4, 2\).*got shape \(8,\)"):
        cont.step(np.zeros(8))
    cont.step(np.zeros((4, 2)))
    disc = DecoNavVectorEnv("env1-static", num_envs=4, seed=0)
    disc.reset()
    with pytest.raises(ValueError, match=r"expected shape \(4,\).*got shape \(4, 1\)"):
        disc.step(np.zeros((4, 1), dtype=np.int64))
    with pytest.raises(ValueError, match="whole numbers"):
        disc.step(np.array([0, 1, 2.5, 3]))
    disc.step(np.array([0, 1, 2, 3]))


# -- found by tests/test_fuzz_inputs.py ----------------------------------------------------------


def test_file_names_with_nul_bytes(tmp_path):
    (tmp_path / "m.yaml").write_text('image: "m\\0.pgm"\nresolution: 0.05\n')
    with pytest.raises(ConfigError, match=r"m\.yaml: image: expected a file name"):
        load_map_server(tmp_path / "m.yaml")
    m = scenario_error(tmp_path, 'map: {map_server: "a\\0b.yaml"}\n')
    assert "map.map_server: expected a file name" in m
    m = scenario_error(tmp_path, 'extends: "env1\\0static"\n')
    assert "extends: expected a file name" in m


def test_shapes_and_routes_far_off_the_map(tmp_path, recwarn):
    far = "    - {type: circle, center: [1e300, -1e300], radius: 1e299}\n"
    (tmp_path / "ok.yaml").write_text(ROOM + far)
    assert load_scenario(str(tmp_path / "ok.yaml")).world.grid.occupied.sum() > 0
    route = "moving_obstacles: [{motion: patrol, waypoints: [[0, 0], [1e300, 1e300]]}]\n"
    assert "waypoints[0]" in scenario_error(tmp_path, ROOM + route)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_teacher_options_checked(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["imitate", "env1-static", "--teacher", "predictive", "--teacher-option", "beam=abc"]
    assert "--teacher-option beam='abc': expected a whole number" in cli_error(capsys, argv)
    argv = ["imitate", "env1-static", "--teacher", "astar", "--teacher-option", "beam=5"]
    assert "--teacher-option beam: unknown; known: none" in cli_error(capsys, argv)
    assert list(tmp_path.iterdir()) == []


def test_costly_polygons_refused_before_rasterising(tmp_path):
    th = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    points = [[round(5 + 4 * float(np.cos(t)), 4), round(5 + 4 * float(np.sin(t)), 4)] for t in th]
    text = f"map: {{resolution: 0.01, bounds: [0, 0, 10, 10], shapes: [{{type: polygon, points: {points}}}]}}\n"
    t0 = time.perf_counter()
    m = scenario_error(tmp_path, text)
    assert "map.shapes[0].points" in m and "split the polygon" in m
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize(
    ("reward", "field"),
    [
        ("{c_progress: .inf}", "reward.c_progress"),
        ("{gamma: 5}", "reward.gamma"),
        ("{goal_reward: .nan}", "reward.goal_reward"),
        ("{geodesic_resolution: -1}", "reward.geodesic_resolution"),
    ],
)
def test_reward_values_checked(tmp_path, reward, field):
    assert f": {field}: " in scenario_error(tmp_path, ROOM + f"reward: {reward}\n")


def test_geodesic_resolution_limited(tmp_path, capsys):
    (tmp_path / "g.yaml").write_text(
        ROOM + "reward: {progress_metric: geodesic, geodesic_resolution: 1e-6}\n"
    )
    err = cli_error(capsys, ["eval", str(tmp_path / "g.yaml"), "goal-seeker", "--episodes", "1"])
    assert "geodesic_resolution" in err and "limit" in err


# -- training configs (the trainer's side of the same guards) --------------------------------------


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "num_envs=.inf"], "num_envs: expected a finite number"),
        (["--set", "lr=.nan"], "lr: expected a finite number"),
        (["--config", "{tmp}"], "is a directory"),
        (["--config", "{tmp}/list.yaml"], "expected a mapping"),
        (["--config", "{tmp}/deep.yaml"], "nested too deeply"),
        (["--set", "lr=1e-3", "--set", "init_model={tmp}/nomodel.pt"], "model: missing"),
    ],
)
def test_bad_training_configs_are_one_line(tmp_path, capsys, argv, needle):
    (tmp_path / "list.yaml").write_text("- lr: 0.001\n")
    (tmp_path / "deep.yaml").write_text("[" * 10000)
    saved = torch.load(MODEL, weights_only=True)
    saved.pop("model")
    torch.save(saved, tmp_path / "nomodel.pt")
    out = tmp_path / "run"
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    err = cli_error(capsys, ["train", "env1-static", "--steps", "64", "--out", str(out), *args])
    assert needle in err, err
    assert not out.exists(), "a refused start leaves no run directory"
