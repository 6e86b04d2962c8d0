"""The policy a navigator runs: a deconav model file on torch, or an exported ONNX graph on
onnxruntime (no torch imported).

Both give the same things: the env options the model was trained with (its observation layout),
the scenario it was trained on (its scales and map), and greedy actions for one observation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from deconav.errors import DecoNavError

#: ``metadata_props`` keys of an exported graph (:mod:`deconav.deploy.export`).
META_FORMAT = "deconav_format"
META_OBSERVATION = "deconav_observation"
ONNX_FORMAT = "deconav-onnx-policy/1"


class Policy(Protocol):
    """What the navigator needs from a model."""

    path: Path
    scenario: str
    obs_dim: int
    discrete: bool

    def env_options(self) -> dict[str, Any]: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class TorchPolicy:
    """A deconav model file or run directory (PPO family or DDPG), greedy, on torch."""

    def __init__(self, path: str | Path):
        from deconav.agents.policy import load_policy  # torch: only for this backend

        self.controller = load_policy(path)
        self.path = self.controller.path
        self.scenario = self.controller.scenario
        self.obs_dim = self.controller.obs_dim
        self.discrete = getattr(getattr(self.controller, "agent", None), "discrete", False)

    def env_options(self) -> dict[str, Any]:
        return self.controller.env_options()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The greedy action for one ``(obs_dim,)`` observation: an index or ``(2,)``."""
        return self.controller.act_batch(obs[None])[0]


class OnnxPolicy:
    """An exported graph (``deconav export``) on onnxruntime, one thread."""

    def __init__(self, path: str | Path):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise DecoNavError(f"{self.path}: no such ONNX file")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(self.path), opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own types for foreign files
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise DecoNavError(f"{self.path}: not a readable ONNX model ({first[:120]})") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get(META_FORMAT) != ONNX_FORMAT:
            raise DecoNavError(
                f"{self.path}: metadata {META_FORMAT}: expected {ONNX_FORMAT!r}, "
                f"found {meta.get(META_FORMAT)!r} (not exported by deconav export?)"
            )
        try:
            self.meta = json.loads(meta[META_OBSERVATION])
        except (KeyError, json.JSONDecodeError) as exc:
            raise DecoNavError(
                f"{self.path}: metadata {META_OBSERVATION}: unreadable ({exc})"
            ) from None
        self.scenario = self.meta["scenario"]
        self.obs_dim = int(self.meta["obs_dim"])
        self.discrete = self.meta["action_type"] == "discrete"
        self._input = self.session.get_inputs()[0].name

    def env_options(self) -> dict[str, Any]:
        # JSON has no tuples: the velocity levels come back as lists.
        options = self.meta["env_options"]
        return {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}

    def act(self, obs: np.ndarray) -> np.ndarray:
        scores, action = self.session.run(None, {self._input: obs[None].astype(np.float32)})
        return action[0]


def load_backend(path: str | Path, backend: str = "auto") -> Policy:
    """The policy of ``path``: ``onnx`` for an exported graph, ``torch`` for a model file or run
    directory; ``auto`` picks by the ``.onnx`` suffix."""
    if backend == "auto":
        backend = "onnx" if str(path).endswith(".onnx") else "torch"
    if backend == "onnx":
        return OnnxPolicy(path)
    if backend == "torch":
        return TorchPolicy(path)
    raise DecoNavError(f"backend {backend!r}: use 'auto', 'torch' or 'onnx'")
