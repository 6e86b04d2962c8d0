"""Floors prepared ahead (issue 23's layout cost): the compiled feature transform, floors from
background processes over any seed list, and an evaluation that prefetches its floors.

Truth: SciPy's exact Euclidean feature transform (the one the generator was written on), and a
floor generated in this process, fresh: a floor is a function of its seed alone, so every
faster path must give it bitwise.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from deconav.envs import load_scenario
from deconav.envs.core import NavCore
from deconav.envs.episodes import EpisodeBatch, optimal_lengths, run_seeded_episodes
from deconav.envs.layouts import (
    FLOOR_CACHE,
    FirstEpisode,
    FloorCache,
    FloorStream,
    TrainingSeeds,
    base_seed,
    floor_of,
    floors_at_hand,
    prepared_floor,
    site_floor,
)
from deconav.envs.sites import HELD_OUT_SEED
from deconav.sim.distance import distance_to_obstacles
from deconav.sim.geodesic import GeodesicField


def _maps(rng, count):
    """Random occupancy of many sizes and densities, with walls across (ties everywhere)."""
    for k in range(count):
        h, w = rng.integers(1, 70, 2)
        occ = rng.random((h, w)) < rng.choice([0.002, 0.02, 0.2, 0.6, 0.95])
        if k % 3 == 0:
            occ[:, rng.integers(w)] = True
        if k % 4 == 0:
            occ[rng.integers(h), :] = True
        occ[rng.integers(h), rng.integers(w)] = True
        yield occ


def test_feature_transform_is_scipys_bitwise():
    rng = np.random.default_rng(7)
    for occ in _maps(rng, 300):
        d_ref, i_ref = ndimage.distance_transform_edt(~occ, return_indices=True)
        d, idx = distance_to_obstacles(~occ)
        assert idx.dtype == i_ref.dtype
        np.testing.assert_array_equal(idx, i_ref)
        assert d.tobytes() == d_ref.tobytes()


def _arrays(floor):
    """Every array of a prepared floor, by name."""
    a = floor.arrays
    out = {"grid": a.world.grid.occupied, "plan": floor.plan.occupied, "clear": a.clear,
           "march": a.march, "origin": a.origin, "cands": a.cands, "cand_range": a.cand_range,
           "reachable": a.reachable, "tile_edges": a.edges.tile_edges,
           "tile_start": a.edges.start, "tile_split": a.edges.split}  # fmt: skip
    out.update({f"discs.{k}": v for k, v in a.discs.items()})
    return out


def _same_floor(a, b) -> None:
    assert a.seed == b.seed
    fa, fb = _arrays(a), _arrays(b)
    for name in fa:
        assert fa[name].dtype == fb[name].dtype, name
        assert fa[name].tobytes() == fb[name].tobytes(), name
    assert a.arrays.world.discs == b.arrays.world.discs


def test_a_floor_from_a_background_process_is_the_fresh_floor():
    sc = load_scenario("site-dynamic")
    seeds = [HELD_OUT_SEED + 3, 17, HELD_OUT_SEED + 3, 2]  # any list, repeats and all
    with FloorStream(sc, seeds, beams=None, workers=1, ahead=2) as stream:
        streamed = [stream.get(c) for c in range(len(seeds))]
    for s, floor in zip(seeds, streamed, strict=True):
        _same_floor(floor, site_floor(sc, s))


def test_training_seeds_wrap_below_the_held_out_range():
    ring = TrainingSeeds(HELD_OUT_SEED - 2)
    assert [ring[c] for c in range(4)] == [HELD_OUT_SEED - 2, HELD_OUT_SEED - 1, 0, 1]


def test_floors_at_hand_are_taken_only_for_their_scenario_and_beams():
    sc = load_scenario("site-static")
    floor = site_floor(sc, 5)
    with floors_at_hand(sc, [floor], beams=None):
        assert floor_of(sc, 5, None) is floor
        assert floor_of(sc, 5, 36) is not floor  # other beams: generated
        assert floor_of(load_scenario("site-static"), 5, None) is not floor
    assert floor_of(sc, 5, None) is not floor  # the block is over


def _act(obs: np.ndarray) -> np.ndarray:
    """A controller that reads its observation (any difference shows in the actions)."""
    return (np.argmax(obs[:, :8], axis=1) % 5).astype(np.int64)


def test_a_prefetched_and_a_cached_evaluation_are_the_inline_one(tmp_path, monkeypatch):
    monkeypatch.setenv(FLOOR_CACHE, str(tmp_path))
    seeds = [HELD_OUT_SEED + k for k in range(7)]
    inline = run_seeded_episodes("site-dynamic", _act, seeds, max_batch=3, floor_workers=0)
    assert not list(tmp_path.iterdir())  # no workers: no cache
    ahead = run_seeded_episodes("site-dynamic", _act, seeds, max_batch=3, floor_workers=1)
    assert len(list(tmp_path.glob(f"*{FloorCache.SUFFIX}"))) == len(seeds)
    cached = run_seeded_episodes("site-dynamic", _act, seeds, max_batch=3, floor_workers=1)
    for field in ("outcome", "steps", "episode_return", "path_length", "start", "goal",
                  "optimal"):  # fmt: skip
        np.testing.assert_array_equal(getattr(inline, field), getattr(ahead, field), field)
        np.testing.assert_array_equal(getattr(inline, field), getattr(cached, field), field)


@pytest.mark.parametrize("scenario", ["site-dynamic", "env2-dynamic"])
def test_chunks_run_in_one_batch_are_the_episodes_of_one_chunk(scenario):
    """An evaluation in chunks runs them all in one batch (``NavCore.start_episodes``): every
    episode, the short last chunk's too, is bitwise the one of a batch holding all seeds."""
    seeds = [HELD_OUT_SEED + 40 + k for k in range(7)]
    opts = dict(path_hint=True, obstacle_tracks=2, action_lookahead=10, beams=36,
                reward={"progress_metric": "geodesic"})  # fmt: skip
    if scenario.startswith("site"):
        opts["lookahead_scan"] = True
    whole = run_seeded_episodes(scenario, _act, seeds, max_batch=7, floor_workers=0, **opts)
    chunks = run_seeded_episodes(scenario, _act, seeds, max_batch=3, floor_workers=0, **opts)
    assert len(set(whole.outcome.tolist())) > 1 or len(set(whole.steps.tolist())) > 1
    for field in ("outcome", "steps", "episode_return", "path_length", "min_clearance",
                  "start", "goal", "smoothness", "optimal"):  # fmt: skip
        a, b = getattr(whole, field), getattr(chunks, field)
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(a, b, field)


