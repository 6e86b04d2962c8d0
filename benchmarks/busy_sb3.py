"""Stable-Baselines3 PPO on deconav's native vector env, quiet and beside one busy process.

    python benchmarks/busy_sb3.py [--steps 16384] [--rounds 3] [--only a,b] [--json FILE]

The flow an SB3 user has (``gym.make_vec(..., vectorization_mode="vector_entry_point")`` behind
``SB3VecEnv``, env2-dynamic, N = 256, torch at its defaults and imported first, as SB3 does),
each setting in a fresh process. Settings alternate within each round; the competitor is started
and stopped by the benchmark (``deconav.bench.train.sb3_flow_busy``; ``deconav bench train``
runs the settings of ``SB3_FLOW_SETTINGS``, this script also the candidates below).
"""

from __future__ import annotations

import argparse
import json

from deconav.bench.sim import cpu_model
from deconav.bench.train import SB3_FLOW_SETTINGS, sb3_flow_busy

# Launch numba's pool with PASSIVE in the environment and omppool opened with RTLD_DEEPBIND:
# numba's OpenMP calls then bind to the libgomp omppool needs, not to the one torch loaded.
_DEEPBIND = (
    "import os, sys, torch, numba; f = sys.getdlopenflags(); "
    "sys.setdlopenflags(f | os.RTLD_DEEPBIND); os.environ['OMP_WAIT_POLICY'] = 'PASSIVE'; "
    "numba.get_num_threads(); del os.environ['OMP_WAIT_POLICY']; sys.setdlopenflags(f)"
)

#: name -> (environment changes, code run before anything is imported)
CANDIDATES: dict[str, tuple[dict[str, str], str]] = {
    **SB3_FLOW_SETTINGS,
    "user_passive": ({"OMP_WAIT_POLICY": "PASSIVE"}, ""),
    "user_spin_1k": ({"GOMP_SPINCOUNT": "1000"}, ""),
    "torch_one_thread": ({}, "import torch; torch.set_num_threads(1)"),
    "sim_serial": ({}, "import torch; import deconav.sim; deconav.sim.set_sim_threads(1)"),
    "deconav_first": ({}, "import deconav.sim"),
    "deepbind": ({}, _DEEPBIND),
    "deepbind_torch1": ({}, _DEEPBIND + "; torch.set_num_threads(1)"),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=16_384, help="timed env-steps per run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--only", help="comma-separated settings (default: SB3_FLOW_SETTINGS)")
    p.add_argument("--json", help="also write the results here")
    a = p.parse_args()
    names = a.only.split(",") if a.only else list(SB3_FLOW_SETTINGS)
    for ref in ("numba_one_thread", "defaults"):
        if ref not in names:
            names.insert(0, ref)
    settings = {n: CANDIDATES[n] for n in names}
    flow = sb3_flow_busy(a.steps, a.rounds, settings)
    print(f"{cpu_model()}; SB3 PPO on gym.make_vec(env2-dynamic, N=256), env-steps/s, medians")
    for name in settings:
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
