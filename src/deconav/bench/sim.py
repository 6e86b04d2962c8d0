"""``deconav bench sim``: simulator env-steps per second, and IR-SIM on the same world.

Every number is the median of ``repeats`` timed runs after a warm-up; commands are random but
fixed (precomputed, so drawing them is not timed), and finished episodes are reset exactly as in
training (the reset is timed). The peer, IR-SIM, steps the same scenario's walls, blocks and
moving discs with the same lidar in the same process, so the ratio is fair to the machine's load.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

from deconav.envs.scenario import load_scenario
from deconav.sim import BatchSim


def _median_rate(fn, work: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - t0))
    return statistics.median(rates)


def sim_rate(
    scenario: str = "env2-dynamic",
    beams: int = 24,
    num_envs: int = 1024,
    min_steps: int = 200_000,
    repeats: int = 3,
    seed: int = 0,
    lidar_method: str = "auto",
) -> float:
    """Env-steps/s of :class:`BatchSim` alone (kinematics, discs, collision, lidar, resets)."""
    sc = load_scenario(scenario)
    world = dataclasses.replace(sc.world, lidar=dataclasses.replace(sc.world.lidar, beams=beams))
    sim = BatchSim(world, num_envs, seed=seed, lidar_method=lidar_method)
    sim.reset()
    rng = np.random.default_rng(seed)
    cmds = [
        np.c_[rng.uniform(0, 0.22, num_envs), rng.uniform(-1.5, 1.5, num_envs)] for _ in range(32)
    ]
    iters = max(10, min_steps // num_envs)

    def run() -> None:
        for k in range(iters):
            sim.step(cmds[k & 31])
            done = sim.collided | sim.reached | sim.truncated
            if done.any():
                sim.reset(done)

    run()  # warm-up (compilation is cached on disk, but caches and threads need a start)
    return _median_rate(run, iters * num_envs, repeats)


def vector_env_rate(
    scenario: str = "env2-dynamic", num_envs: int = 64, min_steps: int = 200_000, repeats: int = 3
) -> float:
    """Env-steps/s through the Gymnasium vector API (observations, rewards, autoreset)."""
    from deconav.envs.vector_env import DecoNavVectorEnv

    env = DecoNavVectorEnv(scenario, num_envs=num_envs, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [rng.integers(0, env.single_action_space.n, num_envs) for _ in range(32)]
    iters = max(10, min_steps // num_envs)

    def run() -> None:
        for k in range(iters):
            env.step(acts[k & 31])

    run()
    return _median_rate(run, iters * num_envs, repeats)


_FIRST_CALL = """
import time; t0 = time.perf_counter()
from deconav.envs.vector_env import DecoNavVectorEnv
env = DecoNavVectorEnv("env2-dynamic", num_envs=64, seed=0); env.reset(seed=0)
env.step(env.action_space.sample())
print(time.perf_counter() - t0)
"""


def first_call_seconds(repeats: int = 3) -> float:
    """Wall time of import + make + reset + step in a fresh process (numba cache warm)."""
    subprocess.run([sys.executable, "-c", _FIRST_CALL], check=True, capture_output=True)
    times = []
    for _ in range(repeats):
        out = subprocess.run(
            [sys.executable, "-c", _FIRST_CALL], check=True, capture_output=True, text=True
        )
        times.append(float(out.stdout.strip().splitlines()[-1]))
    return statistics.median(times)


def run_sim_bench(quick: bool = False, peer: bool = True) -> dict[str, Any]:
    """All ``deconav bench sim`` measurements as one JSON-able dict."""
    import numba

    steps = 50_000 if quick else 200_000
    repeats = 1 if quick else 3
    results: dict[str, Any] = {
        "machine": {
            "cpu": cpu_model(),
            "threads": numba.get_num_threads(),
            "python": platform.python_version(),
            "numba": numba.__version__,
        },
        "date": time.strftime("%Y-%m-%d"),
        "scenario": "env2-dynamic",
        "sim": [],
    }
    for beams in (24, 360):
        for n in (1, 64, 256, 1024):
            work = steps if beams == 24 else steps // 10
            rate = sim_rate("env2-dynamic", beams, n, min_steps=work, repeats=repeats)
            results["sim"].append({"beams": beams, "num_envs": n, "steps_per_s": rate})
    # The same steps with the grid march instead of the exact edge lidar, as a same-run ratio.
    results["lidar_edges_vs_march"] = []
    for beams in (24, 360):
        work = steps if beams == 24 else steps // 10
        edges = next(r for r in results["sim"] if r["beams"] == beams and r["num_envs"] == 256)
        march = sim_rate("env2-dynamic", beams, 256, work, repeats, lidar_method="march")
        results["lidar_edges_vs_march"].append(
            {"beams": beams, "num_envs": 256, "march_steps_per_s": march,
             "ratio": edges["steps_per_s"] / march}
        )  # fmt: skip
    results["floor20_b24_n256"] = sim_rate("floor20-static", 24, 256, steps, repeats)
    results["vector_env_b24_n64"] = vector_env_rate("env2-dynamic", 64, steps, repeats)
    results["first_call_s"] = first_call_seconds(1 if quick else 3)
    if peer:
        results["peer"] = _peer(results, quick)
    return results


def cpu_model() -> str:
    """The CPU's model name, family and model (machines of one kind differ between days; a VM
    may show only a brand), else the architecture."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
                if not line.strip():
                    break  # the first processor is enough
    except OSError:
        pass
    name = fields.get("model name")
    if not name:
        return platform.processor() or platform.machine()
    return f"{name} (family {fields.get('cpu family', '?')}, model {fields.get('model', '?')})"


