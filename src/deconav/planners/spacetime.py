"""Search over time for the robot's own discrete actions, around moving discs whose path is given.

    poses at t --(every action, the simulator's unicycle step)--> poses at t + 1
        --> drop those within the collision distance of the map or a disc (at t + 1)
        --> merge poses in the same cell (5 cm, 1/32 turn), keep the ``beam`` nearest the goal
        (drivable distance) --> ... until the goal is reached or ``steps`` run out

With the discs' true future this is an oracle (``benchmarks/dynamic_oracle.py``: is an episode
solvable at all?); with a tracker's constant-velocity prediction over a short horizon, redone
every step, it is a model-predictive controller (:class:`PredictiveController`). Merging and the
beam cap can miss a solution, never invent one: a sequence it returns is collision-free against
the discs it was given.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from deconav.envs.core import NavCore
from deconav.sim.geodesic import GeodesicField

CELL = 0.05
"""Poses closer than this (m) in x and y, and in the same heading bin, are merged."""
HEADINGS = 32
"""Heading bins for merging."""


def advance(x, y, th, v, w, dt: float):
    """The simulator's exact unicycle step (an arc, or a line when w = 0), for arrays."""
    turning = np.abs(w) > 1e-9
    th2 = th + w * dt
    ws = np.where(turning, w, 1.0)
    x2 = np.where(turning, x + v / ws * (np.sin(th2) - np.sin(th)), x + v * dt * np.cos(th))
    y2 = np.where(turning, y - v / ws * (np.cos(th2) - np.cos(th)), y + v * dt * np.sin(th))
    th2 = np.where(turning, th2, th)
    return x2, y2, (th2 + math.pi) % (2 * math.pi) - math.pi


def _expand(xs, ys, ths, actions: np.ndarray, dt: float):
    """Every pose under every action: ``(parent index, action, x, y, theta)`` of the children."""
    n_act = len(actions)
    parent = np.repeat(np.arange(len(xs)), n_act)
    act = np.tile(np.arange(n_act), len(xs))
    x, y, th = advance(xs[parent], ys[parent], ths[parent], actions[act, 0], actions[act, 1], dt)
    return parent, act, x, y, th


def _collision_free(core: NavCore, x, y, discs_t, static_margin: float) -> np.ndarray:
    """Poses at least the collision distance from the map (plus ``static_margin``) and from
    the discs ``discs_t = (centres, radii)``."""
    clear = core.sim.static_clearance(x, y) - static_margin
    for (cx, cy), r in zip(*discs_t, strict=True):
        clear = np.minimum(clear, np.hypot(x - cx, y - cy) - r)
    return clear >= core.world.robot.collision_radius


def _cell_key(x, y, th) -> np.ndarray:
    """One integer per merge cell (CELL in x and y, HEADINGS bins of heading)."""
    return (
        np.floor(x / CELL).astype(np.int64) * 100_003
        + np.floor(y / CELL).astype(np.int64) * 101
        + np.floor((th + math.pi) / (2 * math.pi) * HEADINGS).astype(np.int64)
    )


@dataclass
class SearchResult:
    """What :func:`search` found."""

    actions: list[int]
    """Action indices from the start: to the goal if ``reached``, else to the best pose left."""
    reached: bool
    """The sequence ends at the goal."""
    survived: int
    """Steps the sequence stays collision-free (its length)."""


