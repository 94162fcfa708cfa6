"""IIN metrics exactly as habitat-lab defines them (habitat/tasks/nav/nav.py).

- DistanceToGoal: geodesic distance to the nearest of the goal's view points.
- Success: STOP was called and DistanceToGoal < ``success_distance`` (habitat: 0.1 m; the view
  points already lie within 1 m of the object, the paper's tau_succ).
- SPL (Anderson et al. 2018): success * d0 / max(d0, L), d0 the geodesic DistanceToGoal at reset,
  L the sum of straight-line per-step displacements actually travelled. d0 = 0 (a start on a view
  point) is an error, as in habitat-lab, whose SPL.reset_metric divides 0 by max(0, 0): such an
  episode has no path to weigh, and generators exclude it (ours: ``min_geodesic_m``).
"""

from __future__ import annotations

import numpy as np

SUCCESS_DISTANCE = 0.1
NEAR_GOAL_M = 0.5  # ours, for reports: an episode that ends this close without success was lost at the goal


def distance_to_goal(sim, position, episode) -> float:
    return float(sim.geodesic_distance(position, episode.goal.view_point_positions()))


def path_length(trajectory) -> float:
    pts = np.asarray(trajectory, dtype=np.float64)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0


def steps_without_moving(trajectory) -> tuple[int, int]:
    """(steps after which the robot stood where it was before: turns, look-arounds, blocked moves; all steps)
    of a trajectory of per-step positions (ours, for reports)."""
    pts = np.asarray(trajectory, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return 0, 0
    return int((np.diff(pts, axis=0) == 0.0).all(axis=1).sum()), len(pts) - 1


def success(called_stop: bool, distance: float, success_distance: float = SUCCESS_DISTANCE) -> float:
    return float(bool(called_stop) and distance < success_distance)


def spl(is_success: float, d0: float, length: float) -> float:
    """success * d0 / max(d0, L); a ValueError for d0 <= 0 (see the module docstring)."""
    if not d0 > 0.0:
        raise ValueError(f"SPL is undefined for a start distance d0 = {d0} m (the episode starts on a goal view "
                         "point); habitat-lab fails such episodes too: drop it from the episode set")
    return float(is_success) * d0 / max(d0, length)
