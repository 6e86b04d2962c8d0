# Paper, simulation environment 2 (Fig. 7, right), with moving obstacles: two workers walking
# fixed routes and two carts drifting around.
name: env2-dynamic
description: env2-static plus 4 moving discs (2 patrolling workers, 2 bouncing carts, 0.1-0.3 m/s)
extends: env2-static
moving_obstacles:
  - {motion: patrol, radius: 0.15, speed: [0.1, 0.3], waypoints: [[-0.6, -0.6], [1.2, -0.6]]}
  - {motion: patrol, radius: 0.15, speed: [0.1, 0.3], waypoints: [[-2.1, 0.6], [-0.7, 0.6]]}
  - {motion: bounce, radius: 0.15, speed: [0.1, 0.3], count: 2}
