# The generalisation suite's floor plan (issue 23): floor20-static with start and goal at
# least 10 m apart (straight line), so every episode crosses several rooms and doors.
name: floor20-far
description: floor20-static with start and goal at least 10 m apart (generalisation suite)
extends: floor20-static
episode:
  min_goal_distance: 10.0
