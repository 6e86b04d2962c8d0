"""The largest worlds deconav builds, checked before anything is allocated (docs/limits.md).

Each limit is a real building's need with room to spare, not what a machine could hold: past
them a file is far more likely a typo (``resolution: 0.000001``) than a site, and building it
would take minutes or all memory before failing anyway.
"""

from __future__ import annotations

from pathlib import Path

from deconav.errors import ConfigError

MAX_MAP_CELLS = 4096 * 4096
"""Cells of a static map (16.8 M): a 200 m x 200 m floor at 5 cm, or 100 m x 100 m at 2.5 cm.
The map, its distance field and the lidar's copies take about 40 bytes a cell (0.7 GB here)."""

MAX_IMAGE_PIXELS = MAX_MAP_CELLS
"""Pixels of a map_server image: each becomes one cell."""

MAX_BEAMS = 4096
"""Lidar beams per scan: a 0.1-degree scanner has 3600."""

MAX_DISCS = 1024
"""Moving obstacles in a scenario, all groups together (a busy site has tens of workers)."""

MAX_WAYPOINTS = 1000
"""Waypoints of one patrol route."""

MAX_POLYGON_TESTS = 200_000_000
"""Cell-edge tests of one polygon or rectangle (cells of its bounding box x its corners): the
point-in-polygon test costs 20-70 ns each, so this is 4-15 s. A rectangle never reaches it
(4 corners x the map limit is 67 M); a 100-corner outline may cover 2 M cells (70 m x 70 m at
5 cm)."""

MAX_EPISODE_STEPS = 1_000_000
"""``episode.max_steps``: 55 hours of driving at the usual 0.2 s period."""


def check_at_most(
    value: float, limit: float, source: str | Path | None, field: str, what: str
) -> None:
    """Raise a :class:`ConfigError` naming ``field`` if ``value`` (of ``what``) exceeds ``limit``."""
    if value > limit:
        raise ConfigError(
            source, field, f"{value:,} {what}, more than the limit of {limit:,} (docs/limits.md)"
        )
