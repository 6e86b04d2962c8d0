# A user-style scenario: a ROS map_server floor plan (20 m x 20 m apartment floor, 16 rooms with
# 1 m doorways and material stacks) with the default TurtleBot3 robot and lidar.
name: floor20-static
description: 20 m x 20 m apartment floor plan read from a ROS map_server file (16 rooms)
map:
  map_server: maps/floor20.yaml
episode:
  dt: 0.2
  max_steps: 2000
  min_goal_distance: 4.0
