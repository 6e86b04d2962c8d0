# Procedural construction floors (issue 23): every episode seed draws its own floor, 4-12 m a
# side, rooms split by partitions with 0.8-1.2 m doors, sometimes a corridor and columns on a
# structural grid, then clutter: pallets, stacks, sheets on the walls, scaffolds, buckets,
# cable drums, an unfinished partition. Seeds >= 1_000_000_000 are held out for testing.
# Parameters and guarantees: docs/sites.md.
name: site-static
description: a generated construction floor per episode seed (4-12 m, rooms, doors, clutter)
map:
  generator: site
  size: [4.0, 12.0]
  resolution: 0.05
  door_width: [0.8, 1.2]
clutter:
  narrowest_passage: 0.7
episode:
  dt: 0.2
  max_steps: 1500         # 300 s: the longest routes on a 12 m floor are about 25 m
  min_goal_distance: 2.5
