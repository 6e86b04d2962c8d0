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
from collections.abc import Callable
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


def sim_stepper(
    scenario: str = "env2-dynamic",
    beams: int = 24,
    num_envs: int = 1024,
    seed: int = 0,
    lidar_method: str = "auto",
    layouts: int | None = None,
) -> Callable[[int], None]:
    """``run(k)``: ``k`` steps of a fresh :class:`BatchSim` under random but fixed commands,
    finished episodes reset as in training (the loop :func:`sim_rate` times).

    ``layouts`` (a site scenario): the floors of seeds ``0 .. layouts - 1``, environment ``i`` on
    floor ``i % layouts`` (1: floor 0 in every environment, a single-map batch).

    The simulator takes the thread count in force when this is called (see
    :func:`deconav.sim.set_sim_threads`)."""
    sc = load_scenario(scenario)
    lidar = dataclasses.replace(sc.world.lidar, beams=beams)
    world = dataclasses.replace(sc.world, lidar=lidar)
    if layouts is None:
        sim = BatchSim(world, num_envs, seed=seed, lidar_method=lidar_method)
    else:
        from deconav.envs.sites import episode_scenario

        floors = [
            dataclasses.replace(episode_scenario(sc, s).world, lidar=lidar) for s in range(layouts)
        ]
        if layouts == 1:
            sim = BatchSim(floors[0], num_envs, seed=seed, lidar_method=lidar_method)
        else:
            each = [floors[i % layouts] for i in range(num_envs)]
            sim = BatchSim(world, num_envs, seed, lidar_method, layouts=each)
    sim.reset()
    rng = np.random.default_rng(seed)
    cmds = [
        np.c_[rng.uniform(0, 0.22, num_envs), rng.uniform(-1.5, 1.5, num_envs)] for _ in range(32)
    ]

    def run(k: int) -> None:
        for j in range(k):
            sim.step(cmds[j & 31])
            done = sim.collided | sim.reached | sim.truncated
            if done.any():
                sim.reset(done)

    return run


