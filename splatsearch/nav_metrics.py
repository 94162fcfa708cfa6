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


#: What each step did, one character a step in an episode's ``step_codes`` (ours, for reports): M moved forward,
#: B a forward step that left the robot where it was (blocked), L / R turned, S stopped.
STEP_CODES = {"M": "moved", "B": "blocked", "L": "turned left", "R": "turned right", "S": "stop"}
MOVED_M = 0.01  # a forward step that moved the robot less than this was blocked


def step_code(action_name: str, before_xz, after_xz) -> str:
    """The :data:`STEP_CODES` character of one step: its action (``MOVE_FORWARD``, ``TURN_LEFT``, ``TURN_RIGHT``,
    ``STOP``) and whether a forward step moved the robot (positions x, z before and after)."""
    if action_name == "MOVE_FORWARD":
        moved = float(np.linalg.norm(np.asarray(after_xz, np.float64) - np.asarray(before_xz, np.float64)))
        return "M" if moved >= MOVED_M else "B"
    return {"TURN_LEFT": "L", "TURN_RIGHT": "R", "STOP": "S"}[action_name]


#: What each step was for, one character a step in an episode's ``agent_step_phases`` (ours, for reports): the
#: initial look-around, the way to a frontier (Eq. 9-10), IEVE's approach to an ambiguous candidate, a visit to an
#: unverified candidate once no frontier is left, the way to the matched goal (EP), and the STOP.
STEP_PHASES = {"l": "look around", "f": "frontier", "a": "approach", "v": "verify", "g": "to the goal", "s": "stop"}


def still_by_phase(codes: list[str], phases: list[str]) -> dict[str, float] | None:
    """Of all steps of the episodes (their ``step_codes`` and ``agent_step_phases``, one character a step each),
    the share that left the robot where it was (any code but M) in each :data:`STEP_PHASES` phase; None for
    no steps. An episode whose two strings differ in length is refused."""
    pairs = []
    for c, ph in zip(codes, phases):
        if len(c) != len(ph):
            raise ValueError(f"step_codes ({len(c)}) and step phases ({len(ph)}) differ in length")
        pairs += zip(c, ph)
    if not pairs:
        return None
    return {name: sum(code != "M" and p == k for code, p in pairs) / len(pairs) for k, name in STEP_PHASES.items()}


def step_shares(codes: list[str]) -> dict[str, float] | None:
    """The share of all steps of ``codes`` (episodes' ``step_codes``) of each kind of :data:`STEP_CODES`, and
    ``still``: the steps that left the robot where it was (everything but M); None for no steps."""
    joined = "".join(codes)
    if not joined:
        return None
    shares = {name: joined.count(c) / len(joined) for c, name in STEP_CODES.items()}
    return {**shares, "still": 1.0 - shares["moved"]}


def success(called_stop: bool, distance: float, success_distance: float = SUCCESS_DISTANCE) -> float:
    return float(bool(called_stop) and distance < success_distance)


def spl(is_success: float, d0: float, length: float) -> float:
    """success * d0 / max(d0, L); a ValueError for d0 <= 0 (see the module docstring)."""
    if not d0 > 0.0:
        raise ValueError(f"SPL is undefined for a start distance d0 = {d0} m (the episode starts on a goal view "
                         "point); habitat-lab fails such episodes too: drop it from the episode set")
    return float(is_success) * d0 / max(d0, length)
