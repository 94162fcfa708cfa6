"""One scripted episode in a box room through ``run_episode``, every measure against a value computed
by hand: d0 on the straight corridor, L = 0.25 m per move that went through, Success at the 0.1 m
boundary (habitat-lab: STOP and DistanceToGoal < 0.1 m), SPL = d0 / max(d0, L), a spent step budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent_scenes import small_sim
from splatsearch import geometry
from splatsearch import nav_metrics as metrics
from splatsearch.runner import RunConfig, run_episode
from splatsearch.sim.episodes import Episode, Goal, ImageGoal
from splatsearch.task import Action, EpisodeReport

F, L3, R3 = Action.MOVE_FORWARD, [Action.TURN_LEFT] * 6, [Action.TURN_RIGHT] * 6
START = (0.35, 2.0)  # x, z: 0.35 m from the wall x = 0, on the free line z = 2 between the chairs
#: into the wall (a collision: 0.35 - 0.25 < the 0.18 m radius), about face, 10 moves along +x, about
#: face, 2 moves back: it ends 8 moves (2 m) from the start after 12 moves that went through.
SCRIPT = [F, *L3, *[F] * 10, *R3, F, F, Action.STOP]


class Scripted:
    def __init__(self, actions):
        self.actions = list(actions)

    def reset(self, goal_image, category, goal_observation=None):
        self.i = 0

    def act(self, obs):
        self.i += 1
        return self.actions[self.i - 1]

    def close(self):
        pass

    def episode_report(self):
        return EpisodeReport()


def _episode(goal_x: float) -> Episode:
    """A goal with one view point at (goal_x, 2); the start faces the wall (yaw +90 deg: -x)."""
    camera = ImageGoal([goal_x, 1.0, 2.0], geometry.quat_xyzw_from_yaw(0.0), 60.0, [24, 32], 0.1, 1.0)
    goal = Goal([goal_x, 0.5, 1.0], 0.3, 1, "chair_1", "chair", 0, "office",
                [{"agent_state": {"position": [goal_x, 0.0, 2.0], "rotation": [0, 0, 0, 1]}, "iou": 1.0}],
                [camera], 1.0)
    return Episode("0", "embedded/test/0", [START[0], 0.0, START[1]], geometry.quat_xyzw_from_yaw(math.pi / 2),
                   "1", 0, "chair", goals=[goal])


@pytest.fixture(scope="module")
def sim():
    s = small_sim(64, 48, max_steps=50)
    yield s
    s.close()


@pytest.mark.parametrize("gap, success", [(0.09, 1.0), (0.11, 0.0)])
def test_stop_at_the_success_boundary(sim, gap, success):
    d0 = 8 * 0.25 + gap  # the straight line from the start to the view point, free of obstacles
    out = run_episode(sim, Scripted(SCRIPT), _episode(START[0] + d0), RunConfig(sim.cfg))
    # the grid's geodesic runs between 0.05 m cell centres and adds the start's offset in its cell: here
    # 2.150 + 0.035 m for the straight 2.09 / 2.11 m (an over-estimate of up to 2 cells, left as it is)
    assert out["start_distance"] == pytest.approx(d0, abs=0.1) and out["start_distance"] >= d0
    assert out["path_length"] == pytest.approx(12 * 0.25)  # the collision moved nothing, turns move nothing
    # within two cells of the view point the straight line is exact; beyond, the grid over-estimates
    assert out["distance_to_goal"] == pytest.approx(gap, abs=1e-9 if gap < 0.1 else 0.05)
    assert out["distance_to_goal"] >= gap - 1e-9 and out["stop_reason"] == "stop"
    assert out["steps"] == len(SCRIPT) and out["success"] == success
    # what each step did: the first move is blocked by the wall, the turns and the STOP move nothing
    assert out["step_codes"] == "B" + "L" * len(L3) + "M" * 10 + "R" * len(R3) + "MMS"
    assert out["spl"] == pytest.approx(success * out["start_distance"] / 3.0)  # d0 / max(d0, L), L > d0


def test_spent_step_budget_is_a_failure(sim):
    walk = [*L3, *[F] * 8, *[Action.TURN_LEFT] * sim.cfg.max_steps]  # 0.09 m from the goal, never stops
    out = run_episode(sim, Scripted(walk), _episode(START[0] + 8 * 0.25 + 0.09), RunConfig(sim.cfg))
    assert out["steps"] == sim.cfg.max_steps and out["stop_reason"] == "step_budget"
    assert out["distance_to_goal"] == pytest.approx(0.09, abs=1e-9)
    assert out["success"] == 0.0 and out["spl"] == 0.0


def test_a_start_on_the_goal_is_an_error(sim):
    with pytest.raises(ValueError, match="d0 = 0"):
        run_episode(sim, Scripted([Action.STOP]), _episode(START[0]), RunConfig(sim.cfg))
    with pytest.raises(ValueError, match="undefined"):
        metrics.spl(1.0, 0.0, 0.0)
    assert np.isfinite(metrics.spl(1.0, 1e-3, 0.0))
