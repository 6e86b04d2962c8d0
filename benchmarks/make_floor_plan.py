"""Make the shipped 20 m x 20 m floor plan (a ROS map_server YAML + PGM pair).

A 4 x 4 grid of 5 m rooms with 0.15 m walls, a 1 m doorway in every inner wall, and material
stacks in some rooms. Deterministic; rerun to regenerate
``src/deconav/scenarios/maps/floor20.{yaml,pgm}``:

    python benchmarks/make_floor_plan.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deconav.sim.grid import rasterize, save_map_server

OUT = Path(__file__).resolve().parents[1] / "src/deconav/scenarios/maps/floor20.yaml"


def floor_plan_shapes(rooms: int = 4, room: float = 5.0, wall: float = 0.15) -> list[dict]:
    size = rooms * room
    shapes: list[dict] = []
    half = size / 2
    for s in (-1, 1):  # outer walls
        shapes.append({"type": "rectangle", "center": [0, s * half], "size": [size + wall, wall]})
        shapes.append({"type": "rectangle", "center": [s * half, 0], "size": [wall, size + wall]})
    rng = np.random.default_rng(20)
    for k in range(1, rooms):
        c = -half + k * room
        for j in range(rooms):
            lo, hi = -half + j * room, -half + (j + 1) * room
            door = rng.uniform(lo + 1.0, hi - 2.0)
            for a, b in ((lo, door), (door + 1.0, hi)):  # a wall with a 1 m doorway
                shapes.append(
                    {"type": "segment", "start": [c, a], "end": [c, b], "thickness": wall}
                )
                shapes.append(
                    {"type": "segment", "start": [a, c], "end": [b, c], "thickness": wall}
                )
    for i in range(rooms):
        for j in range(rooms):
            if rng.random() < 0.6:
                cx = -half + (i + 0.5) * room + rng.uniform(-1.2, 1.2)
                cy = -half + (j + 0.5) * room + rng.uniform(-1.2, 1.2)
                w, h = rng.uniform(0.4, 1.0, 2)
                shapes.append({"type": "rectangle", "center": [cx, cy], "size": [w, h]})
    return shapes


if __name__ == "__main__":
    grid = rasterize((-10.2, -10.2, 10.2, 10.2), 0.05, floor_plan_shapes())
    save_map_server(grid, OUT)
    print(f"wrote {OUT} ({grid.shape[1]} x {grid.shape[0]} cells)")
