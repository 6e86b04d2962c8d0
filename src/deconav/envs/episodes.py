"""Run a batched policy over a fixed set of seeded episodes, one environment per episode.

Episode ``k`` of a set depends only on its seed (start, goal, obstacle motion, sensor noise), so
every controller evaluated on the same seeds faces the same episodes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from deconav.envs.core import RUNNING, NavCore, env_config
from deconav.envs.layouts import (
    FirstEpisode,
    FloorCache,
    FloorStream,
    floors_at_hand,
    optimal_length,
)
from deconav.envs.scenario import Scenario, load_scenario
from deconav.sim.geodesic import GeodesicField


@dataclass
class EpisodeBatch:
    """Per-episode results, one entry per seed (arrays of equal length)."""

    seeds: np.ndarray
    outcome: np.ndarray
    """1 success, 2 collision, 3 timeout."""
    steps: np.ndarray
    episode_return: np.ndarray
    path_length: np.ndarray
    min_clearance: np.ndarray
    start: np.ndarray
    """Start pose (x, y, theta) of each episode."""
    goal: np.ndarray
    """Goal (x, y) of each episode."""
    smoothness: np.ndarray | None = None
    """Mean |w_t - w_(t-1)| per step (rad/s) of each episode's commands, from rest."""
    optimal: np.ndarray | None = None
    """L* of each episode (:func:`optimal_lengths`), where computed with the episodes (a site
    scenario: on each episode's own floor, while it is at hand)."""

    def rate(self, outcome: int) -> float:
        """Fraction of episodes that ended with ``outcome``."""
        return float(np.mean(self.outcome == outcome)) if len(self.outcome) else 0.0


def run_seeded_episodes(
    scenario: str | Scenario,
    act: Callable[[np.ndarray], Any],
    seeds: Sequence[int],
    max_batch: int = 256,
    floor_workers: int | None = None,
    **env_options: Any,
) -> EpisodeBatch:
    """Run one episode per seed, up to ``max_batch`` at a time, with ``act(obs_batch) -> actions``.

    On a site scenario every episode drives the floor of its seed; while a chunk of episodes
    runs, background processes generate the next chunk's floors (the same floors, bitwise),
    kept in the disk cache of :class:`~deconav.envs.layouts.FloorCache` for the next
    evaluation on the same seeds (``DECONAV_FLOOR_CACHE=off``: none).

    Args:
        scenario: scenario name, YAML path or Scenario.
        act: maps a ``(n, obs_dim)`` float32 batch of observations to ``n`` actions.
        seeds: one episode seed each.
        max_batch: most episodes stepped together.
        floor_workers: site scenarios: background processes generating floors (0: none, each
            chunk's floors generated when it starts; None: :func:`default_floor_workers`).
        **env_options: reward / EnvConfig options, as for :class:`~deconav.envs.NavCore`.
    """
    seeds = np.asarray(list(seeds), dtype=np.int64)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    workers = default_floor_workers() if floor_workers is None else int(floor_workers)
    stream = None
    if sc.site is not None and workers > 0 and len(seeds) > 0:
        # ahead = a chunk: asking for a chunk's first floor puts the next chunk in preparation
        first = _first_episode(sc, env_options)
        beams = env_options.get("beams")
        stream = FloorStream(sc, seeds, beams, workers, max_batch, FloorCache(), first)
    parts = []
    core = None  # one batch for every chunk: its arrays are allocated (page by page) once
    try:
        for lo in range(0, len(seeds), max_batch):
            chunk = seeds[lo : lo + max_batch]
            floors = [] if stream is None else [stream.get(lo + k) for k in range(len(chunk))]
            with floors_at_hand(sc, floors, env_options.get("beams")):
                if core is None:
                    core = _batch_of(sc, chunk, env_options)
                    core.reset()
                else:
                    core.start_episodes(chunk)
            parts.append(_run_chunk(core, act, chunk))
    finally:
        if stream is not None:
            stream.close(wait=True)
    if not parts:
        empty = np.zeros(0)
        return EpisodeBatch(
            seeds, empty, empty, empty, empty, empty, np.zeros((0, 3)), np.zeros((0, 2)), empty
        )
    joined = {f: [getattr(p, f) for p in parts] for f in _FIELDS}
    return EpisodeBatch(
        seeds, **{f: None if v[0] is None else np.concatenate(v) for f, v in joined.items()}
    )


def default_floor_workers() -> int:
    """Background processes an evaluation on a site scenario generates floors in: one per
    core (at most 4). A floor costs a few times an episode's stepping, so the stepping
    process waits for floors on a first run and shares its core; on a cached run the
    workers only read files."""
    return max(1, min(4, os.cpu_count() or 1))


_FIELDS = ("outcome", "steps", "episode_return", "path_length", "min_clearance", "start", "goal",
           "smoothness", "optimal")  # fmt: skip


