"""``deconav export``: the ONNX graph gives torch's scores and actions, carries the observation's
layout in its metadata, runs the navigator without torch, and refuses bad models."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from deconav.cli import main
from deconav.deploy.backends import META_OBSERVATION, OnnxPolicy, TorchPolicy
from deconav.deploy.export import compare, export_onnx
from deconav.deploy.navigator import Navigator
from deconav.deploy.simfeed import sim_obstacles, sim_odometry, sim_scan
from deconav.envs.core import NavCore


def _observations(scenario: str, options: dict, n: int, seed: int = 0) -> np.ndarray:
    """Half drawn uniformly from the observation box, half from simulated driving."""
    core = NavCore(scenario, 50, seed=seed, **options)
    rng = np.random.default_rng(seed)
    box = core.single_observation_space
    rows = [rng.uniform(box.low, box.high, (n // 2, len(box.low)))]
    core.reset()
    while sum(len(r) for r in rows) < n:
        rows.append(core.obs.copy())
        core.step(np.stack([core.single_action_space.sample() for _ in range(50)]))
    return np.concatenate(rows)[:n].astype(np.float32)


@pytest.mark.parametrize(
    "model",
    [
        "models/env1-static/ppo-sa",
        "models/env2-dynamic/ppo-sca-lookahead",
        "models/env1-static/ddpg",
    ],
)
def test_graph_equals_torch_on_10000_observations(model, tmp_path):
    out = tmp_path / "policy.onnx"
    meta = export_onnx(model, out)
    onnx.checker.check_model(onnx.load(str(out)), full_check=True)
    obs = _observations(meta["scenario"], meta["env_options"], 10_000)
    result = compare(model, out, obs)
    assert result["max_score_diff"] <= 1e-5
    assert result["action_mismatches"] == 0


def test_metadata_round_trips(tmp_path):
    model = "models/env2-dynamic/ppo-sca-lookahead"
    out = tmp_path / "policy.onnx"
    meta = export_onnx(model, out)
    props = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert json.loads(props[META_OBSERVATION]) == json.loads(json.dumps(meta))
    policy, ref = OnnxPolicy(out), TorchPolicy(model)
    assert policy.env_options() == ref.env_options() and policy.scenario == ref.scenario
    layout = meta["layout"]
    assert layout["lidar"] == [0, 72] and layout["path_hint"] == [78, 79]
    assert layout["obstacle_tracks"] == [79, 94] and layout["action_lookahead"] == [94, 124]
    assert meta["obs_dim"] == 124 and len(meta["action_table"]) == 15


def test_onnx_navigator_commands_equal_torch_and_need_no_torch(tmp_path):
    model = "models/env1-dynamic/ppo-sca-lookahead"
    out = tmp_path / "policy.onnx"
    export_onnx(model, out)
    navs = [Navigator(model), Navigator(str(out))]
    core = NavCore("env1-dynamic", 8, seed=0, **navs[0].policy.env_options())
    core.reset()
    for _ in range(30):
        for i in range(8):
            msgs = (sim_scan(core, i), sim_odometry(core, i), core.sim.goal[i])
            cmds = [n.command(*msgs, obstacles=sim_obstacles(core, i)) for n in navs]
            assert cmds[0] == cmds[1]
        core.step(np.full(8, 7))
    code = (
        "import sys, numpy as np, math\n"
        "from deconav.deploy.navigator import Navigator, Odometry, LaserScan\n"
        f"nav = Navigator({str(out)!r})\n"
        "scan = LaserScan(np.full(360, np.inf), 0.0, math.pi / 180, 0.12, 3.5)\n"
        "print(nav.command(scan, Odometry(0.0, 0.0, 0.0), (1.5, 0.5), obstacles=np.zeros((0, 5))))\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_corrupt_or_mismatched_model_is_one_line_and_exit_2(tmp_path, capsys):
    good = "models/env1-static/ppo-s/model.pt"
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(Path(good).read_bytes()[:3000])
    saved = torch.load(good, weights_only=True)
    saved["obs_dim"] = 31  # the weights read 30 values
    mismatched = tmp_path / "mismatched.pt"
    torch.save(saved, mismatched)
    for path, words in ((corrupt, "not a readable checkpoint"), (mismatched, "does not match")):
        assert main(["export", str(path), "--out", str(tmp_path / "p.onnx")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(path) in err and words in err
    assert main(["export", good, "--out", str(tmp_path / "p.txt")]) == 2
    assert "--out must end in .onnx" in capsys.readouterr().err
    bad_onnx = tmp_path / "bad.onnx"
    bad_onnx.write_bytes(b"not a graph")
    with pytest.raises(Exception, match="not a readable ONNX model"):
        OnnxPolicy(bad_onnx)
