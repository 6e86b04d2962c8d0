"""Compile every numba kernel into the on-disk cache: ``python -m deconav.precompile``.

A fresh checkout has no cache, so its first command would spend a minute or more compiling
(and two test workers or two jobs started together would each compile the same kernels).
``scripts/setup.sh`` runs this once; afterwards a new process loads the kernels in about a
second. Running it again with a warm cache takes a few seconds and changes nothing.
"""

from __future__ import annotations

import time

import numpy as np


def precompile() -> float:
    """Run each kernel once, on both of the simulator's drivers; returns the seconds taken."""
    import torch

    from deconav.agents.activations import fast_tanh
    from deconav.envs.vector_env import DecoNavVectorEnv
    from deconav.evaluation.evaluate import evaluate
    from deconav.sim import set_sim_threads

    t0 = time.perf_counter()
    previous = set_sim_threads(1)
    try:
        # One thread: the calling-thread drivers. Then every thread, with 16 environments (the
        # smallest batch that uses the thread pool) and a reset of all 16.
        for threads in (1, None):
            set_sim_threads(threads)
            env = DecoNavVectorEnv(
                "env1-dynamic", num_envs=16, seed=0, action_lookahead=2, obstacle_source="tracker"
            )
            env.reset(seed=0)
            for _ in range(3):
                env.step(env.action_space.sample())
            env.sim.step(np.zeros((16, 2)), np.arange(3))  # an evaluation's running few
            env.sim.scan(
                np.array([1.0]), np.array([1.0]), np.array([0.0]), np.array([[2.0, 2.0, 0.3]])
            )
            env.close()
        from deconav.envs.tracking import fit_disc, place_by_free_rays

        fit_disc(np.array([[1.0, 0.0]]), 1.15, 0.0, 0.15)  # called from detect_discs, also alone
        # Called for one-return discs only, which a short run may not meet.
        place_by_free_rays(np.array([1.0, 0.0]), np.zeros(2), np.array([[3.0, 0.2]]), 0.15, 0.01)
    finally:
        set_sim_threads(previous)
    # The compiled tanh of the actor and critic, forward and backward.
    x = torch.zeros(2, 3, requires_grad=True)
    fast_tanh(x).sum().backward()
    # The floor generator's (feature transform, narrow-cell checks, worker routes).
    from deconav.envs import load_scenario
    from deconav.envs.layouts import site_floor

    site_floor(load_scenario("site-dynamic"), 0)
    # The planners' kernels (grid search, tree validity, path clean-up, clearance lookups).
    for controller in ("astar", "astar-replan", "rrt"):
        evaluate("env1-dynamic", controller, episodes=1)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"compiled deconav's numba kernels into the cache in {precompile():.0f} s")
