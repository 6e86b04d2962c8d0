"""Drive one controller through one episode of a single environment, optionally recording it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deconav.agents.files import check_model_file, is_model, looks_like_path, missing_model_problem
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.nav_env import DecoNavEnv
from deconav.errors import DecoNavError
from deconav.planners.astar import AStarPlanner
from deconav.planners.base import Controller
from deconav.planners.follower import PlannerController
from deconav.planners.reactive import GoalSeeker
from deconav.planners.replanning import ReplanningController
from deconav.planners.shield import ShieldedController
from deconav.planners.spacetime import PredictiveController

OUTCOME_NAMES = {SUCCESS: "success", COLLISION: "collision", TIMEOUT: "timeout"}
OUTCOME_CODES = {v: k for k, v in OUTCOME_NAMES.items()}


def _astar(replan: bool, known_plan: bool):
    """A factory of A* + tracker controllers (replanning or planning once), planning on the
    known plan or on the simulator's map."""

    def make(core):
        grid = core.scenario.known_plan if known_plan else core.world.grid
        planner = AStarPlanner(grid, core.world.robot.collision_radius)
        controller = ReplanningController if replan else PlannerController
        return controller(core, planner, known_plan=known_plan)

    return make


def _ompl(algorithm: str):
    """A factory of OMPL planner + follower controllers (OMPL is imported on first use)."""

    def make(core):
        from deconav.planners.rrt import OMPLPlanner

        robot = core.world.robot
        planner = OMPLPlanner(core.world.grid, robot.collision_radius, algorithm, seed=0)
        return PlannerController(core, planner)

    return make


CONTROLLERS = {
    "goal-seeker": GoalSeeker,
    "astar": _astar(replan=False, known_plan=False),
    "astar-replan": _astar(replan=True, known_plan=False),
    "astar-known-plan": _astar(replan=False, known_plan=True),
    "astar-replan-known-plan": _astar(replan=True, known_plan=True),
    "predictive": PredictiveController,
    "rrt": _ompl("rrt"),
    "rrt-connect": _ompl("rrt-connect"),
    "rrt-star": _ompl("rrt-star"),
}
"""Controllers by name. ``astar`` and ``astar-replan`` plan on the simulator's map (on a site
scenario the true map, clutter included: an oracle of what no robot is told); the
``-known-plan`` ones plan on ``Scenario.known_plan`` (walls, columns, doors) and see clutter and
movers only through the lidar (docs/sites.md). Where the known plan is the map (every scenario
without clutter), ``astar-replan-known-plan`` drives as ``astar-replan``."""


SHIELD_OPTIONS = {"horizon": (int, 1, 1000), "beam": (int, 1, 100_000),
                  "growth": (float, 0.0, 10.0), "margin": (float, 0.0, 10.0)}  # fmt: skip
"""Keyword arguments of :class:`ShieldedController` that ``--shield-option`` may set, with
their type and range (the upper ends keep a search within minutes per episode)."""


CONTROLLER_OPTIONS = {
    "predictive": SHIELD_OPTIONS,
    "goal-seeker": {"safe_distance": (float, 0.0, 10.0)},
}
"""Keyword arguments a controller takes as ``--teacher-option`` (the others take none)."""


