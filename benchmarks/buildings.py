"""The sample building and the import timing of docs/buildings.md.

    python benchmarks/buildings.py --out out/buildings [--office 20 20] [--repeats 3]

1. writes the sample flat (``deconav.buildings.sample``), imports its ground floor and checks
   that every room is reachable from every other for the robot's collision radius (deconav's
   geodesic field on the imported map), printing the room-to-room distances;
2. writes a synthetic office storey of NX x NY rooms (thousands of elements) and times its
   import, CPU seconds of the process (all threads) and wall seconds, median of the repeats.

The machine is shared, so wall time is reported beside the process's CPU time; on a quiet
machine the wall time of a single-threaded import is its CPU time.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from deconav.buildings.checks import room_distances
from deconav.buildings.command import import_map
from deconav.buildings.sample import office_storey, sample_flat
from deconav.envs.scenario import load_scenario


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def check_flat(out: Path) -> None:
    src = sample_flat(out / "flat.ifc")
    print(import_map(src, out / "flat"))
    sc = load_scenario(out / "flat" / "scenario.yaml")
    radius = sc.world.robot.collision_radius
    D = room_distances(sc.world.grid, [r.outline for r in sc.rooms], radius)
    names = [r.label for r in sc.rooms]
    print(f"\nroom-to-room geodesic distance (m) for a robot of radius {radius} m:\n")
    print("| from \\ to | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for name, row in zip(names, D, strict=True):
        print(f"| {name} | " + " | ".join(f"{d:.1f}" for d in row) + " |")
    print(f"\nevery room reachable from every other: {bool(np.isfinite(D).all())}")


def time_office(out: Path, nx: int, ny: int, repeats: int) -> None:
    src = out / f"office-{nx}x{ny}.ifc"
    if not src.is_file():
        office_storey(src, nx, ny)
    size = src.stat().st_size / 1e6
    cpu, wall = [], []
    for k in range(repeats):
        c0, w0 = _cpu(), time.perf_counter()
        line = import_map(src, out / f"office-{nx}x{ny}")
        cpu.append(_cpu() - c0)
        wall.append(time.perf_counter() - w0)
        print(f"run {k + 1}: cpu {cpu[-1]:.1f} s, wall {wall[-1]:.1f} s; {line}")
    print(
        f"\n{src.name} ({size:.1f} MB): import median cpu {statistics.median(cpu):.1f} s, "
        f"wall {statistics.median(wall):.1f} s over {repeats} runs; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/buildings")
    p.add_argument("--office", nargs=2, type=int, default=(20, 20), metavar=("NX", "NY"))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--skip-flat", action="store_true")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.skip_flat:
        check_flat(out)
    time_office(out, *args.office, args.repeats)


if __name__ == "__main__":
    main()