def _peer(results: dict[str, Any], quick: bool) -> dict[str, Any]:
    try:
        from deconav.bench.irsim_peer import irsim_steps_per_second
    except ImportError as exc:  # ir-sim is an optional extra
        return {"skipped": f"IR-SIM not installed ({exc}); pip install 'deconav[bench]'"}
    out: dict[str, Any] = {}
    for beams in (24, 360):
        peer_rates = [
            irsim_steps_per_second("env2-dynamic", beams=beams, steps=100 if quick else 300)[
                "steps_per_s"
            ]
            for _ in range(1 if quick else 3)
        ]
        peer_rate = statistics.median(peer_rates)
        ours_1 = next(r for r in results["sim"] if r["beams"] == beams and r["num_envs"] == 1)
        ours_best = max(r["steps_per_s"] for r in results["sim"] if r["beams"] == beams)
        out[f"b{beams}"] = {
            "irsim_steps_per_s": peer_rate,
            "ratio_n1": ours_1["steps_per_s"] / peer_rate,
            "ratio_batched": ours_best / peer_rate,
        }
    return out


def format_table(results: dict[str, Any]) -> str:
    lines = [
        f"deconav bench sim  ({results['date']}, {results['machine']['cpu']}, "
        f"{results['machine']['threads']} threads)",
        "",
        "scenario env2-dynamic, BatchSim alone (env-steps/s, median):",
        f"{'beams':>6} {'num_envs':>9} {'steps/s':>14}",
    ]
    for r in results["sim"]:
        lines.append(f"{r['beams']:>6} {r['num_envs']:>9} {r['steps_per_s']:>14,.0f}")
    for r in results.get("lidar_edges_vs_march", []):
        lines.append(
            f"  B={r['beams']}, N={r['num_envs']} with the grid march instead of exact edges: "
            f"{r['march_steps_per_s']:,.0f} steps/s (edges {r['ratio']:.2f}x)"
        )
    lines += [
        "",
        f"floor20-static (20 m x 20 m map_server), B=24, N=256: "
        f"{results['floor20_b24_n256']:,.0f} steps/s",
        f"Gymnasium vector API, env2-dynamic, B=24, N=64:       "
        f"{results['vector_env_b24_n64']:,.0f} steps/s",
        f"first call in a new process (cache warm):             {results['first_call_s']:.2f} s",
    ]
    peer = results.get("peer")
    if peer:
        lines.append("")
        if "skipped" in peer:
            lines.append(f"peer: {peer['skipped']}")
        for key, p in peer.items():
            if key.startswith("b"):
                lines.append(
                    f"IR-SIM {key[1:]} beams: {p['irsim_steps_per_s']:,.0f} steps/s; deconav is "
                    f"{p['ratio_n1']:,.0f}x faster at N=1, {p['ratio_batched']:,.0f}x batched"
                )
    return "\n".join(lines)


def main(as_json: bool = False, quick: bool = False, peer: bool = True) -> None:
    results = run_sim_bench(quick=quick, peer=peer)
    print(json.dumps(results, indent=2) if as_json else format_table(results))