def check_shield_options(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` if every one is a known shield option of the right type and range, else a
    :class:`DecoNavError` naming it."""
    return _check_options(options, SHIELD_OPTIONS, "--shield-option")


def check_controller_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """The same for the keyword arguments of controller ``name`` (``--teacher-option``)."""
    return _check_options(options, CONTROLLER_OPTIONS.get(name, {}), "--teacher-option")


def _check_options(options: dict[str, Any], table: dict, flag: str) -> dict[str, Any]:
    for key, value in options.items():
        if key not in table:
            known = ", ".join(table) or "none"
            raise DecoNavError(f"{flag} {key}: unknown; known: {known}")
        kind, lo, hi = table[key]
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not number or (kind is int and value != int(value)) or not lo <= value <= hi:
            what = "a whole number" if kind is int else "a number"
            raise DecoNavError(f"{flag} {key}={value!r}: expected {what} from {lo} to {hi:,}")
        options[key] = kind(value)
    return options


def check_controller(name: str) -> None:
    """Refuse, before any work, a controller that is neither a usable model file or run
    directory nor a controller's name."""
    if is_model(name):
        check_model_file(name)
    elif name not in CONTROLLERS:
        raise DecoNavError(_unknown_controller(name))


def _unknown_controller(name: str) -> str:
    if looks_like_path(name):
        return missing_model_problem(name)
    return (
        f"{name}: unknown controller; use a run directory, a model file, or one of: "
        f"{', '.join(sorted(CONTROLLERS))}"
    )


def load_checked_policy(name: str):
    """The policy of a model file or run directory, after :func:`check_model_file`."""
    from deconav.agents.policy import load_policy  # torch: only when a policy drives

    check_model_file(name)
    return load_policy(name)


def make_controller(name: str, env: DecoNavEnv, shield: dict[str, Any] | None = None) -> Controller:
    """A controller for ``env``: a run directory or model file, or a controller name.

    ``shield`` (a dict of :data:`SHIELD_OPTIONS`, possibly empty) wraps a trained discrete-action
    policy in a :class:`ShieldedController`; None leaves it alone.
    """
    if is_model(name):
        policy = load_checked_policy(name)
        policy.check_env(env.observation_space.shape[0], str(name))
        if shield is None:
            return policy
        check_shield_options(shield)
        if not hasattr(policy, "action_scores") or env.core.action_table is None:
            raise DecoNavError(f"{name}: --shield needs a policy with discrete actions")
        return ShieldedController(env.core, policy, **shield)
    if shield is not None:
        raise DecoNavError(f"{name}: --shield wraps a trained policy, not a planner")
    if name in CONTROLLERS:
        return CONTROLLERS[name](env.core)
    raise DecoNavError(_unknown_controller(name))


def controller_env_options(name: str) -> dict[str, Any]:
    """Env options a controller needs (a trained model fixes reward, actions and frames)."""
    if not is_model(name):
        return {}
    return load_checked_policy(name).env_options()


@dataclass
class EpisodeResult:
    """What happened in one episode."""

    outcome: str
    steps: int
    episode_return: float
    path_length: float
    min_clearance: float
    start: np.ndarray
    """Start pose (x, y, theta)."""
    goal: np.ndarray
    """Goal (x, y)."""
    smoothness: float
    """Mean |w_t - w_(t-1)| per step (rad/s) of the commands, from rest."""
    trail: np.ndarray = field(repr=False)
    frames: list[np.ndarray] = field(default_factory=list, repr=False)


def run_episode(
    env: DecoNavEnv, controller: Controller, seed: int | None = None, record: bool = False
) -> EpisodeResult:
    """Run ``controller`` in ``env`` from ``reset(seed=seed)`` to the end of the episode."""
    obs, info = env.reset(seed=seed)
    start, goal = info["pose"], info["goal"]
    controller.reset(info)
    frames = [_frame(env, controller)] if record else []
    total = 0.0
    turn_change = 0.0
    min_clear = info["clearance"]
    core = env.unwrapped.core
    while True:
        w_before = float(core.prev_cmd[0, 1])
        obs, reward, terminated, truncated, info = env.step(controller.act(obs, info))
        turn_change += abs(float(core.prev_cmd[0, 1]) - w_before)
        total += reward
        min_clear = min(min_clear, info["clearance"])
        if record:
            frames.append(_frame(env, controller))
        if terminated or truncated:
            break
    return EpisodeResult(
        outcome=OUTCOME_NAMES[info["outcome"]],
        steps=info["steps"],
        episode_return=total,
        path_length=info["path_length"],
        min_clearance=min_clear,
        start=start,
        goal=goal,
        smoothness=turn_change / max(info["steps"], 1),
        trail=np.asarray(env.unwrapped._trail),
        frames=frames,
    )


def _frame(env: DecoNavEnv, controller: Controller) -> np.ndarray:
    """The env's picture with the controller's planned paths, if it plans (newest bold)."""
    from deconav.envs.render import draw_frame

    paths = list(getattr(controller, "paths", ()))
    if len(paths) > 8:  # the first plan and the latest replans
        paths = paths[:1] + paths[-7:]
    return draw_frame(env.core, 0, env.unwrapped._trail, paths=paths)


def render_episode(
    scenario: str,
    controller: str,
    out: str | Path,
    seed: int = 0,
    shield: dict[str, Any] | None = None,
    **env_options: Any,
) -> EpisodeResult:
    """Run one episode and write it as a GIF (every step) or PNG (the final picture);
    ``shield`` as in :func:`make_controller`."""
    from deconav.envs.render import save_frames
    from deconav.outputs import check_output

    out = Path(out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise DecoNavError(f"{out}: --out must end in .gif or .png")
    check_output(out, directory=False)
    check_controller(controller)
    env_options = {**controller_env_options(controller), **env_options}
    env = DecoNavEnv(scenario, render_mode="rgb_array", **env_options)
    env.load_layout(seed)  # a site scenario: the seed's own layout, before a planner reads it
    ctrl = make_controller(controller, env, shield)
    if out.suffix.lower() == ".png":
        result = run_episode(env, ctrl, seed=seed)
        result.frames = [_frame(env, ctrl)]
    else:
        result = run_episode(env, ctrl, seed=seed, record=True)
    save_frames(result.frames, out)
    return result
