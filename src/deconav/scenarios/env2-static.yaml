# Paper, simulation environment 2 (Fig. 7, right), static: a maze-like room where the straight
# line to the goal is often blocked. Most passages are 0.5 m wide or more; the two diagonal gaps
# between the centre wall's ends and the x = +-1 m walls are 0.44 m, for a collision diameter
# of 0.4 m (0.2 m from the robot centre).
name: env2-static
description: 5 m x 5 m walled room with 1 m inner wall pieces and six blocks, maze-like
map:
  resolution: 0.025
  bounds: [-2.6, -2.6, 2.6, 2.6]
  shapes:
    # Outer walls: inner faces at +-2.5 m.
    - {type: rectangle, center: [0.0, 2.55], size: [5.2, 0.1]}
    - {type: rectangle, center: [0.0, -2.55], size: [5.2, 0.1]}
    - {type: rectangle, center: [2.55, 0.0], size: [0.1, 5.2]}
    - {type: rectangle, center: [-2.55, 0.0], size: [0.1, 5.2]}
    # Inner wall pieces, 1 m long, 0.1 m thick.
    - {type: segment, start: [-2.5, 1.0], end: [-1.5, 1.0], thickness: 0.1}
    - {type: segment, start: [1.5, -1.0], end: [2.5, -1.0], thickness: 0.1}
    - {type: segment, start: [0.0, 1.5], end: [0.0, 2.5], thickness: 0.1}
    - {type: segment, start: [0.0, -2.5], end: [0.0, -1.5], thickness: 0.1}
    - {type: segment, start: [-0.5, 0.0], end: [0.5, 0.0], thickness: 0.1}
    - {type: segment, start: [-1.0, -1.2], end: [-1.0, -0.2], thickness: 0.1}
    - {type: segment, start: [1.0, 0.2], end: [1.0, 1.2], thickness: 0.1}
    # Material blocks, 0.4 m square.
    - {type: rectangle, center: [-1.7, -1.7], size: [0.4, 0.4]}
    - {type: rectangle, center: [1.7, 1.7], size: [0.4, 0.4]}
    - {type: rectangle, center: [-1.6, 0.1], size: [0.4, 0.4]}
    - {type: rectangle, center: [1.6, -0.1], size: [0.4, 0.4]}
    - {type: rectangle, center: [-0.6, 1.5], size: [0.4, 0.4]}
    - {type: rectangle, center: [0.6, -1.5], size: [0.4, 0.4]}
episode:
  dt: 0.2
  max_steps: 600          # 120 s; optimal paths here are at most about 8 m, 36 s at full speed
  min_goal_distance: 2.0
