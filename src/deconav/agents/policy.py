"""A trained model (PPO family or DDPG): its file, its evaluation, and as a
:class:`~deconav.planners.base.Controller`.

:func:`save_model` writes a PPO-family policy, :func:`evaluate` runs one on seeded episodes
(every trainer's periodic evaluation). :func:`load_policy` reads a model file's format tag and
builds the matching controller: :class:`PolicyController` for the PPO family,
:class:`DDPGController` for DDPG."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from deconav.agents import checkpoint as ckpt
from deconav.agents.config import PPOConfig, from_dict
from deconav.agents.cpu import configure_small_networks
from deconav.agents.ddpg_config import from_dict as ddpg_from_dict
from deconav.agents.files import model_path
from deconav.agents.networks import ActorCritic, sb3_actor
from deconav.envs.episodes import EpisodeBatch, run_seeded_episodes
from deconav.envs.scenario import Scenario
from deconav.errors import DecoNavError


def save_model(
    agent: ActorCritic,
    cfg: PPOConfig,
    scenario: str,
    obs_dim: int,
    num_actions: int,
    path: Path,
    extra: dict | None = None,
) -> None:
    """The policy alone, for evaluation, rendering and export (``extra``: plain values)."""
    ckpt.save_atomic(
        {
            "format": ckpt.MODEL_FORMAT,
            "scenario": scenario,
            "config": cfg.to_dict(),
            "obs_dim": obs_dim,
            "num_actions": num_actions,
            "model": agent.state_dict(),
            **(extra or {}),
        },
        path,
    )


def evaluate(
    agent: ActorCritic, scenario: Scenario, cfg: PPOConfig, seeds, greedy: bool = True
) -> EpisodeBatch:
    """Run the policy (greedy by default) on one seeded episode per seed."""

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            head, _, _ = agent.policy(torch.from_numpy(obs))
            a = agent.greedy(head) if greedy else agent.sample(head)[0]
        return a.numpy()

    return run_seeded_episodes(scenario, act, seeds, **cfg.env.kwargs())


class PolicyController:
    """Drives the robot with a trained policy; greedy (argmax or mean) actions by default.

    The policy sees only observations (lidar and robot state), never the map.

    Args:
        path: a run directory (its ``model.pt``) or a model file.
        deterministic: greedy actions; False samples from the policy.
        seed: seeds the sampling when ``deterministic`` is False.
    """

    def __init__(self, path: str | Path, deterministic: bool = True, seed: int = 0):
        configure_small_networks()
        self.path = model_path(path)
        saved = ckpt.load(self.path, ckpt.MODEL_FORMAT)
        self.config: PPOConfig = from_dict(saved["config"], self.path)
        self.scenario: str = saved["scenario"]
        self.obs_dim = int(saved["obs_dim"])
        self.name = f"{self.config.algo} ({self.path})"
        self.agent = ActorCritic(self.obs_dim, int(saved["num_actions"]), self.config)
        try:
            self.agent.load_state_dict(saved["model"])
        except RuntimeError as exc:
            first = str(exc).splitlines()[0]
            raise DecoNavError(f"{self.path}: model: does not match its config ({first})") from None
        self.agent.eval()
        self.deterministic = deterministic
        self._gen = torch.Generator().manual_seed(seed)

    def env_options(self) -> dict[str, Any]:
        """Env keyword arguments the model was trained with (reward, actions, frames, beams)."""
        return self.config.env.kwargs()

    def check_env(self, obs_dim: int, source: str) -> None:
        """Refuse an environment whose observations the model cannot read."""
        if obs_dim != self.obs_dim:
            raise DecoNavError(
                f"{self.path}: obs_dim: the model reads {self.obs_dim} values per observation, "
                f"{source} gives {obs_dim} (other beams or frame_stack?)"
            )

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions for a ``(n, obs_dim)`` batch."""
        with torch.no_grad():
            head, _, _ = self.agent.policy(torch.as_tensor(obs, dtype=torch.float32))
            if self.deterministic:
                a = self.agent.greedy(head)
            else:
                a = self.agent.sample(head, self._gen)[0]
        return a.numpy()

    def action_scores(self, obs: np.ndarray) -> np.ndarray:
        """The policy's logits for one observation, ``(num_actions,)``: its ranking of the
        discrete actions (a safety shield takes the best-ranked safe one)."""
        if not self.agent.discrete:
            raise DecoNavError(f"{self.path}: action scores need a discrete-action policy")
        with torch.no_grad():
            head, _, _ = self.agent.policy(
                torch.as_tensor(np.asarray(obs)[None], dtype=torch.float32)
            )
        return head[0].numpy()

    def reset(self, info: dict[str, Any]) -> None:
        """Nothing to reset: the policy is memoryless (stacked frames come in ``obs``)."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        return self.act_batch(np.asarray(obs)[None])[0]


def model_format(path: str | Path) -> str | None:
    """The ``format`` tag of a model file or run directory (None if unreadable: the controller
    then reports why)."""
    try:
        saved = torch.load(model_path(path), map_location="cpu", weights_only=True)
    except Exception:
        return None
    return saved.get("format") if isinstance(saved, dict) else None


def load_policy(path: str | Path, deterministic: bool = True, seed: int = 0):
    """The controller of a model file or run directory, PPO family or DDPG by its format tag."""
    if model_format(path) == ckpt.DDPG_MODEL_FORMAT:
        return DDPGController(path, deterministic, seed)
    return PolicyController(path, deterministic, seed)


class DDPGController:
    """Drives the robot with a DDPG actor trained by :mod:`deconav.agents.ddpg`.

    The actor is rebuilt as SB3 builds it (MLP, tanh output in the [-1, 1] action box) from the
    saved state dict; SB3 is not needed to run it. Actions are the actor's output
    (deterministic); ``deterministic=False`` adds the run's Gaussian exploration noise.

    Args:
        path: a run directory (its ``model.pt``) or a model file.
        deterministic: the actor's action; False adds N(0, noise_sigma) noise, clipped.
        seed: seeds the noise when ``deterministic`` is False.
    """

    def __init__(self, path: str | Path, deterministic: bool = True, seed: int = 0):
        configure_small_networks()
        self.path = model_path(path)
        saved = ckpt.load(self.path, ckpt.DDPG_MODEL_FORMAT)
        self.config = ddpg_from_dict(saved["config"], self.path)
        self.scenario: str = saved["scenario"]
        self.obs_dim = int(saved["obs_dim"])
        self.name = f"ddpg ({self.path})"
        self.actor = sb3_actor(
            self.obs_dim, int(saved["action_dim"]), self.config.hidden_sizes, self.config.activation
        )
        try:
            self.actor.load_state_dict(saved["model"])
        except RuntimeError as exc:
            first = str(exc).splitlines()[0]
            raise DecoNavError(f"{self.path}: model: does not match its config ({first})") from None
        # Acting in float64 and rounding to 1e-6 of the action range makes an action independent
        # of the batch it is computed in (float32 matrix products of 1 and 200 rows differ in the
        # last bits, which long continuous-action episodes grow into other trajectories), so a
        # navigator's one-row command is deconav eval's action exactly.
        self.actor.eval().double()
        self.deterministic = deterministic
        self._rng = np.random.default_rng(seed)

    def env_options(self) -> dict[str, Any]:
        """Env keyword arguments the model was trained with (continuous actions, reward, ...)."""
        return self.config.env.kwargs()

    check_env = PolicyController.check_env

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1]^2 for a ``(n, obs_dim)`` batch."""
        with torch.no_grad():
            a = self.actor(torch.as_tensor(obs, dtype=torch.float64)).numpy()
        a = np.round(a, 6).astype(np.float32)
        if not self.deterministic:
            noise = self._rng.normal(0.0, self.config.noise_sigma, a.shape)
            a = np.clip(a + noise, -1.0, 1.0).astype(np.float32)
        return a

    def reset(self, info: dict[str, Any]) -> None:
        """Nothing to reset: the policy is memoryless (stacked frames come in ``obs``)."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        return self.act_batch(np.asarray(obs)[None])[0]
