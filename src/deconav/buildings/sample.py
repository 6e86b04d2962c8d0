"""The sample buildings, written with the IfcOpenShell API (as IfcOpenHouse itself is a script):

- :func:`sample_flat`: a 12 m x 9 m two-storey flat, 8 rooms on the ground floor off a hall
  (living room, kitchen, two bedrooms, bathroom, WC, study, the hall), doors between them, a
  column, windows, furniture and a stair up to a loft whose floor has the stair void;
- :func:`office_storey`: a synthetic storey of ``nx x ny`` rooms, each with a door to its
  neighbours, a column at every wall crossing and furniture: thousands of elements, for timing
  the import.

``python -m deconav.buildings.sample flat.ifc`` (or ``--office NX NY office.ifc``) writes one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from deconav.buildings import authoring as A

EXTERIOR, INTERIOR, HEIGHT = 0.3, 0.12, 2.8

# (name, long name, (xmin, ymin, xmax, ymax)) between the wall axes of the ground floor.
FLAT_ROOMS = [
    ("G.01", "Living room", (0, 0, 5, 4)),
    ("G.02", "Kitchen", (5, 0, 8, 4)),
    ("G.03", "Bedroom 1", (8, 0, 12, 4)),
    ("G.04", "Hall", (0, 4, 12, 5.6)),
    ("G.05", "Bedroom 2", (0, 5.6, 4, 9)),
    ("G.06", "Bathroom", (4, 5.6, 6.5, 9)),
    ("G.07", "WC", (6.5, 5.6, 8, 9)),
    ("G.08", "Study", (8, 5.6, 12, 9)),
]


def _inner(rect, walls=INTERIOR):
    x0, y0, x1, y1 = rect
    h = 0.5 * walls
    return [(x0 + h, y0 + h), (x1 - h, y0 + h), (x1 - h, y1 - h), (x0 + h, y1 - h)]


def _outer_walls(model, storey, w: float, d: float):
    corners = [(0, 0), (w, 0), (w, d), (0, d)]
    return [
        A.add_wall(
            model, storey, corners[i], corners[(i + 1) % 4], EXTERIOR, HEIGHT, name=f"exterior {i}"
        )  # fmt: skip
        for i in range(4)
    ]


def sample_flat(path: str | Path) -> Path:
    """Write the sample flat to ``path`` (IFC4, metres) and return the path."""
    m = A.new_model([("Ground floor", 0.0), ("Loft", 3.0)])
    ground, loft = m.by_type("IfcBuildingStorey")
    south, east, north, west = _outer_walls(m, ground, 12, 9)
    A.add_door(m, west, along=9 - 5.3, width=1.0, name="entrance")  # into the hall, y 4.3-5.3
    for wall, along in (
        (south, 1.0),
        (south, 6.0),
        (south, 9.5),
        (north, 12 - 11),
        (north, 12 - 2.5),
    ):
        A.add_window(m, wall, along=along, width=1.2, sill=0.9, height=1.3)
    hall_south = A.add_wall(m, ground, (0, 4), (12, 4), INTERIOR, HEIGHT, name="hall south")
    hall_north = A.add_wall(m, ground, (0, 5.6), (12, 5.6), INTERIOR, HEIGHT, name="hall north")
    for along in (2.0, 6.0, 8.3):  # living room, kitchen, bedroom 1
        A.add_door(m, hall_south, along=along, width=0.9)
    for along in (1.5, 4.8, 6.9, 8.4):  # bedroom 2, bathroom, WC, study
        A.add_door(m, hall_north, along=along, width=0.9 if along != 6.9 else 0.8)
    living_kitchen = A.add_wall(m, ground, (5, 0), (5, 4), INTERIOR, HEIGHT)
    A.add_door(m, living_kitchen, along=2.2, width=0.9)
    A.add_wall(m, ground, (8, 0), (8, 4), INTERIOR, HEIGHT)
    for x in (4, 6.5, 8):
        A.add_wall(m, ground, (x, 5.6), (x, 9), INTERIOR, HEIGHT)
    A.add_column(m, ground, (2.5, 2.6), 0.35, HEIGHT, name="column")
    furniture = [
        ("sofa", (0.4, 0.4), (2.2, 0.9), 0.8),
        ("counter", (5.3, 0.3), (2.4, 0.6), 0.9),
        ("table", (6.0, 2.2), (1.2, 0.8), 0.75),
        ("bed 1", (10.0, 0.4), (1.6, 2.0), 0.5),
        ("bed 2", (0.4, 6.8), (1.6, 2.0), 0.5),
        ("bath", (4.2, 8.0), (1.7, 0.75), 0.55),
        ("desk", (10.5, 8.1), (1.3, 0.6), 0.75),
    ]
    for name, corner, size, top in furniture:
        A.add_box(m, ground, "IfcFurniture", corner, size, 0.0, top, name=name)
    A.add_stair(m, ground, (9.4, 4.1), width=0.9, going=0.2, rise=0.25, steps=12, name="stair")
    A.add_slab(m, ground, [(-0.15, -0.15), (12.15, -0.15), (12.15, 9.15), (-0.15, 9.15)], 0.25)
    for name, long_name, rect in FLAT_ROOMS:
        A.add_space(m, ground, _inner(rect), HEIGHT, name, long_name)
    _outer_walls(m, loft, 12, 9)
    A.add_slab(m, loft, [(-0.15, -0.15), (12.15, -0.15), (12.15, 9.15), (-0.15, 9.15)], 0.25,
               holes=[(9.4, 4.1, 11.8, 5.0)])  # fmt: skip
    A.add_space(m, loft, _inner((0, 0, 12, 9), EXTERIOR), HEIGHT, "L.01", "Loft")
    path = Path(path)
    m.write(str(path))
    return path


def office_storey(path: str | Path, nx: int = 20, ny: int = 20, size: float = 4.0) -> Path:
    """Write a storey of ``nx x ny`` rooms of ``size`` m (doors to every neighbour, a column at
    every wall crossing, a desk and a cupboard per room, a space per room) to ``path``."""
    m = A.new_model([("Office floor", 0.0)])
    storey = m.by_type("IfcBuildingStorey")[0]
    for j in range(ny + 1):  # walls along x, one per room side, a door unless on the facade
        for i in range(nx):
            wall = A.add_wall(m, storey, (i * size, j * size), ((i + 1) * size, j * size),
                              0.15, 3.0)  # fmt: skip
            if 0 < j < ny:
                A.add_door(m, wall, along=0.4 * size, width=0.9)
    for i in range(nx + 1):
        for j in range(ny):
            wall = A.add_wall(m, storey, (i * size, j * size), (i * size, (j + 1) * size),
                              0.15, 3.0)  # fmt: skip
            if 0 < i < nx:
                A.add_door(m, wall, along=0.4 * size, width=0.9)
    for i in range(nx + 1):
        for j in range(ny + 1):
            A.add_column(m, storey, (i * size, j * size), 0.3, 3.0)
    for i in range(nx):
        for j in range(ny):
            x, y = i * size, j * size
            A.add_box(m, storey, "IfcFurniture", (x + 0.3, y + 0.3), (1.4, 0.7), 0, 0.75)
            A.add_box(
                m, storey, "IfcFurniture", (x + size - 0.8, y + size - 1.5), (0.5, 1.2), 0, 2.0
            )
            A.add_space(m, storey, _inner((x, y, x + size, y + size), 0.15), 3.0,
                        f"{i:02d}.{j:02d}", f"Office {i}-{j}")  # fmt: skip
    path = Path(path)
    m.write(str(path))
    return path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="the .ifc file to write")
    p.add_argument("--office", nargs=2, type=int, metavar=("NX", "NY"), help="the office storey")
    args = p.parse_args(argv)
    path = office_storey(args.out, *args.office) if args.office else sample_flat(args.out)
    print(path)


if __name__ == "__main__":
    main()
