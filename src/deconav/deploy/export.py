"""``deconav export MODEL --out policy.onnx``: a trained policy as an ONNX graph.

The graph takes ``observation`` (float32, ``(n, obs_dim)``) and gives ``scores`` (the discrete
policy's logits, or the continuous policy's unclipped mean / the DDPG actor's output) and
``action`` (the greedy action: an int64 index into the action table, or ``(v, w)`` in [-1, 1]
as float32). The observation's layout and scales are in the file's ``metadata_props`` (key
``deconav_observation``, JSON; see docs/deploy.md), enough for
:class:`~deconav.deploy.navigator.Navigator` to run it on onnxruntime without torch.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from deconav.deploy.backends import META_FORMAT, META_OBSERVATION, ONNX_FORMAT
from deconav.envs.core import NavCore
from deconav.errors import DecoNavError


def observation_metadata(core: NavCore, scenario: str, env_options: dict[str, Any]) -> dict:
    """The observation's layout (slices of one frame) and scales, and the action's meaning."""
    cfg, world = core.config, core.world
    b = world.lidar.beams
    layout = {"lidar": [0, b], "goal_distance": [b, b + 1], "heading_error": [b + 1, b + 2],
              "v": [b + 2, b + 3], "w": [b + 3, b + 4], "previous_v": [b + 4, b + 5],
              "previous_w": [b + 5, b + 6]}  # fmt: skip
    if cfg.path_hint:
        layout["path_hint"] = [b + 6, b + 7]
    if cfg.map_pose:
        layout["map_pose"] = [core.pose_offset, core.pose_offset + 4]
    if cfg.obstacle_tracks:
        layout["obstacle_tracks"] = [core.track_offset, core.lookahead_offset]
    if cfg.action_lookahead:
        layout["action_lookahead"] = [core.lookahead_offset, core.frame_dim]
    return {
        "scenario": scenario,
        "obs_dim": core.obs_dim,
        "frame_dim": core.frame_dim,
        "frame_stack": cfg.frame_stack,
        "layout": layout,
        "scales": {
            "lidar": cfg.lidar_scale,
            "range_min": world.lidar.range_min,
            "range_max": world.lidar.range_max,
            "beams": b,
            "beam_angles": "b * 2 pi / beams from the heading, counter-clockwise",
            "goal_scale": core.goal_scale,
            "v_max": core.v_max,
            "w_max": core.w_max,
            "track_speed": core.track_speed,
            "map_centre": core.map_centre[0].tolist(),
            "map_half_size": core.map_half_size[0].tolist(),
        },
        "action_type": cfg.action_type,
        "action_table": None if core.action_table is None else core.action_table.tolist(),
        "dt": world.episode.dt,
        "goal_tolerance": world.episode.goal_tolerance,
        "env_options": env_options,
    }


def _graph(controller):
    """The torch module: observation -> (scores, action)."""
    import torch

    class Greedy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            # DDPG's controller acts in float64 (batch-independent); the graph in float32.
            self.net = getattr(controller, "agent", None) or copy.deepcopy(controller.actor).float()
            self.discrete = bool(getattr(self.net, "discrete", False))
            self.ddpg = not hasattr(controller, "agent")

        def forward(self, obs):
            scores = self.net(obs) if self.ddpg else self.net.policy(obs)[0]
            action = scores.argmax(-1) if self.discrete else scores.clamp(-1.0, 1.0)
            return scores, action

    return Greedy().eval()


def export_onnx(model: str | Path, out: str | Path, scenario: str | None = None) -> dict:
    """Write ``model``'s greedy policy to ``out`` as ONNX, checked with ``onnx.checker``;
    returns the metadata written."""
    import onnx
    import torch

    from deconav.deploy.backends import TorchPolicy

    out = Path(out)
    if out.suffix != ".onnx":
        raise DecoNavError(f"{out}: --out must end in .onnx")
    if not out.parent.is_dir():
        raise DecoNavError(f"{out}: --out: no such directory {out.parent}")
    policy = TorchPolicy(model)
    options = policy.env_options()
    scenario = scenario or policy.scenario
    core = NavCore(scenario, 1, seed=0, **options)
    policy.controller.check_env(core.obs_dim, scenario)
    meta = observation_metadata(core, scenario, options)
    graph = _graph(policy.controller)
    example = torch.zeros(2, core.obs_dim)
    torch.onnx.export(
        graph, (example,), str(out), input_names=["observation"],
        output_names=["scores", "action"], dynamo=False, opset_version=17,
        dynamic_axes={"observation": {0: "n"}, "scores": {0: "n"}, "action": {0: "n"}},
    )  # fmt: skip
    proto = onnx.load(str(out))
    for key, value in ((META_FORMAT, ONNX_FORMAT), (META_OBSERVATION, json.dumps(meta))):
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    proto.doc_string = f"deconav policy exported from {policy.path}"
    onnx.checker.check_model(proto, full_check=True)
    onnx.save(proto, str(out))
    return meta


def compare(
    model: str | Path, onnx_path: str | Path, obs: np.ndarray, tolerance: float = 1e-5
) -> dict:
    """Largest score difference of the graph against torch on ``obs`` ``(n, obs_dim)``, and
    the rows whose actions differ (continuous ones by more than ``tolerance``)."""
    import torch

    from deconav.deploy.backends import OnnxPolicy, TorchPolicy

    torch_policy, onnx_policy = TorchPolicy(model), OnnxPolicy(onnx_path)
    with torch.no_grad():
        t_scores, t_action = _graph(torch_policy.controller)(torch.as_tensor(obs))
    # The torch graph runs as eval's does (FastTanh outside a trace).
    o_scores, o_action = onnx_policy.session.run(None, {"observation": obs.astype(np.float32)})
    # Discrete: the same index; continuous: the same (v, w) within the scores' tolerance.
    diff = np.abs(t_action.numpy().astype(np.float64) - o_action).reshape(len(obs), -1)
    return {
        "max_score_diff": float(np.max(np.abs(t_scores.numpy() - o_scores))),
        "action_mismatches": int(np.sum(np.any(diff > tolerance, axis=1))),
    }
