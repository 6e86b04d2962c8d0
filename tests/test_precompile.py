"""`python -m deconav.precompile` (run by scripts/setup.sh) must reach every compiled kernel."""

from __future__ import annotations

import json
import subprocess
import sys

# Run in a fresh process: in this one, other tests may already have called the kernels.
CHECK = """
import importlib, json
import numba
from numba.core.registry import CPUDispatcher
from deconav.precompile import precompile
precompile()
compiled = {}
# Public for the benchmarks' reference checks, but called only from inside other kernels, which
# compile them in: a Python call would be a signature of its own that nothing in deconav uses.
helpers = {"deconav.sim.kernels.bounce", "deconav.sim.kernels.unicycle_step"}
for name in ("deconav.sim.kernels", "deconav.envs.observe", "deconav.envs.lookahead",
             "deconav.envs.tracking",
             "deconav.planners.astar", "deconav.planners.rrt", "deconav.sim.distance"):
    for attr, fn in vars(importlib.import_module(name)).items():
        # Public kernels are the ones called from Python; private and always-inlined ones
        # compile into them.
        inlined = isinstance(fn, CPUDispatcher) and fn.targetoptions.get("inline") == "always"
        helper = inlined or f"{name}.{attr}" in helpers
        if isinstance(fn, CPUDispatcher) and fn.__module__ == name and attr[0] != "_" and not helper:
            if fn.targetoptions.get("parallel") and numba.config.NUMBA_NUM_THREADS == 1:
                continue  # one thread: the pool drivers are never used
            compiled[f"{name}.{attr}"] = bool(fn.signatures)
print(json.dumps(compiled))
"""


def test_precompile_compiles_every_public_kernel():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True)
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    missed = [name for name, done in compiled.items() if not done]
    assert not missed, f"precompile does not run {missed}"
    assert "deconav.sim.kernels.step_kernel_serial" in compiled and len(compiled) >= 10
