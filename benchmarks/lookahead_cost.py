"""Time one action-lookahead call (``NavCore.action_survival``) for a batch of environments.

    python benchmarks/lookahead_cost.py [--scenario env2-dynamic] [--envs 32] [--horizon 20]
        [--calls 400] [--save values.npy]

The environments step random actions; after each step the lookahead of every environment is
computed and timed (the env-2 phase-2 recipe: 72 beams, path hint, 3 tracks, switch, turn-back
and reflecting predictions). Prints the median and mean milliseconds per call; ``--save`` keeps
the values, so two versions of the code can be checked for identical results on the same states.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from deconav.envs.vector_env import DecoNavVectorEnv
from deconav.sim import set_sim_threads


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="env2-dynamic")
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--save", help="write the lookahead values of every call here (.npy)")
    args = ap.parse_args()
    set_sim_threads(1)
    opts = dict(beams=72, path_hint=True, obstacle_tracks=3, action_lookahead=args.horizon,
                lookahead_switch=True, lookahead_turnback=True, lookahead_reflect=True)  # fmt: skip
    env = DecoNavVectorEnv(args.scenario, num_envs=args.envs, seed=0, **opts)
    env.reset(seed=0)
    rows = np.arange(args.envs)
    rng = np.random.default_rng(0)
    times, values = [], []
    env.core.action_survival(rows)  # compiled (or loaded from the cache) before timing
    for _ in range(args.calls):
        env.step(rng.integers(0, env.single_action_space.n, args.envs))
        t0 = time.perf_counter()
        values.append(env.core.action_survival(rows))
        times.append(time.perf_counter() - t0)
    ms = [t * 1e3 for t in times]
    print(f"{args.scenario}, {args.envs} envs, H = {args.horizon}: "
          f"median {statistics.median(ms):.3f} ms, mean {statistics.mean(ms):.3f} ms per call")  # fmt: skip
    if args.save:
        np.save(args.save, np.array(values))


if __name__ == "__main__":
    main()
