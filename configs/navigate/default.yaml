# Episode runner.
sim: {}
success_distance: 0.1   # habitat-lab's Success: DistanceToGoal (to view points within 1 m of the object) < 0.1 m
