# Paper, simulation environment 1 (Fig. 7, left), with moving obstacles (workers, carts).
name: env1-dynamic
description: env1-static plus 3 moving discs (radius 0.15 m, 0.1-0.3 m/s) bouncing off walls
extends: env1-static
moving_obstacles:
  - {motion: bounce, radius: 0.15, speed: [0.1, 0.3], count: 3}
