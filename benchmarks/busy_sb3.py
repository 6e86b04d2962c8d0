"""Stable-Baselines3 PPO on deconav's native vector env, quiet and beside one busy process.

    python benchmarks/busy_sb3.py [--steps 16384] [--rounds 3] [--json FILE]

The flow an SB3 user has (``gym.make_vec(..., vectorization_mode="vector_entry_point")`` behind
``SB3VecEnv``, env2-dynamic, N = 256, torch at its defaults), each setting in a fresh process:
deconav's defaults, ``NUMBA_NUM_THREADS=1``, and numba's pool as it ran before the defaults.
Settings alternate within each round; the competitor is started and stopped by the benchmark
(``deconav.bench.train.sb3_flow_busy``; ``deconav bench train`` runs the same).
"""

from __future__ import annotations

import argparse
import json

from deconav.bench.sim import cpu_model
from deconav.bench.train import SB3_FLOW_SETTINGS, sb3_flow_busy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=16_384, help="timed env-steps per run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", help="also write the results here")
    a = p.parse_args()
    flow = sb3_flow_busy(a.steps, a.rounds)
    print(f"{cpu_model()}; SB3 PPO on gym.make_vec(env2-dynamic, N=256), env-steps/s, medians")
    for name in SB3_FLOW_SETTINGS:
        r = flow[name]
        runs = " ".join(f"{x:,.0f}" for x in r["quiet_runs"] + r["busy_runs"])
        print(f"{name:<18} quiet {r['quiet']:>8,.0f}  busy {r['busy']:>8,.0f}   ({runs})")
    print(
        f"defaults / NUMBA_NUM_THREADS=1: quiet {flow['quiet_defaults_vs_one_thread']:.2f}, "
        f"busy {flow['busy_defaults_vs_one_thread']:.2f}"
    )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(flow, f, indent=2)


if __name__ == "__main__":
    main()