def sim_rate(
    scenario: str = "env2-dynamic",
    beams: int = 24,
    num_envs: int = 1024,
    min_steps: int = 200_000,
    repeats: int = 3,
    seed: int = 0,
    lidar_method: str = "auto",
    layouts: int | None = None,
) -> float:
    """Env-steps/s of :class:`BatchSim` alone (kinematics, discs, collision, lidar, resets);
    ``layouts``: see :func:`sim_stepper`."""
    run = sim_stepper(scenario, beams, num_envs, seed, lidar_method, layouts)
    iters = max(10, min_steps // num_envs)
    run(iters)  # warm-up (compilation is cached on disk, but caches and threads need a start)
    return _median_rate(lambda: run(iters), iters * num_envs, repeats)


def timed_rate(run: Callable[[int], None], num_envs: int, seconds: float) -> float:
    """Env-steps/s of ``run`` (a :func:`sim_stepper`) over at least ``seconds`` of wall time.

    A fixed time, not a fixed number of steps: beside a busy process a collapsed thread pool
    can be 16x slower, and a fixed amount of work would then take minutes."""
    steps = 0
    t0 = time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        run(8)
        steps += 8
    return steps * num_envs / elapsed


def vector_env_stepper(scenario: str = "env2-dynamic", num_envs: int = 64) -> Callable[[int], None]:
    """``run(k)``: ``k`` steps of a fresh Gymnasium vector env under random but fixed actions
    (observations, rewards, autoreset); threads as :func:`sim_stepper`."""
    from deconav.envs.vector_env import DecoNavVectorEnv

    env = DecoNavVectorEnv(scenario, num_envs=num_envs, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [rng.integers(0, env.single_action_space.n, num_envs) for _ in range(32)]

    def run(k: int) -> None:
        for j in range(k):
            env.step(acts[j & 31])

    return run


def vector_env_rate(
    scenario: str = "env2-dynamic", num_envs: int = 64, min_steps: int = 200_000, repeats: int = 3
) -> float:
    """Env-steps/s through the Gymnasium vector API (observations, rewards, autoreset)."""
    run = vector_env_stepper(scenario, num_envs)
    iters = max(10, min_steps // num_envs)
    run(iters)
    return _median_rate(lambda: run(iters), iters * num_envs, repeats)


#: The busy measurements: (what, beams, num_envs); "sim" is BatchSim alone, "vector" the
#: Gymnasium vector API.
BUSY_CASES = (("sim", 24, 256), ("sim", 24, 1024), ("vector", 24, 64))


def busy_rates(seconds: float = 1.0, repeats: int = 3) -> list[dict[str, Any]]:
    """The simulator with this process's thread settings against one thread, quiet and beside
    one CPU-bound process that this starts and stops, on env2-dynamic (:data:`BUSY_CASES`).

    Both run in this process, alternated within each round (:func:`deconav.bench.busy.alternate`),
    so the ratios between them are fair to whatever else the machine runs; ``seconds`` per timed
    window (after a warm-up of the same length) bounds the time however slow a setting gets.
    """
    return [_busy_case(what, beams, n, seconds, repeats) for what, beams, n in BUSY_CASES]


def _busy_case(what: str, beams: int, n: int, seconds: float, repeats: int) -> dict[str, Any]:
    from deconav.bench.busy import alternate
    from deconav.sim import set_sim_threads

    def make() -> Callable[[int], None]:
        if what == "sim":
            return sim_stepper("env2-dynamic", beams, n)
        return vector_env_stepper("env2-dynamic", n)

    runs = {"configured": make()}
    previous = set_sim_threads(1)  # built now, the second one steps on the calling thread
    try:
        runs["one_thread"] = make()
    finally:
        set_sim_threads(previous)

    def measure(name: str, busy: bool) -> float:
        timed_rate(runs[name], n, seconds)  # warm-up (caches, and the competitor at full speed)
        return timed_rate(runs[name], n, seconds)

    res = alternate(measure, list(runs), repeats)
    row: dict[str, Any] = {"what": what, "beams": beams, "num_envs": n}
    for cond in ("quiet", "busy"):
        row[cond] = {name: res[name][cond] for name in runs}
        pairs = zip(
            res["configured"][f"{cond}_runs"], res["one_thread"][f"{cond}_runs"], strict=True
        )
        row[cond]["ratio"] = statistics.median(a / b for a, b in pairs)
    row["busy_vs_quiet"] = row["busy"]["configured"] / row["quiet"]["configured"]
    return row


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


def run_sim_bench(quick: bool = False, peer: bool = True, busy: bool = True) -> dict[str, Any]:
    """All ``deconav bench sim`` measurements as one JSON-able dict (``busy``: also
    :func:`busy_rates`)."""
    import numba

    from deconav.sim import threads

    steps = 50_000 if quick else 200_000
    repeats = 1 if quick else 3
    results: dict[str, Any] = {
        "machine": {
            "cpu": cpu_model(),
            "threads": numba.get_num_threads(),
            "threading_layer": numba.threading_layer(),
            "pool_defaults_applied": dict(threads.applied),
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
    results["site_layouts_b24_n256"] = site_layout_rates(quick, steps, repeats)
    results["vector_env_b24_n64"] = vector_env_rate("env2-dynamic", 64, steps, repeats)
    results["first_call_s"] = first_call_seconds(1 if quick else 3)
    if busy:
        results["busy"] = busy_rates(seconds=0.3 if quick else 1.0, repeats=1 if quick else 3)
    if peer:
        results["peer"] = _peer(results, quick)
    return results


def site_layout_rates(quick: bool, steps: int, repeats: int) -> dict[str, Any]:
    """site-static at B=24, N=256: every environment on a floor of its own (issue 23's bar:
    256 layouts) beside all on one floor, alternated in one run (``quick``: 32 floors)."""
    many = 32 if quick else 256
    rates: dict[str, list[float]] = {"layouts": [], "one_layout": []}
    for _ in range(repeats):
        for key, k in (("layouts", many), ("one_layout", 1)):
            rates[key].append(sim_rate("site-static", 24, 256, steps, 1, layouts=k))
    out = {key: statistics.median(v) for key, v in rates.items()}
    return {"num_layouts": many, **out, "ratio": out["layouts"] / out["one_layout"]}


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
        f"{results['machine']['threads']} threads, numba "
        f"{results['machine'].get('threading_layer', '?')} layer, deconav's pool defaults "
        f"{results['machine'].get('pool_defaults_applied', {})})",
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
        f"site-static, B=24, N=256, {results['site_layouts_b24_n256']['num_layouts']} floors: "
        f"{results['site_layouts_b24_n256']['layouts']:,.0f} steps/s (one floor in every env: "
        f"{results['site_layouts_b24_n256']['one_layout']:,.0f}, ratio "
        f"{results['site_layouts_b24_n256']['ratio']:.2f})",
        f"Gymnasium vector API, env2-dynamic, B=24, N=64:       "
        f"{results['vector_env_b24_n64']:,.0f} steps/s",
        f"first call in a new process (cache warm):             {results['first_call_s']:.2f} s",
    ]
    lines += _format_busy(results.get("busy", []))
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


def _format_busy(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return []
    lines = [
        "",
        "quiet and beside one busy process (started and stopped by the benchmark), env2-dynamic;",
        "alternated in one run, so the ratios hold while other work on the machine varies:",
        f"{'':>22} {'quiet':>11} {'1 thread':>11} {'ratio':>6} {'busy':>11} {'1 thread':>11} "
        f"{'ratio':>6}",
    ]
    for r in rows:
        q, b = r["quiet"], r["busy"]
        name = (
            f"{'BatchSim' if r['what'] == 'sim' else 'vector API'} B={r['beams']} N={r['num_envs']}"
        )
        lines.append(
            f"{name:>22} {q['configured']:>11,.0f} {q['one_thread']:>11,.0f} {q['ratio']:>6.2f} "
            f"{b['configured']:>11,.0f} {b['one_thread']:>11,.0f} {b['ratio']:>6.2f}"
        )
    return lines


def main(as_json: bool = False, quick: bool = False, peer: bool = True, busy: bool = True) -> None:
    results = run_sim_bench(quick=quick, peer=peer, busy=busy)
    print(json.dumps(results, indent=2) if as_json else format_table(results))