def _first_episode(sc: Scenario, env_options: dict) -> FirstEpisode:
    """What the floor workers compute ahead for each episode (:class:`FirstEpisode`)."""
    cfg = env_config(sc, {k: v for k, v in env_options.items() if k != "reward"},
                     env_options.get("reward"))  # fmt: skip
    geodesic = cfg.reward.shaping and cfg.reward.progress_metric == "geodesic"
    grids = ("map",) * geodesic + ("plan",) * cfg.path_hint
    return FirstEpisode(cfg.reward.geodesic_resolution, grids, cfg.action_lookahead > 0)


def _batch_of(sc: Scenario, seeds: np.ndarray, env_options: dict) -> NavCore:
    """A NavCore over ``seeds``; on a site scenario each environment on its seed's floor."""
    seeds_list = [int(s) for s in seeds]
    layouts = seeds_list if sc.site is not None else None
    return NavCore(sc, len(seeds), seed=seeds_list, layout_seeds=layouts, **env_options)


def _run_chunk(core: NavCore, act, seeds: np.ndarray) -> EpisodeBatch:
    """The episodes just started in environments ``0 .. len(seeds) - 1`` of ``core``, to
    their ends (the batch's other environments stand)."""
    n = len(seeds)
    start, goal = core.sim.pose[:n].copy(), core.sim.goal[:n].copy()
    optimal = None
    if core.site_layouts is not None:  # each floor's L*, while the floors are at hand
        radius, tol = core.world.robot.collision_radius, core.world.episode.goal_tolerance
        floors = core.site_layouts.floors
        optimal = np.array([floors[i].optimal_length(start[i], goal[i], radius, tol)
                            for i in range(n)])  # fmt: skip
    size = core.num_envs
    outcome = np.zeros(size, dtype=np.int64)
    steps = np.zeros(size, dtype=np.int64)
    ret = np.zeros(size)
    path = np.zeros(size)
    clear = np.zeros(size)
    turn_change = np.zeros(size)
    running = np.arange(size) < n
    while running.any():
        w_before = core.prev_cmd[:, 1].copy()
        out = core.step(_act_on(act, core.obs, running), active=running)  # finished: stand
        ret[running] += out["reward"][running]
        turn_change[running] += np.abs(core.prev_cmd[running, 1] - w_before[running])
        ended = running & (out["outcome"] != RUNNING)
        if ended.any():
            outcome[ended] = out["outcome"][ended]
            steps[ended] = core.sim.steps[ended]
            path[ended] = core.sim.path_len[ended]
            clear[ended] = core.sim.min_clear[ended]
            running &= ~ended
    smooth = turn_change[:n] / np.maximum(steps[:n], 1)
    return EpisodeBatch(
        seeds, outcome[:n], steps[:n], ret[:n], path[:n], clear[:n], start, goal, smooth, optimal
    )


def _act_on(act, obs: np.ndarray, running: np.ndarray) -> np.ndarray:
    """``act`` on the running episodes' observations only (a finished episode's action is not
    read: zeros, a valid index or command)."""
    if running.all():
        return np.asarray(act(obs))
    some = np.asarray(act(obs[running]))
    actions = np.zeros((len(running), *some.shape[1:]), dtype=some.dtype)
    actions[running] = some
    return actions


def optimal_lengths(scenario: str | Scenario, batch: EpisodeBatch) -> np.ndarray:
    """L* per episode: the shortest drivable path from the start to the goal's tolerance disc
    (an episode succeeds within ``goal_tolerance``), i.e. the fast-marching geodesic distance on
    the map's own grid with obstacles inflated by the collision radius, less the tolerance.
    First order: about 1.5 % long round a wall end on a 2.5 cm grid (tested), so path ratios read
    slightly low near walls. On a site scenario, the values the episodes brought
    (``batch.optimal``) or each episode's floor drawn again."""
    from deconav.envs.sites import episode_scenario

    if batch.optimal is not None:
        return batch.optimal
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    radius = sc.world.robot.collision_radius
    if sc.site is None:
        fields = [GeodesicField(sc.world.grid, radius)] * len(batch.seeds)
    else:  # one at a time: a floor's field is dropped with it
        fields = (GeodesicField(episode_scenario(sc, int(s)).world.grid, radius)
                  for s in batch.seeds)  # fmt: skip
    tol = sc.world.episode.goal_tolerance
    return np.array([optimal_length(field, batch.start[k], batch.goal[k], tol)
                     for k, field in enumerate(fields)])  # fmt: skip


def path_ratio(batch: EpisodeBatch, optimal: np.ndarray) -> np.ndarray:
    """(L - L*) / L* of the successful episodes (Fig. 11-12's path-difference ratio)."""
    ok = batch.outcome == 1
    return (batch.path_length[ok] - optimal[ok]) / optimal[ok]