def search(
    start: tuple[float, float, float],
    goal: tuple[float, float],
    actions: np.ndarray,
    core: NavCore,
    steps: int,
    discs: Callable[[int], tuple[np.ndarray, np.ndarray]],
    goal_distance: Callable[[np.ndarray, np.ndarray], np.ndarray],
    beam: int,
    static_margin: float = 0.0,
) -> SearchResult:
    """Breadth-first search over ``steps`` steps of ``actions`` (an ``(A, 2)`` table of (v, w)).

    Args:
        start: robot pose (x, y, theta).
        goal: goal centre; reached within the scenario's goal tolerance.
        actions: the velocity command of each discrete action.
        core: the env core whose map, robot and step period are searched.
        steps: how many steps ahead to search.
        discs: ``discs(t)`` gives the centres ``(m, 2)`` and radii ``(m,)`` of the moving discs
            after step ``t`` (0-based).
        goal_distance: drivable distance to the goal at arrays of points (ranks poses).
        beam: most poses kept per step.
        static_margin: metres of clearance from the map kept beyond the collision distance.
    """
    tol, dt = core.world.episode.goal_tolerance, core.world.episode.dt
    gx, gy = goal
    xs, ys, ths = (np.array([c], dtype=np.float64) for c in start)
    history: list[tuple[np.ndarray, np.ndarray]] = []

    def trace(k: int, last: int | None) -> list[int]:
        seq = [] if last is None else [last]
        p = k
        for par, a in reversed(history):
            seq.append(int(a[p]))
            p = int(par[p])
        return seq[::-1]

    for t in range(steps):
        parent, act, x, y, th = _expand(xs, ys, ths, actions, dt)
        ok = _collision_free(core, x, y, discs(t), static_margin)
        reached = ok & (np.hypot(x - gx, y - gy) < tol)
        if reached.any():
            k = int(np.flatnonzero(reached)[0])
            seq = trace(int(parent[k]), int(act[k]))
            return SearchResult(seq, True, len(seq))
        if not ok.any():  # every move collides: the best is the longest survival so far
            if not history:
                return SearchResult([], False, 0)
            h = goal_distance(xs, ys)
            return SearchResult(trace(int(np.argmin(h)), None), False, t)
        x, y, th, parent, act = x[ok], y[ok], th[ok], parent[ok], act[ok]
        _, keep = np.unique(_cell_key(x, y, th), return_index=True)
        h = goal_distance(x[keep], y[keep])
        order = np.argsort(h, kind="stable")[:beam]
        keep = keep[order]
        xs, ys, ths = x[keep], y[keep], th[keep]
        history.append((parent[keep], act[keep]))
    return SearchResult(trace(0, None), False, steps)  # kept poses are sorted: 0 is nearest


DIED = 100.0
"""Cost (m) of a first action after which every sequence collides within the horizon; dying
later costs less: ``DIED + steps left``."""


def first_action_costs(
    start: tuple[float, float, float],
    goal: tuple[float, float],
    actions: np.ndarray,
    core: NavCore,
    steps: int,
    discs: Callable[[int], tuple[np.ndarray, np.ndarray]],
    goal_distance: Callable[[np.ndarray, np.ndarray], np.ndarray],
    beam_per_action: int,
    static_margin: float = 0.0,
) -> np.ndarray:
    """The cost of each first action: how near the goal the best sequence starting with it gets.

    The same search as :func:`search`, with the beam kept per first action (so that every first
    action keeps ``beam_per_action`` descendants and gets a cost) and run to the horizon. Cost of a
    first action: the drivable distance to the goal after ``steps`` steps of its best
    collision-free sequence; if one reaches the goal at step ``t``, ``-(steps - t) * v_max * dt``
    (earlier is better, in the same metres); if all collide, :data:`DIED` plus the steps left
    after the last survivor. ``static_margin`` as in :func:`search`. A teacher's label for
    imitation: its ranking of the actions, not just its choice.
    """
    tol, dt = core.world.episode.goal_tolerance, core.world.episode.dt
    gx, gy = goal
    n_act = len(actions)
    step_len = float(np.abs(actions[:, 0]).max()) * dt
    cost = np.full(n_act, np.inf)
    xs, ys, ths = (np.array([c], dtype=np.float64) for c in start)
    first = np.array([-1])
    for t in range(steps):
        parent, act, x, y, th = _expand(xs, ys, ths, actions, dt)
        fa = act if t == 0 else first[parent]
        ok = _collision_free(core, x, y, discs(t), static_margin)
        dead = np.setdiff1d(np.unique(fa), np.unique(fa[ok]))  # last survivors died now
        cost[dead] = np.minimum(cost[dead], DIED + (steps - t))
        reached = ok & (np.hypot(x - gx, y - gy) < tol)
        if reached.any():
            for a in np.unique(fa[reached]):
                cost[a] = min(cost[a], -(steps - t) * step_len)
            ok &= ~reached  # done: those sequences need no successors
        if not ok.any():
            break
        x, y, th, fa = x[ok], y[ok], th[ok], fa[ok]
        key = _cell_key(x, y, th) * 16 + fa  # merge only within a first action
        h_all = goal_distance(x, y)
        by_h = np.argsort(h_all, kind="stable")
        _, first_in = np.unique(key[by_h], return_index=True)
        keep = by_h[first_in]  # of poses merged into one cell, the one nearest the goal
        h = h_all[keep]
        order = np.lexsort((h, fa[keep]))  # by first action, nearest the goal first
        group = fa[keep][order]
        rank = np.arange(len(order)) - np.searchsorted(group, group, side="left")
        sel = keep[order[rank < beam_per_action]]
        xs, ys, ths, first = x[sel], y[sel], th[sel], fa[sel]
        if t == steps - 1:
            hs = h_all[sel]
            for a in np.unique(first):
                cost[a] = min(cost[a], float(hs[first == a].min()))
    return np.where(np.isfinite(cost), cost, DIED + steps)


