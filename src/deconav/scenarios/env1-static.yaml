# Paper, simulation environment 1 (Fig. 7, left), static.
name: env1-static
description: 4 m x 4 m walled room with four 0.4 m square blocks at (+-0.8, +-0.8) m
map:
  resolution: 0.025
  bounds: [-2.1, -2.1, 2.1, 2.1]      # xmin, ymin, xmax, ymax (m)
  shapes:
    # Outer walls: inner faces at +-2.0 m, 0.1 m thick.
    - {type: rectangle, center: [0.0, 2.05], size: [4.2, 0.1]}
    - {type: rectangle, center: [0.0, -2.05], size: [4.2, 0.1]}
    - {type: rectangle, center: [2.05, 0.0], size: [0.1, 4.2]}
    - {type: rectangle, center: [-2.05, 0.0], size: [0.1, 4.2]}
    # Material blocks.
    - {type: rectangle, center: [0.8, 0.8], size: [0.4, 0.4]}
    - {type: rectangle, center: [-0.8, 0.8], size: [0.4, 0.4]}
    - {type: rectangle, center: [0.8, -0.8], size: [0.4, 0.4]}
    - {type: rectangle, center: [-0.8, -0.8], size: [0.4, 0.4]}
episode:
  dt: 0.2
  max_steps: 400          # 80 s; the longest optimal path here is about 5 m, 23 s at full speed
  min_goal_distance: 1.5
