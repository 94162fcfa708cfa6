"""Shortest action sequences on the agent's lattice of (position, heading) states.

The robot's actions move it on a lattice: MOVE_FORWARD by the simulator's step along its heading (where
the navigation grid lets the segment through), TURN_LEFT / TURN_RIGHT by its turn angle. A* over that
lattice, each action costing one step and the FMM geodesic distance to the goal's view points as the
heuristic, finds what the shortest-path oracle follows, and tells the episode generator whether a start
can reach its goal by the robot's own actions (a start boxed in by furniture cannot, though its cell is
navigable).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from .. import geometry
from ..task import Action


def lattice_path(nav, xz: np.ndarray, yaw: float, ends_xz: np.ndarray, step_m: float, turn_deg: float,
                 success_distance: float, max_expansions: int = 400_000, greed: float = 1.3,
                 field: np.ndarray | None = None) -> list[Action] | None:
    """The actions, STOP last, that bring a robot at ``xz`` facing ``yaw`` within ``success_distance`` (geodesic)
    of ``ends_xz`` on ``nav``; None when the search exhausts the lattice or ``max_expansions`` states.
    ``greed`` weights the heuristic (weighted A*: slightly longer paths for far fewer expansions); ``field``
    is ``nav.distance_field(ends_xz)`` when the caller has it."""
    field = nav.distance_field(ends_xz) if field is None else field
    turn = math.radians(turn_deg)
    n_head = int(round(2 * math.pi / turn))

    def h(p):
        r, c = nav.to_cell(p)
        d = field[r, c] if nav.inside(r, c) else math.inf
        return max(d - success_distance, 0.0) / step_m

    def key(p, k):
        return round(p[0], 4), round(p[1], 4), k % n_head

    xz = np.asarray(xz, np.float64)
    frontier = [(h(xz), 0, 0, (xz, 0))]
    parents = {key(xz, 0): None}
    tie = 0
    while frontier and tie < max_expansions:
        _, g, _, (p, k) = heapq.heappop(frontier)
        if nav.geodesic_distance(p, ends_xz) < success_distance:
            actions, node = [], key(p, k)
            while parents[node] is not None:
                node, a = parents[node]
                actions.append(a)
            return actions[::-1] + [Action.STOP]
        moves = [(Action.TURN_LEFT, p, k + 1), (Action.TURN_RIGHT, p, k - 1)]
        q = p + step_m * geometry.yaw_forward(yaw + k * turn)[[0, 2]]
        if nav.segment_free(p, q):
            moves.append((Action.MOVE_FORWARD, q, k))
        for a, q, kk in moves:
            kq = key(q, kk)
            if kq in parents:
                continue
            parents[kq] = (key(p, k), a)
            tie += 1
            heapq.heappush(frontier, (g + 1 + greed * h(q), g + 1, tie, (q, kk % n_head)))
    return None
