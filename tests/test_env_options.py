"""One set of environment options, nested in every trainer's config, and the layout it gives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from deconav.agents.config import from_dict, train_config
from deconav.agents.ddpg_config import ddpg_config
from deconav.agents.settings import TrainingEnv, read_yaml
from deconav.envs.core import NavCore
from deconav.envs.nav_env import DecoNavEnv
from deconav.envs.options import EnvOptions, ObservationLayout
from deconav.envs.vector_env import DecoNavVectorEnv
from deconav.errors import ConfigError

OPTIONS = {"beams": 36, "map_pose": True, "obstacle_tracks": 2, "action_lookahead": 4}


def test_flat_nested_and_dotted_keys_give_the_same_config(tmp_path):
    flat = train_config("ppo-s", overrides=OPTIONS)
    nested = train_config("ppo-s", overrides={"env": OPTIONS})
    dotted = train_config("ppo-s", overrides={f"env.{k}": v for k, v in OPTIONS.items()})
    assert flat == nested == dotted
    assert (flat.env.beams, flat.env.map_pose, flat.env.action_lookahead) == (36, True, 4)
    # A config written by a run (nested) reads back as the same config.
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(flat.to_dict()))
    assert from_dict(read_yaml(path), path) == flat


def test_a_flat_config_of_a_model_before_the_nesting_loads(tmp_path):
    """What models/*/config.yaml hold: every env option at the top level, some missing."""
    old = {"algo": "ppo-sca", "num_envs": 32, "reward": "default", "reward_options": {},
           "action_type": "discrete", "frame_stack": 1, "beams": None, "path_hint": False,
           "lidar_scale": "linear", "obstacle_tracks": 3, "action_lookahead": 10,
           "lookahead_switch": False, "lookahead_turnback": True}  # fmt: skip
    cfg = from_dict(old, "old.yaml")
    assert cfg.env == TrainingEnv(obstacle_tracks=3, action_lookahead=10, lookahead_turnback=True)


def test_every_trainer_has_every_environment_option():
    """DDPG lacked map_pose and action_lookahead: the options are now one nested type."""
    names = {f.name for f in dataclasses.fields(EnvOptions)}
    for cfg in (train_config("ppo-s"), ddpg_config()):
        assert names <= {f.name for f in dataclasses.fields(cfg.env)}
    assert ddpg_config(overrides={"map_pose": True}).env.map_pose
    assert ddpg_config().env.action_type == "continuous"
    with pytest.raises(ConfigError, match="env.action_lookahead: needs discrete actions"):
        ddpg_config(overrides={"action_lookahead": 3})


@pytest.mark.parametrize(
    "values, field",
    [
        ({"beams": 0}, "env.beams"),
        ({"lidar_scale": "cubic"}, "env.lidar_scale"),
        ({"env": {"frame_stack": 0}}, "env.frame_stack"),
        ({"env.no_such_option": 1}, "env.no_such_option"),
        ({"env": [1, 2]}, "env"),
        ({"lookahead_reflect": True}, "env.lookahead_reflect"),
        ({"lookahead_scan": True}, "env.lookahead_scan"),
    ],
)
def test_bad_options_name_the_field(values, field):
    with pytest.raises(ConfigError) as err:
        train_config("ppo-s", overrides=values)
    assert err.value.field == field


def test_the_layout_names_what_the_env_puts_where():
    """Every part is checked against the simulator's own state, not the env's arithmetic."""
    opts = {"path_hint": True, "map_pose": True, "obstacle_tracks": 2, "action_lookahead": 3,
            "lookahead_turnback": True, "frame_stack": 2}  # fmt: skip
    core = NavCore("env1-dynamic", 3, seed=[1, 2, 3], **opts)
    core.reset()
    layout = core.layout
    beams = core.world.lidar.beams
    sizes = {name: p.size for name, p in layout.parts.items()}
    assert sizes == {"lidar": beams, "goal_distance": 1, "heading_error": 1, "v": 1, "w": 1,
                     "previous_v": 1, "previous_w": 1, "path_hint": 1, "map_pose": 4,
                     "obstacle_tracks": 10, "action_lookahead": 30}  # fmt: skip
    assert layout.frame_dim == beams + 6 + 1 + 4 + 10 + 30 == core.frame_dim
    assert layout.obs_dim == 2 * layout.frame_dim == core.obs_dim
    frame = core.obs[:, layout.frame_dim :]  # the latest of the two frames
    s = core.sim
    assert np.allclose(frame[:, layout["lidar"]], s.ranges / core.world.lidar.range_max)
    assert np.allclose(frame[:, layout["heading_error"]][:, 0], s.heading_err / math.pi)
    pose = frame[:, layout["map_pose"]]
    assert np.allclose(pose[:, 2], np.cos(s.pose[:, 2]), atol=1e-6)
    assert np.allclose(pose[:, 3], np.sin(s.pose[:, 2]), atol=1e-6)
    lookahead = frame[:, layout["action_lookahead"]]
    assert ((lookahead >= 0) & (lookahead <= 1)).all()
    low = core.single_observation_space.low[: layout.frame_dim]
    assert (low[layout["map_pose"]] == -1).all() and (low[layout["lidar"]] == 0).all()
    assert list(low[layout["obstacle_tracks"]][:5]) == [0, -1, -1, -1, -1]


def test_the_layout_of_an_option_set_is_the_same_everywhere():
    options = EnvOptions(obstacle_tracks=1, action_lookahead=2)
    layout = ObservationLayout(options, 24)
    expected = ObservationLayout(EnvOptions(**OPTIONS), 36).obs_dim
    for env in (
        DecoNavEnv("env1-dynamic", **OPTIONS),
        DecoNavVectorEnv("env1-dynamic", 2, **OPTIONS),
    ):
        assert env.observation_space.shape[-1] == expected
    assert layout.frame_dim == 24 + 6 + 5 + 15  # one survival value per action
    assert "obstacle_tracks" in layout.table() and "map_pose" not in layout.table()


def test_the_env_docstring_names_every_option():
    """The documented observation and options cannot drift from EnvOptions again."""
    for f in dataclasses.fields(EnvOptions):
        assert f"``{f.name}``" in DecoNavEnv.__doc__, f.name


def test_the_training_doc_prints_the_layout_the_code_gives():
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "training.md").read_text()
    options = EnvOptions(map_pose=True, obstacle_tracks=2, action_lookahead=10)
    table = ObservationLayout(options, 24).table()
    assert "".join(f"  {line}\n" for line in table.splitlines()) in doc