def test_a_worker_floor_brings_its_first_episodes_maps_and_they_are_the_fresh_ones():
    """A floor prepared for an evaluation carries the distance maps of the episode of its own
    seed (the goal a batch draws there), through a pickle (a worker's answer, the cache): each
    bitwise a field's fresh computation on a fresh floor; a batch finds them."""
    import pickle

    sc = load_scenario("site-dynamic")
    seed = HELD_OUT_SEED + 3
    first = FirstEpisode(0.1, ("map", "plan"), True)
    floor = pickle.loads(pickle.dumps(prepared_floor(sc, seed, None, first)))
    fresh = site_floor(sc, seed)
    opts = dict(path_hint=True, action_lookahead=10,
                reward={"progress_metric": "geodesic", "geodesic_resolution": 0.1})  # fmt: skip
    with floors_at_hand(sc, [fresh], None):
        core = NavCore(sc, 1, seed=[seed], layout_seeds=[seed], **opts)
    core.reset()
    goal = tuple(core.sim.goal[0].tolist())
    radius = sc.world.robot.collision_radius
    for which, grid in (("map", fresh.arrays.world.grid), ("plan", fresh.plan)):
        field = floor.field(which, radius, 0.1)
        assert list(field.kept) == [goal], which
        want = GeodesicField(grid, radius, 0.1).compute(*goal)
        np.testing.assert_array_equal(field.compute(*goal), want)
        np.testing.assert_array_equal(field.X, GeodesicField(grid, radius, 0.1).X)  # rebuilt
    np.testing.assert_array_equal(floor.plan_clear, fresh.plan.framed().clearance)
    start = tuple(core.sim.pose[0, :2].tolist())
    assert list(floor.optimal) == [start + goal]  # L*, as optimal_lengths computes it
    batch = EpisodeBatch(*([np.zeros(1)] * 6), core.sim.pose[:1].copy(), core.sim.goal[:1].copy())
    batch.seeds = np.array([seed])
    assert floor.optimal[start + goal] == optimal_lengths(sc, batch)[0]
    with floors_at_hand(sc, [floor], None):  # a batch on the prepared floor: the same maps
        ahead = NavCore(sc, 1, seed=[seed], layout_seeds=[seed], **opts)
    ahead.reset()
    assert ahead.reward_fields.fields[0] is floor.field("map", radius, 0.1)
    np.testing.assert_array_equal(ahead.reward_fields.maps, core.reward_fields.maps)
    np.testing.assert_array_equal(ahead.hint_fields.maps, core.hint_fields.maps)
    np.testing.assert_array_equal(ahead.obs, core.obs)


