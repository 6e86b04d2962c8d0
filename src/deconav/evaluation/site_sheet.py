"""``deconav sites``: a contact sheet of a site scenario's layouts, one per seed.

The known plan (walls, columns) is drawn black, the clutter orange, material that drops
mid-episode as dashed circles, and each worker's or cart's route as a thin line with its work
spots as dots.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np

from deconav.envs.scenario import load_scenario
from deconav.envs.sites import check_episode_seed, episode_scenario
from deconav.errors import DecoNavError

MAX_SIDE = 8
"""Largest contact sheet: 8 x 8 layouts."""


def parse_grid(text: str) -> tuple[int, int]:
    """``"4x3"`` -> (4 columns, 3 rows); a clear error otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not m or not (1 <= int(m[1]) <= MAX_SIDE and 1 <= int(m[2]) <= MAX_SIDE):
        raise DecoNavError(f"--grid {text}: expected COLSxROWS, each 1..{MAX_SIDE}, e.g. 4x4")
    return int(m[1]), int(m[2])


def contact_sheet(
    scenario: str = "site-dynamic",
    seed: int = 0,
    grid: tuple[int, int] = (4, 4),
    out: str | Path = "sites.png",
    cell_px: int = 300,
) -> tuple[Path, float]:
    """Draw the layouts of seeds ``seed .. seed + cols * rows - 1`` of ``scenario`` into the
    PNG ``out``.

    Args:
        scenario: a site scenario (a layout per episode seed): name or YAML path.
        seed: the first layout's seed.
        grid: ``(columns, rows)`` of the sheet.
        out: the PNG file to write.
        cell_px: edge of one layout's picture in pixels.

    Returns the PNG's path and the median CPU time to generate one layout (ms).
    """
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise DecoNavError(f"{out}: --out must end in .png")
    if not out.parent.exists():
        raise DecoNavError(f"{out}: directory {out.parent} does not exist")
    check_episode_seed(seed)
    sc = load_scenario(scenario)
    if sc.site is None:
        raise DecoNavError(
            f"{scenario}: not a site scenario (its layout is fixed); use one with "
            "map: {generator: site} or a clutter section, e.g. site-static"
        )
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cols, rows = grid
    layouts, times = [], []
    for k in range(cols * rows):
        t0 = time.process_time()  # CPU time: a busy host shares the cores
        layouts.append(episode_scenario(sc, seed + k))
        times.append(time.process_time() - t0)
    half = max(max(abs(v) for v in e.world.grid.extent) for e in layouts)
    dpi = 100
    fig, axes = plt.subplots(rows, cols, figsize=(cols * cell_px / dpi, rows * cell_px / dpi),
                             dpi=dpi, squeeze=False)  # fmt: skip
    for k, (ax, e) in enumerate(zip(axes.ravel(), layouts, strict=True)):
        _draw_layout(ax, e, half)
        w, h = e.layout.plan.width, e.layout.plan.height
        ax.set_title(f"seed {seed + k}: {w:.1f} x {h:.1f} m", fontsize=8)
    fig.suptitle(f"{sc.name}: plan (black), clutter (orange), drops (dashed), routes (blue)",
                 fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out, 1e3 * float(np.median(times))


def _draw_layout(ax, e, half: float) -> None:
    """One layout on ``ax``, on a square of side ``2 half`` m (the same scale for all)."""
    from matplotlib.patches import Circle

    lay = e.layout
    img = np.ones((*lay.grid.shape, 3))
    img[lay.grid.occupied & ~lay.plan.occupied] = (0.93, 0.55, 0.15)
    img[lay.plan.occupied] = (0.1, 0.1, 0.1)
    ax.imshow(img, origin="lower", extent=lay.grid.extent, interpolation="nearest")
    for it in lay.drops:
        s = it.shapes[0]
        ax.add_patch(Circle(s["center"], s["radius"], fill=False, ls="--", lw=0.8,
                            color="tab:brown"))  # fmt: skip
    for d in e.world.discs:
        if d.motion != "patrol" or d.speed[1] == 0:
            continue
        pts = np.array([*d.waypoints, d.waypoints[0]])
        ax.plot(pts[:, 0], pts[:, 1], lw=0.7, color="tab:blue", alpha=0.8)
        # Work spots: where the route repeats a point (a pause).
        same = np.all(np.diff(pts, axis=0) == 0, axis=1)
        spots = pts[:-1][same]
        ax.scatter(spots[:, 0], spots[:, 1], s=9, color="tab:blue", zorder=3)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_aspect("equal")
