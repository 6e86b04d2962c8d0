"""The full profile's wall clock on N machines, on paper: the recorded wall clocks of
``benchmarks/results/reproduce-full`` (each job's ``job.json``) list-scheduled the way the Ray
backend orders jobs (longest first among those whose inputs are done) on machines of 2 cores.

    python benchmarks/cluster_schedule.py [--cores-per-machine 2]
"""

from __future__ import annotations

import argparse
import heapq
import json
from pathlib import Path

from deconav.evaluation.jobs import ready, waits_for
from deconav.evaluation.reproduce import PROFILES, Layout, build_jobs

ROOT = Path(__file__).resolve().parent / "results" / "reproduce-full"


def wall_clock(jobs, wall: dict[str, float], slots: int) -> float:
    """Seconds until the last job ends when ``slots`` jobs run at once."""
    deps = waits_for(jobs)
    todo = sorted(jobs, key=lambda j: -j.cost)
    t, running, done = 0.0, [], set()
    while todo or running:
        for job in ready(todo, deps, done)[: slots - len(running)]:
            todo.remove(job)
            heapq.heappush(running, (t + wall[job.name], job.name))
        t, name = heapq.heappop(running)
        done.add(name)
    return t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores-per-machine", type=int, default=2)
    cores = parser.parse_args().cores_per_machine
    jobs = build_jobs(PROFILES["full"], Layout(ROOT))
    wall = {}
    for job in jobs:
        mark = Path(job.workdir) / "job.json"
        if mark.is_file():
            wall[job.name] = json.loads(mark.read_text())["wall_time_s"]
    jobs = [j for j in jobs if j.name in wall]
    print(f"{len(jobs)} jobs, {sum(wall.values()) / 3600:.1f} h of CPU, longest job "
          f"{max(wall.values()) / 3600:.2f} h")  # fmt: skip
    for machines in (1, 2, 4, 8, 16, 32):
        hours = wall_clock(jobs, wall, machines * cores) / 3600
        print(f"{machines:3d} machines of {cores} cores: {hours:.2f} h")


if __name__ == "__main__":
    main()
