"""The oracle agent: follows the shortest action sequence to the goal's view points and stops.

It reads the simulator's navigability and the episode's view points (privileged), and plans with
A* over the agent's reachable lattice of (position, heading) states
(:func:`splatsearch.sim.lattice.lattice_path`). SR = 1.0 and SPL close to 1 are what it must reach: less
is a bug in the simulator, the episodes or the metrics.
"""

from __future__ import annotations

import math

import numpy as np

from splatsearch import geometry
from splatsearch.sim.lattice import lattice_path
from splatsearch.task import Action, EpisodeReport

from .nav_metrics import SUCCESS_DISTANCE


class OracleFactory:
    """``(sim, episode) -> OracleAgent``, picklable for worker processes (``navigate run --agent oracle``)."""

    def __init__(self, success_distance: float = SUCCESS_DISTANCE):
        self.success_distance = success_distance

    def __call__(self, sim, episode):
        return OracleAgent(sim, episode, self.success_distance)


class OracleAgent:
    name = "oracle"

    def __init__(self, sim, episode, success_distance: float = SUCCESS_DISTANCE, max_expansions: int = 400_000,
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

    def _search(self, xz: np.ndarray, yaw: float) -> list[Action]:
        path = lattice_path(self.sim.nav, xz, yaw, self.ends, self.sim.forward_step_m, self.sim.turn_deg,
                            self.success_distance, self.max_expansions, self.greed, self.field)
        return path or [Action.STOP]  # unreachable: give up where we are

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