class PredictiveController:
    """Model-predictive control around tracked moving obstacles, on the policy's actions.

    Every step it takes the moving discs a tracker would report (active, surface within the
    lidar's range; the same ones as the ``obstacle_tracks`` observation), predicts each at
    constant velocity for ``horizon`` steps, inflated by ``growth`` per step for the prediction's
    error, searches with :func:`search` for the sequence that ends nearest the goal (or reaches
    it) without touching the map or a predicted disc, and takes its first action. When every
    sequence collides within the horizon it takes the one that collides last.

    Args:
        core: the env's NavCore (map, robot, tracked discs).
        horizon: steps predicted and searched (15 = 3 s at the scenarios' 0.2 s period).
        beam: most poses kept per search step.
        growth: metres added to each predicted disc's radius per step ahead.
        margin: metres of berth beyond the collision distance, from the map and from every
            predicted disc (a teacher for imitation whose plans survive the student's small
            errors); dropped for a step in which no sequence survives the horizon with it.
    """

    def __init__(
        self,
        core: NavCore,
        horizon: int = 15,
        beam: int = 1500,
        growth: float = 0.01,
        margin: float = 0.0,
    ):
        if core.action_table is None:
            raise ValueError("the predictive controller drives the discrete action set")
        self.core = core
        self.name = "predictive"
        self.horizon, self.beam, self.growth, self.margin = horizon, beam, growth, margin
        world = core.world
        self._geodesic = GeodesicField(world.grid, world.robot.collision_radius)
        self._field = None

    def reset(self, info: dict[str, Any]) -> None:
        gx, gy = self.core.sim.goal[0]
        self._field = self._geodesic.compute(gx, gy)

    def _tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sim = self.core.sim
        seen = self.core.tracked_discs(slice(0, 1))[1][0]
        return sim.disc_pos[0, seen], sim.disc_vel[0, seen], sim.disc_radius[0, seen]

    def _prediction(self, margin: float):
        """``discs(t)`` of the constant-velocity prediction, and the goal-distance lookup."""
        pos, vel, radii = self._tracks()
        dt, growth = self.core.world.episode.dt, self.growth
        radii = radii + margin

        def discs(t: int):
            return pos + vel * (dt * (t + 1)), radii + growth * (t + 1)

        def goal_distance(x, y):
            return self._geodesic.lookup(self._field, x, y)

        return discs, goal_distance

    def action_costs(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The cost (m) of every action, by :func:`first_action_costs` on the same prediction,
        the beam shared among the first actions: the teacher's ranking for imitation."""
        core = self.core
        for margin in dict.fromkeys((self.margin, 0.0)):  # the berth only where it is affordable
            discs, goal_distance = self._prediction(margin)
            cost = first_action_costs(
                tuple(core.sim.pose[0]), tuple(core.sim.goal[0]), core.action_table, core,
                self.horizon, discs, goal_distance, max(1, self.beam // len(core.action_table)),
                margin,
            )  # fmt: skip
            if cost.min() < DIED:
                break
        return cost

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> int:
        core = self.core
        for margin in dict.fromkeys((self.margin, 0.0)):  # the berth only where it is affordable
            discs, goal_distance = self._prediction(margin)
            res = search(
                tuple(core.sim.pose[0]), tuple(core.sim.goal[0]), core.action_table, core,
                self.horizon, discs, goal_distance, self.beam, margin,
            )  # fmt: skip
            if res.reached or res.survived == self.horizon:
                break
        if not res.actions:  # boxed in this very step: stand still
            return int(np.flatnonzero((core.action_table == 0).all(axis=1))[0])
        return res.actions[0]
