"""A safety shield for a learned policy: take its favourite action that has a future.

    policy logits --> actions, most preferred first
    tracked discs --(constant velocity, ``horizon`` steps)--> predicted discs
    every first action --(space-time search, :func:`first_action_costs`)--> survives or not
    --> the most preferred action after which some sequence stays clear of the map and of the
        predicted discs for the whole horizon (or reaches the goal); if none does, the one that
        collides last

Shielding (Alshiekh et al., "Safe reinforcement learning via shielding", AAAI 2018) leaves the
driving to the policy and only vetoes actions a model says are fatal. Here the model is the
predictive controller's (:mod:`deconav.planners.spacetime`): the static map and a tracker's
positions and velocities of the moving obstacles within lidar range, nothing about their future.
So a shielded policy is a map-based method, as A* and the predictive controller are; the policy
alone sees only its observation. The shield never steers toward the goal itself: when the
policy's choice is safe it is taken unchanged, and ``overrides`` counts the steps where it was
not.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from deconav.envs.core import NavCore
from deconav.planners.spacetime import DIED, PredictiveController


class ScoredPolicy(Protocol):
    """A controller that scores every discrete action (e.g. ``PolicyController``: its logits)."""

    name: str

    def reset(self, info: dict[str, Any]) -> None: ...

    def action_scores(self, obs: np.ndarray) -> np.ndarray: ...


class ShieldedController:
    """A policy whose action is replaced by its best-scored safe action when a search predicts a
    collision (see the module docstring).

    Args:
        core: the env's NavCore (map, robot, tracked discs); discrete actions only.
        policy: scores the actions from the observation (higher is preferred).
        horizon: steps predicted and searched (10 = 2 s at the scenarios' 0.2 s period).
        beam: most poses kept per search step, shared among the first actions.
        growth: metres added to each predicted disc's radius per step ahead.
        margin: metres of berth beyond the collision distance, dropped for a step in which no
            action keeps it (as :class:`PredictiveController`).
    """

    def __init__(
        self,
        core: NavCore,
        policy: ScoredPolicy,
        horizon: int = 10,
        beam: int = 300,
        growth: float = 0.01,
        margin: float = 0.0,
    ):
        self.policy = policy
        self.name = f"shielded {policy.name}"
        self._predictor = PredictiveController(core, horizon, beam, growth, margin)
        self.overrides = 0
        """Steps (since construction) in which the policy's first choice was vetoed."""
        self.steps = 0
        """Steps taken since construction."""

    def reset(self, info: dict[str, Any]) -> None:
        self.policy.reset(info)
        self._predictor.reset(info)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> int:
        scores = np.asarray(self.policy.action_scores(obs), dtype=float)
        preferred = np.argsort(-scores, kind="stable")
        cost = self._predictor.action_costs(obs, info)
        safe = cost[preferred] < DIED
        choice = int(preferred[np.argmax(safe)]) if safe.any() else int(np.argmin(cost))
        self.steps += 1
        self.overrides += choice != int(preferred[0])
        return choice
