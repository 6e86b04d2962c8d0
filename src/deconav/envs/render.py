"""Pictures of an environment: map, moving obstacles, lidar rays, the robot's trail and the goal.

Frames are drawn with matplotlib (Agg, no display needed) into RGB arrays, then written as a PNG
(the last frame) or an animated GIF with imageio.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def draw_frame(
    core,
    i: int = 0,
    trail: Sequence[tuple[float, float]] = (),
    paths: Sequence[np.ndarray] = (),
    title: str | None = None,
    size_px: int = 480,
) -> np.ndarray:
    """RGB image ``(H, W, 3)`` of environment ``i`` of a :class:`~deconav.envs.core.NavCore`.

    Args:
        core: the environments' core (``env.core`` of a DecoNavEnv or DecoNavVectorEnv).
        i: which environment.
        trail: the robot's past ``(x, y)`` positions.
        paths: planned paths to overlay (each an ``(K, 2)`` array), newest last.
        title: text above the map.
        size_px: image edge in pixels.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    sim = core.sim
    grid = core.world.grid
    dpi = 100
    fig, ax = plt.subplots(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    ax.imshow(
        np.where(grid.occupied, 0.15, 1.0), origin="lower", extent=grid.extent, cmap="gray",
        vmin=0, vmax=1, interpolation="nearest",
    )  # fmt: skip
    _label_rooms(ax, getattr(getattr(core, "scenario", None), "rooms", ()))
    x, y, th = sim.pose[i]
    # Lidar rays from the robot to each return.
    angles = th + core.world.lidar.offsets
    r = sim.ranges[i].astype(np.float64)
    hit = r < core.world.lidar.range_max - 1e-6
    ex, ey = x + r * np.cos(angles), y + r * np.sin(angles)
    for k in range(len(r)):
        ax.plot([x, ex[k]], [y, ey[k]], color="tab:red" if hit[k] else "tab:orange",
                lw=0.5, alpha=0.5)  # fmt: skip
    ax.scatter(ex[hit], ey[hit], s=4, color="tab:red", zorder=3)
    for m in range(sim.disc_pos.shape[1]):
        if sim.disc_active[i, m]:
            cx, cy = sim.disc_pos[i, m]
            ax.add_patch(Circle((cx, cy), sim.disc_radius[i, m], color="tab:blue", alpha=0.8))
    for j, p in enumerate(paths):
        p = np.asarray(p)
        if len(p):
            last = j == len(paths) - 1
            ax.plot(p[:, 0], p[:, 1], "--", color="tab:purple", lw=1.5 if last else 0.6,
                    alpha=1.0 if last else 0.3)  # fmt: skip
    if len(trail):
        t = np.asarray(trail)
        ax.plot(t[:, 0], t[:, 1], color="tab:green", lw=1.5)
    gx, gy = sim.goal[i]
    ax.add_patch(
        Circle((gx, gy), core.world.episode.goal_tolerance, fill=False, color="gold", lw=2)
    )
    ax.plot(gx, gy, marker="*", color="gold", markersize=14, markeredgecolor="k")
    ax.add_patch(Circle((x, y), core.world.robot.collision_radius, color="tab:green", alpha=0.6))
    ax.plot([x, x + 0.3 * np.cos(th)], [y, y + 0.3 * np.sin(th)], color="k", lw=2)
    ax.set_xlim(grid.extent[0], grid.extent[1])
    ax.set_ylim(grid.extent[2], grid.extent[3])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout(pad=0.3)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def _label_rooms(ax, rooms) -> None:
    """Each room's outline (faint) and its name at its label point (an imported building)."""
    for room in rooms:
        xs, ys = zip(*room.outline, room.outline[0], strict=True)
        ax.plot(xs, ys, color="tab:cyan", lw=0.6, alpha=0.5, zorder=1)
        ax.text(*room.label_at, room.label, fontsize=6, ha="center", va="center", color="0.2",
                zorder=2, clip_on=True, bbox={"boxstyle": "round,pad=0.15", "fc": "white",
                                              "ec": "none", "alpha": 0.75})  # fmt: skip


def save_frames(frames: Sequence[np.ndarray], out: str | Path, fps: int = 10) -> Path:
    """Write frames as an animated ``.gif`` or the last frame as a ``.png``."""
    import imageio.v3 as iio

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        iio.imwrite(out, np.stack(frames), duration=1000 / fps, loop=0)
    elif out.suffix.lower() == ".png":
        iio.imwrite(out, frames[-1])
    else:
        raise ValueError(f"{out}: use a .gif or .png file name")
    return out