def test_a_cached_floor_is_the_fresh_floor_and_the_cache_keeps_its_limit(tmp_path):
    sc = load_scenario("site-dynamic")
    cache = FloorCache(tmp_path, limit_mb=1e-3)  # 1 kB: only the newest entry stays
    first = cache.get(sc, HELD_OUT_SEED + 1, None)
    assert len(list(tmp_path.glob(f"*{FloorCache.SUFFIX}"))) == 0  # over the limit: trimmed at once
    cache = FloorCache(tmp_path, limit_mb=100)
    written = cache.get(sc, HELD_OUT_SEED + 1, None)
    (entry,) = tmp_path.glob(f"*{FloorCache.SUFFIX}")
    read = cache.get(sc, HELD_OUT_SEED + 1, None)
    assert read is not written
    for floor in (first, written, read):
        _same_floor(floor, site_floor(sc, HELD_OUT_SEED + 1))
    assert cache.key(sc, 1, None) != cache.key(sc, 1, 36) != cache.key(sc, 2, 36)
    entry.write_bytes(b"damaged")
    _same_floor(cache.get(sc, HELD_OUT_SEED + 1, None), read)  # generated again
    assert FloorCache("off").root is None


def test_training_draws_its_floor_sequence_from_the_stream():
    sc = load_scenario("site-static")
    core = NavCore(sc, 2, seed=3, layout_episodes=1)
    try:
        ring = TrainingSeeds(base_seed(3))
        assert [f.seed for f in core.site_layouts.floors] == [ring[0], ring[1]]
        core.reset()  # every environment begins its first episode on its first floor
        core.reset(np.array([True, False]))  # environment 0 has driven it: the next floor
        assert [f.seed for f in core.site_layouts.floors] == [ring[2], ring[1]]
        _same_floor(core.site_layouts.floors[0], site_floor(sc, ring[2]))
    finally:
        core.site_layouts.close()


def test_seeding_a_core_with_its_own_seed_keeps_its_floors_and_another_seed_replaces_them():
    """The trainer builds its core with the run seed, then seeds the floors with it: the floors
    already built are kept (not generated twice); another seed, or floors in use, start over."""
    sc = load_scenario("site-static")
    core = NavCore(sc, 2, seed=3, layout_episodes=1)
    try:
        built = list(core.site_layouts.floors)
        core.seed_layouts(3)
        assert all(a is b for a, b in zip(core.site_layouts.floors, built, strict=True))
        core.seed_layouts(4)
        ring = TrainingSeeds(base_seed(4))
        assert [f.seed for f in core.site_layouts.floors] == [ring[0], ring[1]]
        core.reset()
        core.reset(np.array([True, False]))  # a floor driven: seeding again restarts
        core.seed_layouts(4)
        assert [f.seed for f in core.site_layouts.floors] == [ring[0], ring[1]]
    finally:
        core.site_layouts.close()
