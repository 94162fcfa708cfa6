"""MGM part 2 (occupancy, frontiers, value map) and EP (Eq. 9-10, FMM) on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch import geometry
from splatsearch.mapping import MapGrid, OccupancyConfig, OccupancyMap, ValueMap, ValueMapConfig, detect_frontiers
from splatsearch.mapping.value_map import fov_confidence, fuse
from splatsearch.planner import FMMPlanner, PlannerConfig, UtilityWeights, frontier_utilities, object_score_term
from splatsearch.task import Action


def test_occupancy_from_a_known_depth_frame():
    """A camera at the origin facing -Z sees a wall 2 m ahead: occupied at z = -2, explored up to it."""
    w, h = 64, 48
    K = geometry.intrinsics_from_hfov(w, h, 79.0)
    pose = geometry.camera_pose([0, 0, 0], 0.0, 0.5)
    depth = np.full((h, w), 2.0, np.float32)
    depth[h * 3 // 4:] = 0.0  # no floor returns: only the wall
    occ = OccupancyMap(OccupancyConfig(extent_m=8.0, pixel_stride=1), (0.0, 0.0))
    occ.update(depth, K, pose)
    wall = occ.grid.to_cells(np.array([[0.0, -2.0]]))[0]
    assert occ.occupied[wall[0], wall[1]] or occ.occupied[wall[0] + 1, wall[1]]
    ahead = occ.grid.to_cells(np.array([[0.0, -1.0]]))[0]
    behind = occ.grid.to_cells(np.array([[0.0, 1.0]]))[0]
    assert occ.free[ahead[0], ahead[1]] and not occ.explored[behind[0], behind[1]]
    beyond = occ.grid.to_cells(np.array([[0.0, -3.0]]))[0]
    assert not occ.explored[beyond[0], beyond[1]]
    with pytest.raises(ValueError, match="depth must be"):
        occ.update(np.zeros((2, 2, 2)), K, pose)


def test_frontiers_on_a_hand_made_map():
    explored = np.zeros((20, 20), bool)
    explored[5:15, 5:15] = True
    free = explored.copy()
    free[5:15, 5] = False  # left edge is a wall: no frontier there
    fr = detect_frontiers(free, explored, min_size=3)
    cells = np.array([f.cell for f in fr])
    assert len(fr) == 1  # top, right and bottom edges touch through corners: one 8-connected cluster
    assert fr[0].size == 9 + 9 + 10 - 2  # free cols 6..14 on rows 5 and 14, rows 5..14 on col 14; 2 corners shared
    assert all(c[1] > 5 for c in cells)
    assert detect_frontiers(free, explored, min_size=100) == []


def test_confidence_and_fusion_by_hand():
    hfov = math.radians(90)
    c = fov_confidence(np.array([0.0, math.radians(22.5), math.radians(45), math.radians(60)]), hfov)
    assert c[0] == pytest.approx(1.0)
    assert c[1] == pytest.approx(0.25 + 0.75 * math.cos(math.pi / 4) ** 2)  # 0.625
    assert c[2] == pytest.approx(0.25) and c[3] == 0.0
    v, conf = fuse(np.array([0.2]), np.array([0.5]), np.array([0.8]), np.array([1.0]), 0.35)
    assert v[0] == pytest.approx((0.5 * 0.2 + 1.0 * 0.8) / 1.5)
    assert conf[0] == pytest.approx((0.25 + 1.0) / 1.5)
    v, conf = fuse(np.array([0.2]), np.array([0.5]), np.array([0.8]), np.array([0.3]), 0.35)  # dropped
    assert v[0] == 0.2 and conf[0] == 0.5


def test_value_map_and_frontier_value():
    grid = MapGrid((0.0, 0.0), 0.1, 40)
    vm = ValueMap(grid, ValueMapConfig(r_val=0.3))
    fov = np.zeros((40, 40), bool)
    fov[10:30, 10:30] = True
    vm.update(0.7, fov, np.ones((40, 40), bool), (2.0, 0.5), (0.0, 1.0), math.radians(170))
    assert vm.frontier_value((20, 20)) == pytest.approx(0.7)
    assert vm.frontier_value((2, 2)) == 0.0  # nothing mapped within r_val


def test_eq9_eq10_on_a_hand_made_case():
    w = UtilityWeights(alpha=1.0, beta=1.0, delta=1.0, C=2.0)
    fr = np.array([[0.0, 0.0], [4.0, 0.0]])
    cents = np.array([[4.0, 1.0]])
    E = object_score_term(fr, cents, np.array([30.0]), tau_m=20.0, w=w)
    assert E[1] == pytest.approx(30.0 / (20.0 * 1.0) / 2.0)
    assert E[0] == pytest.approx(30.0 / (20.0 * math.hypot(4, 1)) / 2.0)
    u = frontier_utilities(np.array([1.0, 2.0]), E, np.array([0.0, 0.0]), w)
    assert u[0] == pytest.approx(1.0 + E[0]) and u[1] == pytest.approx(0.5 + E[1])
    assert np.argmax(u) == 1  # the object's score pulls the planner to the far frontier
    no_vcs = frontier_utilities(np.array([1.0, 2.0]), E, np.zeros(2), UtilityWeights(beta=0.0))
    assert np.argmax(no_vcs) == 0  # beta = 0 (no_vcs): nearest wins
    assert frontier_utilities(np.array([np.inf, 1.0]), np.zeros(2), np.zeros(2), w)[0] == -np.inf


def test_fmm_paths_avoid_obstacles_and_reach_the_goal_on_a_maze():
    grid = MapGrid((0.0, 0.0), 0.05, 80)  # 4 x 4 m
    occ = np.zeros((80, 80), bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[25, :60] = True  # two walls with gaps at opposite ends: an S-shaped maze
    occ[55, 20:] = True
    planner = FMMPlanner(grid, PlannerConfig(), turn_deg=30.0)
    pos, yaw = np.array([0.5, 0.3]), 0.0
    goal = grid.to_cells(np.array([[3.5, 3.7]]))
    import cv2

    clearance = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, 5) * grid.resolution
    for _ in range(400):
        a, d = planner.act(occ, pos, yaw, goal, stop_distance=0.2)
        if a is None:
            break
        if a == Action.MOVE_FORWARD:
            nxt = pos + 0.25 * geometry.yaw_forward(yaw)[[0, 2]]
            for t in np.linspace(0, 1, 6):
                rc = grid.to_cells(pos + t * (nxt - pos))
                assert clearance[rc[0], rc[1]] >= 0.18  # the robot's body never touches a wall
            pos = nxt
        else:
            yaw = geometry.wrap_angle(yaw + (1 if a == Action.TURN_LEFT else -1) * math.radians(30))
    assert np.linalg.norm(pos - np.array([3.5, 3.7])) < 0.5
    assert planner.act(occ, pos, yaw, grid.to_cells(np.array([[0.5, 0.3]])), 0.2)[1] > 2 * 3.0  # the S is long


@pytest.mark.parametrize("yaw_deg", [0.0, -102.0, 37.0])
def test_a_blocked_step_marks_the_whole_box_ahead(yaw_deg):
    """Every cell inside the collision box ahead is marked, at any heading: a gap would let the FMM
    plan through the obstacle again and the robot push into it for the rest of the episode."""
    grid = MapGrid((0.0, 0.0), 0.05, 40)
    planner = FMMPlanner(grid, PlannerConfig(), turn_deg=30.0)
    pos, yaw = np.array([1.0, 1.0]), math.radians(yaw_deg)
    planner.mark_collision(pos, yaw)
    f = geometry.yaw_forward(yaw)[[0, 2]]
    rr, cc = np.mgrid[:40, :40]
    rel = grid.to_world(np.stack([rr, cc], -1)) - pos
    ahead, side = rel @ f, rel @ np.array([-f[1], f[0]])
    b, inset = planner.cfg.collision_box_m, 0.5 * grid.resolution * math.sqrt(2)  # cells wholly inside
    inside = (ahead >= 0.15 + inset) & (ahead <= 0.15 + b - inset) & (np.abs(side) <= b / 2 - inset)
    assert inside.sum() > 10 and planner.collision[inside].all()
    assert not planner.collision[(ahead < 0.1) | (ahead > 0.15 + b + 0.05)].any()  # and nothing else


def _drive(planner, occ, grid, pos, yaw, goal_xz, steps=200):
    """Follow the planner on a perfect robot (0.25 m steps, 30 degree turns): (turns, final position)."""
    turns = 0
    goal = grid.to_cells(np.asarray([goal_xz]))
    for _ in range(steps):
        a, _ = planner.act(occ, pos, yaw, goal, stop_distance=0.2)
        if a is None:
            break
        if a == Action.MOVE_FORWARD:
            pos = pos + 0.25 * geometry.yaw_forward(yaw)[[0, 2]]
        else:
            turns += 1
            yaw = geometry.wrap_angle(yaw + (1 if a == Action.TURN_LEFT else -1) * math.radians(30))
    return turns, pos


def test_a_forward_tolerance_stops_the_zig_zag_along_a_diagonal():
    """A goal 45 degrees off every heading the 30-degree turns reach: turning whenever another heading points
    closer alternates left and right between steps; moving on while the short-term goal is within 25 degrees
    reaches the goal with about half the turns."""
    grid = MapGrid((0.0, 0.0), 0.05, 120)  # 6 x 6 m, open
    occ = np.zeros((120, 120), bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    start, goal = np.array([1.0, 5.0]), np.array([5.0, 1.0])
    yaw = math.atan2(-(goal - start)[0], -(goal - start)[1])  # facing the goal: the path's shape turns it
    yaw += math.radians(15)
    zig, end_zig = _drive(FMMPlanner(grid, PlannerConfig(), turn_deg=30.0), occ, grid, start, yaw, goal)
    straight, end = _drive(FMMPlanner(grid, PlannerConfig(forward_within_deg=25.0), turn_deg=30.0), occ, grid, start,
                           yaw, goal)
    assert np.linalg.norm(end - goal) < 0.5 and np.linalg.norm(end_zig - goal) < 0.5
    assert zig >= 15 and straight <= 0.6 * zig, (zig, straight)  # 21 turns against 11 when written


def test_the_forward_tolerance_can_end_near_the_goal():
    """forward_within_beyond_m: the tolerance holds only while the goal is farther along the path, so the last
    metre is followed as closely as without it (more turns than the tolerance alone, fewer than none)."""
    grid = MapGrid((0.0, 0.0), 0.05, 120)
    occ = np.zeros((120, 120), bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    start, goal = np.array([1.0, 5.0]), np.array([5.0, 1.0])
    yaw = math.atan2(-(goal - start)[0], -(goal - start)[1]) + math.radians(15)
    turns = {beyond: _drive(FMMPlanner(grid, PlannerConfig(forward_within_deg=25.0, forward_within_beyond_m=beyond),
                                       turn_deg=30.0), occ, grid, start, yaw, goal)[0] for beyond in (0.0, 1.5, 99.0)}
    assert turns[0.0] < turns[1.5] < turns[99.0] == _drive(FMMPlanner(grid, PlannerConfig(), turn_deg=30.0), occ,
                                                            grid, start, yaw, goal)[0], turns
