# A user's own plan as it looks during construction: the 20 m floor plan of floor20-static
# (a ROS map_server file) with a clutter layer and workers drawn per episode seed.
name: floor20-construction
description: floor20-static with clutter and workers drawn per episode seed
extends: floor20-static
clutter:
  narrowest_passage: 0.7
crowd:
  workers: [2, 4]
  drops: [0, 2]
