"""A site evaluation against a fixed-map one (issue 23's bar: within 2x the time).

    python benchmarks/site_eval.py [--model models/env2-static/ppo-sca] [--episodes 1000]
        [--rounds 3] [--scenario site-static] [--peer-seed 1000000016] [--busy] [--json FILE]

The peer is the same evaluation (same model, same episode seeds, same episode settings) on one
floor of the scenario: floor ``--peer-seed`` (default: 7.5 x 9.4 m, the median area of the first
60 held-out floors) written as a map_server file with a scenario of
its own, so both runs drive episodes of the same kind and only the site run draws a floor per
episode. Each run is ``deconav.evaluation.evaluate`` in a fresh process (imports and the numba
cache load outside the timing): per round the peer, the site evaluation with an empty floor
cache (the first run: every floor generated) and again (the floors read from the cache);
printed per run: wall seconds, CPU seconds of the process and of its finished children (the
floor workers), the env-steps. The host is shared, so read the ratios of the medians.
``--busy``: every run beside one CPU-bound process (a user's laptop running something else).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from deconav.bench.busy import busy_competitor
from deconav.envs import load_scenario
from deconav.envs.layouts import FLOOR_CACHE
from deconav.envs.sites import HELD_OUT_SEED, episode_scenario
from deconav.sim.grid import save_map_server

RUN = r"""
import json, resource, sys, time
from deconav.evaluation.evaluate import evaluate
scenario, model, episodes, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
evaluate(scenario, model, episodes=2, seed=seed + 10**6)   # kernels loaded, not timed
kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
w0, c0 = time.perf_counter(), time.process_time()
ev = evaluate(scenario, model, episodes=episodes, seed=seed)
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
kid_cpu = kids.ru_utime + kids.ru_stime - kids0.ru_utime - kids0.ru_stime
s = ev.summary()
print(json.dumps({"wall": wall, "cpu": cpu, "children_cpu": kid_cpu,
                  "steps": int(ev.episodes.steps.sum()), "success": s["success_rate"]}))
"""


def one_floor_scenario(name: str, seed: int, where: Path) -> Path:
    """Floor ``seed`` of scenario ``name`` as a fixed scenario YAML (map_server map) in
    ``where``, with the scenario's robot, lidar and episode settings."""
    sc = load_scenario(name)
    ep = episode_scenario(sc, seed)
    save_map_server(ep.world.grid, where / "floor.yaml")
    raw = yaml.safe_load(Path(sc.source).read_text())
    peer = {
        "name": f"{name}-one-floor",
        "description": f"floor {seed} of {name}, fixed",
        "map": {"map_server": "floor.yaml"},
        **{k: raw[k] for k in ("robot", "lidar", "episode") if k in raw},
    }
    path = where / "peer.yaml"
    path.write_text(yaml.safe_dump(peer, sort_keys=False))
    return path


def timed(scenario: str, model: str, episodes: int, seed: int, cache: str, busy: bool) -> dict:
    env = {**os.environ, FLOOR_CACHE: cache}
    with busy_competitor() if busy else contextlib.nullcontext():
        out = subprocess.run(
            [sys.executable, "-c", RUN, scenario, model, str(episodes), str(seed)],
            check=True, capture_output=True, text=True, env=env,
        )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/env2-static/ppo-sca")
    ap.add_argument("--scenario", default="site-static")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=HELD_OUT_SEED)
    ap.add_argument("--peer-seed", type=int, default=HELD_OUT_SEED + 16)  # median floor area
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--busy", action="store_true", help="beside one CPU-bound process")
    ap.add_argument("--json", help="write the runs and the ratios to this file")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        peer = str(one_floor_scenario(args.scenario, args.peer_seed, Path(tmp)))
        labels = ("one floor", f"{args.scenario} (first run)", f"{args.scenario} (cached)")
        runs: dict[str, list[dict]] = {k: [] for k in labels}
        for r in range(args.rounds):
            cache = Path(tmp) / f"floors-{r}"  # empty: the first site run generates
            for label, sc in zip(labels, (peer, args.scenario, args.scenario), strict=True):
                res = timed(sc, args.model, args.episodes, args.seed, str(cache), args.busy)
                runs[label].append(res)
                print(label, json.dumps(res), flush=True)
    med = {k: {m: statistics.median(r[m] for r in v) for m in ("wall", "cpu", "children_cpu")}
           for k, v in runs.items()}  # fmt: skip
    fixed = med["one floor"]
    ratios = {}
    for label in labels[1:]:
        site = med[label]
        cpu = (site["cpu"] + site["children_cpu"]) / (fixed["cpu"] + fixed["children_cpu"])
        ratios[label] = {"wall": site["wall"] / fixed["wall"], "cpu": cpu}
        print(
            f"medians of {args.rounds}: {label} wall {site['wall']:.1f} s, CPU "
            f"{site['cpu']:.1f} + {site['children_cpu']:.1f} s (floor workers); one floor wall "
            f"{fixed['wall']:.1f} s, CPU {fixed['cpu']:.1f} s; ratios: wall "
            f"{site['wall'] / fixed['wall']:.2f}, CPU {cpu:.2f}, CPU of the main process "
            f"{site['cpu'] / fixed['cpu']:.2f}"
        )

    if args.json:
        out = {"args": vars(args), "runs": runs, "medians": med, "ratios": ratios,
               "load_average": os.getloadavg()}  # fmt: skip
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
