"""The oracle agent: follows the shortest action sequence to the goal's view points and stops.

It reads the simulator's navigability and the episode's view points (privileged), and plans with
A* over the agent's reachable lattice of (position, heading) states, actions costing one step and
the FMM geodesic distance as the heuristic. SR = 1.0 and SPL close to 1 are what it must reach: less
is a bug in the simulator, the episodes or the metrics.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from splatsearch import geometry
from splatsearch.task import Action, EpisodeReport

from .metrics import SUCCESS_DISTANCE


class OracleFactory:
    """``(sim, episode) -> OracleAgent``, picklable for worker processes (``navigate run --agent oracle``)."""

    def __init__(self, success_distance: float = SUCCESS_DISTANCE):
        self.success_distance = success_distance

    def __call__(self, sim, episode):
        return OracleAgent(sim, episode, self.success_distance)


class OracleAgent:
    name = "oracle"

    def __init__(self, sim, episode, success_distance: float = SUCCESS_DISTANCE, max_expansions: int = 100_000,
                 greed: float = 1.3):
        self.sim, self.success_distance, self.max_expansions = sim, success_distance, max_expansions
        self.greed = greed  # weighted A*: a little suboptimality for far fewer expansions
        self.plan: list[Action] = []
        self.expected: tuple | None = None
        self.ends = episode.goal.view_point_positions()[:, [0, 2]]

    def reset(self, goal_image=None, category=None, goal_observation=None) -> None:
        self.field = self.sim.nav.distance_field(self.ends)
        self.plan, self.expected = [], None

    def close(self) -> None:
        pass

    def episode_report(self) -> EpisodeReport:
        return EpisodeReport()

    def _reached(self, xz) -> bool:
        return self.sim.nav.geodesic_distance(xz, self.ends) < self.success_distance

    def _search(self, xz: np.ndarray, yaw: float) -> list[Action]:
        nav, step = self.sim.nav, self.sim.forward_step_m
        turn = math.radians(self.sim.turn_deg)
        n_head = int(round(2 * math.pi / turn))

        def h(p):
            r, c = nav.to_cell(p)
            d = self.field[r, c] if nav.inside(r, c) else math.inf
            return max(d - self.success_distance, 0.0) / step

        start = (xz, 0)
        key = lambda p, k: (round(p[0], 4), round(p[1], 4), k % n_head)  # noqa: E731
        frontier = [(h(xz), 0, 0, start)]
        parents = {key(xz, 0): None}
        tie = 0
        while frontier and tie < self.max_expansions:
            _, g, _, (p, k) = heapq.heappop(frontier)
            if self._reached(p):
                actions, node = [], key(p, k)
                while parents[node] is not None:
                    node, a = parents[node]
                    actions.append(a)
                return actions[::-1] + [Action.STOP]
            fwd = geometry.yaw_forward(yaw + k * turn)[[0, 2]]
            moves = [(Action.TURN_LEFT, p, k + 1), (Action.TURN_RIGHT, p, k - 1)]
            q = p + step * fwd
            if nav.segment_free(p, q):
                moves.append((Action.MOVE_FORWARD, q, k))
            for a, q, kk in moves:
                kq = key(q, kk)
                if kq in parents:
                    continue
                parents[kq] = (key(p, k), a)
                tie += 1
                heapq.heappush(frontier, (g + 1 + self.greed * h(q), g + 1, tie, (q, kk % n_head)))
        return [Action.STOP]  # unreachable: give up where we are

    def act(self, obs) -> Action:
        s = self.sim.state
        here = (tuple(np.round(s.position, 6)), round(s.yaw, 6))
        if not self.plan or here != self.expected:
            self.plan = self._search(s.position[[0, 2]].copy(), s.yaw)
        a = self.plan.pop(0)
        # where the plan expects the agent after this action, to detect drift and replan
        pos, yaw = s.position.copy(), s.yaw
        if a == Action.MOVE_FORWARD:
            pos = np.asarray(pos, np.float64) + self.sim.forward_step_m * geometry.yaw_forward(yaw)
        elif a in (Action.TURN_LEFT, Action.TURN_RIGHT):
            sign = 1.0 if a == Action.TURN_LEFT else -1.0
            yaw = geometry.wrap_angle(yaw + sign * math.radians(self.sim.turn_deg))
        self.expected = (tuple(np.round(pos, 6)), round(yaw, 6))
        return a
