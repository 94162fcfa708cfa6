"""The SplatSearch agent: it finds the goal in a small easy home, its ablation switches change what
they claim, it runs without ground truth, and NVSM fires for the harvester."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from agent_scenes import LARGE_TABLE, large_table, oracle_agent, small_home, small_sim
from splatsearch.agent import AgentConfig, SplatSearchAgent
from splatsearch.agents import load_agent_config
from splatsearch.mapping import OccupancyMap, ValueMap
from splatsearch.perception.oracle import OracleDetector, OracleSegmenter
from splatsearch.planner import FMMPlanner
from splatsearch.runner import RunConfig, run_episode
from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator
from splatsearch.sim.episodes import render_goal_image


@pytest.fixture(scope="module")
def home():
    sim = small_sim()
    eps = EpisodeGenerator(sim, EpisodeConfig(min_geodesic_m=1.5), "val", np.random.default_rng(0)).generate(3)
    yield sim, eps
    sim.close()


def _goal(sim, ep):
    return render_goal_image(sim, ep)


def test_agent_finds_the_goal_in_a_small_home(home):
    """Frame recognition with the oracle detector (fast): the goal chair is matched and reached."""
    sim, eps = home
    ep = next(e for e in eps if e.object_category == "chair")
    cfg = AgentConfig(recognition="frame", use_gaussian_map=False)
    cfg.fem.tau_m = 12
    agent = oracle_agent(cfg, sim)
    r = run_episode(sim, agent, ep, RunConfig(sim.cfg))
    assert agent.matched is not None and agent.stop_reason == "matched"
    true = np.asarray(sim.scene.object(int(ep.goal_object_id)).center)
    assert np.linalg.norm(agent.matched.centroid[[0, 2]] - true[[0, 2]]) < 0.4  # the right chair
    assert r["success"] == 1.0, r
    # what each step was for: the look-around first, then frontiers until the match, the way to it, the STOP
    phases = r["agent_step_phases"]
    assert len(phases) == len(r["step_codes"]) == r["steps"] and phases.startswith("l" * agent.initial_turns)
    assert re.fullmatch(r"l+f+g*s", phases), phases  # here the match came within reach: no steps to it


def test_agent_finds_the_goal_through_reprojected_nvsm_views_matching_on_the_object(home):
    """NVSM from reprojected keyframes (no 3DGS map), ASIFT on the goal, keypoints on the object only: the
    goal chair is matched through NVSM views (the preset's score_frames off), with the goal's mask found by
    the detector in I^g."""
    sim, eps = home
    ep = next(e for e in eps if e.object_category == "chair")
    cfg = load_agent_config("splatsearch@oracle", ["use_vcicn=false", "use_gaussian_map=false",
                                                   "nvsm_views=reprojection", "score_frames=false",
                                                   "fem.on_object=true", "backends.sift_affine_goal=true",
                                                   "nvsm.image_size=96", "fem.tau_m=12"])
    agent = oracle_agent(cfg, sim)
    r = run_episode(sim, agent, ep, RunConfig(sim.cfg))
    assert agent.goal_mask is not None and 0 < agent.goal_mask.mean() < 0.9
    assert agent.matched is not None and agent.stop_reason == "matched"
    assert any(rec.source == "nvsm" and rec.match for rec in agent.recognitions)
    true = np.asarray(sim.scene.object(int(ep.goal_object_id)).center)
    assert np.linalg.norm(agent.matched.centroid[[0, 2]] - true[[0, 2]]) < 0.4
    assert r["success"] == 1.0, r


@pytest.mark.parametrize("name,check", [
    ("no_vcs", lambda c: c.effective_weights().beta == 0.0 and c.effective_weights().delta == 1.0),
    ("no_scs", lambda c: c.effective_weights().delta == 0.0 and c.effective_weights().beta == 1.0),
    ("no_nvsm", lambda c: not c.use_nvsm and c.use_gaussian_map),
    ("no_vcicn", lambda c: not c.use_vcicn and c.use_nvsm),
    ("n_r4", lambda c: c.nvsm.n_views == 4),
    ("r_v2", lambda c: c.nvsm.radius_m == 2.0),
    ("oracle_nvsm", lambda c: c.nvsm_views == "simulator" and not c.use_vcicn and c.use_nvsm),
    ("frontier_greedy", lambda c: c.recognition == "frame" and not c.use_gaussian_map
     and c.effective_weights().beta == 0 and c.effective_weights().delta == 0),
])
def test_ablation_presets_switch_what_they_claim(name, check):
    cfg = load_agent_config(name)
    assert check(cfg)
    base = load_agent_config("splatsearch")
    assert base.use_nvsm and base.use_vcicn and base.use_scs and base.use_vcs and base.nvsm.n_views == 8


def test_ablation_switches_change_behaviour(home):
    sim, eps = home
    ep = eps[0]
    goal = _goal(sim, ep)
    seen = {}
    fast = {"use_gaussian_map": False}  # the value map and frame recognition need no 3DGS map
    for name, kw in {"full": fast, "no_scs": {**fast, "use_scs": False}, "no_nvsm": {"use_nvsm": False}}.items():
        cfg = AgentConfig(**kw)
        cfg.gaussians.iterations = 1
        agent = oracle_agent(cfg, sim)
        obs = sim.reset(ep)
        agent.reset(goal, ep.object_category)
        for _ in range(12):
            obs = sim.step(agent.act(obs))
        seen[name] = agent
    assert seen["full"].value_map.confidence.max() > 0 and seen["no_scs"].value_map.confidence.max() == 0
    assert all(r.source == "frame" for r in seen["no_nvsm"].recognitions) and seen["no_nvsm"].recognitions
    report = seen["no_nvsm"].episode_report()  # each module's seconds in each step add up to its total
    assert set(report.step_module_seconds) == set(report.module_seconds) >= {"mgm_gaussians", "soim", "ep"}
    for k, per_step in report.step_module_seconds.items():
        assert len(per_step) == 12 and sum(per_step) == pytest.approx(report.module_seconds[k])
    loop = np.array(report.step_seconds)
    assert np.all(loop >= sum(np.array(v) for v in report.step_module_seconds.values()) - 1e-9)


class _Precomputed:
    """Oracle detections computed outside the agent, which gets no way to ground truth at all."""

    def __init__(self):
        self.detections = []

    def detect(self, obs, classes=None):
        return list(self.detections)

    def segment(self, obs, detections):
        return detections


def test_agent_runs_on_detections_made_outside_it(home):
    from splatsearch.perception.factories import Backends, make_encoder, make_matcher

    sim, eps = home
    ep = eps[1]
    pre = _Precomputed()
    backends = Backends(pre, pre, make_encoder("color_histogram"), make_matcher("sift"))
    cfg = AgentConfig()
    cfg.gaussians.iterations = 1
    agent = SplatSearchAgent(cfg, backends)
    agent.reset(_goal(sim, ep), ep.object_category)
    oracle_det, oracle_seg = OracleDetector(sim.ground_truth, 200), OracleSegmenter(sim.ground_truth)
    obs = sim.reset(ep)
    for _ in range(12):
        pre.detections = oracle_seg.segment(obs, oracle_det.detect(obs, [ep.object_category]))
        action = agent.act(obs)
        obs = sim.step(action)
    assert len(agent.db) >= 1 and len(agent.gmap) > 0


def test_nvsm_fires_for_the_harvester(home):
    sim, eps = home
    cfg = AgentConfig(use_vcicn=False, use_scs=False, use_vcs=False)
    cfg.soim.f_O = 1
    cfg.nvsm.image_size = 32
    cfg.nvsm.occlusion_check = False
    cfg.gaussians.iterations = 1
    agent = oracle_agent(cfg, sim)
    events = []
    agent.on_nvsm.append(lambda entry, views, obs: events.append((entry.category, views.images.shape)))
    obs = sim.reset(eps[0])
    agent.reset(None, None)  # explore only: every goal class
    for _ in range(12):
        obs = sim.step(agent.act(obs))
    assert events and all(shape == (8, 32, 32, 3) for _, shape in events)


def test_oracle_views_render_nvsm_cameras_with_the_simulator(home):
    """The oracle_nvsm diagnostic: NVSM runs without a 3DGS map, its views are the simulator's renders
    of NVSM's cameras and nothing is missing; the agent refuses the switch without the view source."""

    sim, eps = home
    cfg = AgentConfig(nvsm_views="simulator", use_gaussian_map=False, use_vcicn=False, use_scs=False)
    cfg.soim.f_O = 1
    cfg.nvsm.image_size = 32
    with pytest.raises(ValueError, match="needs view_source"):
        SplatSearchAgent(cfg)
    agent, events = _oracle_nvsm_calls(sim, eps[0], cfg)
    assert events and agent.gmap is None
    v = events[0]
    assert not v.masks.any() and v.images.shape == (8, 32, 32, 3)
    np.testing.assert_array_equal(v.images[3], sim.render(v.poses_c2w[3], v.Ks[3], (32, 32)).rgb)


def _oracle_nvsm_calls(sim, episode, cfg, steps: int = 12):
    """An explore-only agent with oracle NVSM views, run ``steps`` steps; it and its NovelViews."""
    from splatsearch.perception.oracle import OracleViews

    agent = oracle_agent(cfg, sim, view_source=OracleViews(sim))
    events = []
    agent.on_nvsm.append(lambda entry, views, obs: events.append(views))
    obs = sim.reset(episode)
    agent.reset(None, None)
    for _ in range(steps):
        obs = sim.step(agent.act(obs))
    return agent, events


def test_fem_scores_the_whole_robot_frame_as_view_0(home):
    """fem.view0="frame" (the paper's I_0): FEM's view 0 of an NVSM call is the whole frame that NVSM's
    view 0 crops, with SOIM's mask grown by NVSM's 3 px; views 1.. are NVSM's own. "crop" keeps the crop."""
    from splatsearch.perception.base import dilate_mask

    sim, eps = home
    cfg = AgentConfig(nvsm_views="simulator", use_gaussian_map=False, use_vcicn=False, use_scs=False)
    cfg.soim.f_O = 1
    cfg.nvsm.image_size = 32
    agent, events = _oracle_nvsm_calls(sim, eps[0], cfg)
    v = events[0]
    images, masks = agent.fem_views(v, v.images)
    assert images[0].shape == (sim.camera.height, sim.camera.width, 3)
    np.testing.assert_array_equal(images[0], v.reference.rgb)
    np.testing.assert_array_equal(masks[0], dilate_mask(v.reference.mask, 3))
    assert masks[0].sum() > v.reference.mask.sum()
    np.testing.assert_array_equal(np.stack(images[1:]), v.images[1:])
    np.testing.assert_array_equal(np.stack(masks[1:]), v.object_masks[1:])
    agent.cfg.fem.view0 = "crop"
    images, masks = agent.fem_views(v, v.images[:1])  # VCICN's fallback: view 0 alone
    assert len(images) == 1
    np.testing.assert_array_equal(images[0], v.images[0])
    agent.cfg.fem.view0 = "whole"
    with pytest.raises(ValueError, match="fem.view0"):
        agent.fem_views(v, v.images)


def test_score_frames_adds_the_robot_frame_of_every_sighting_beside_nvsm(home):
    """score_frames: FEM also scores the robot's frame at each sighting, NVSM calls included; without it
    only NVSM calls are scored. f_O = 2 leaves sightings where NVSM is not due."""
    from splatsearch.perception.oracle import OracleViews

    sim, eps = home
    ep = next(e for e in eps if e.object_category == "chair")

    def recognitions(score_frames):
        cfg = AgentConfig(nvsm_views="simulator", use_gaussian_map=False, use_vcicn=False, score_frames=score_frames)
        cfg.soim.f_O, cfg.nvsm.image_size, cfg.fem.tau_m = 2, 32, 10 ** 6  # never a match: every sighting scored
        agent = oracle_agent(cfg, sim, view_source=OracleViews(sim))
        seen, soim = [], agent._soim

        def sightings(obs):
            out = soim(obs)
            seen.extend((agent.steps, e.index) for e, _, _ in out)
            return out

        agent._soim = sightings
        goal = sim.goal_observation(ep)
        obs = sim.reset(ep)
        agent.reset(goal.rgb, ep.object_category, goal)
        while not sim.stopped and sim.steps < 40:
            obs = sim.step(agent.act(obs))
        return agent.recognitions, seen

    plain, seen = recognitions(False)
    assert plain and {r.source for r in plain} == {"nvsm"}
    both, seen = recognitions(True)
    frames = [(r.step, r.entry) for r in both if r.source == "frame"]
    assert frames == seen  # one frame score per sighting, in order
    nvsm = [(r.step, r.entry) for r in both if r.source == "nvsm"]
    assert nvsm and set(nvsm) <= set(frames) and len(nvsm) < len(frames)


def test_navigate_views_pictures_the_goal_through_nvsm(home):
    """navigate views with the oracle_nvsm diagnostic: the goal chair's NVSM call is pictured, and as
    its "map" views come from the simulator too, both rows score the same against the goal image
    (through the preset's appearance gate, which needs the views' object masks)."""
    from navigate.views import goal_views, views_grid
    from splatsearch.perception.oracle import OracleViews

    sim, eps = home
    ep = next(e for e in eps if e.object_category == "chair")
    cfg = AgentConfig(nvsm_views="simulator", use_gaussian_map=False, use_vcicn=False)
    cfg.soim.f_O = 1
    cfg.nvsm.image_size = 48
    cfg.fem.appearance_min = 0.9  # the preset's gate: the picture scores with the object masks
    calls = goal_views(lambda s, e: oracle_agent(cfg, s, view_source=OracleViews(s)), sim, ep, max_calls=1)
    assert len(calls) == 1 and set(calls[0]["rows"]) == {"map", "simulator"}
    c = calls[0]
    assert c["counts"]["map"] == c["counts"]["simulator"] and len(c["counts"]["map"]) == 8
    grid = views_grid(c["goal"], c["rows"], c["counts"])
    assert grid.shape == (2 * 48, 9 * 48, 3)


def test_after_a_match_the_agent_stops_beside_a_large_object():
    """A 2.6 x 1.6 m table: a disk of tau_succ - 0.1 around its centroid has no reachable cell, so the
    stop target is the free cells within reach of the table's points; the agent stops at a view point."""
    sim = small_sim(max_steps=120, scene=small_home(LARGE_TABLE, (8.0, 5.0), large_table))
    try:
        eps = EpisodeGenerator(sim, EpisodeConfig(min_geodesic_m=1.5), "val", np.random.default_rng(0)).generate(2)
        assert len(eps) == 2
        for ep in eps:
            cfg = AgentConfig(recognition="frame", use_gaussian_map=False, look_around=False)
            cfg.fem.tau_m = 0  # the first sighting matches: this test is about what follows
            agent = oracle_agent(cfg, sim)
            r = run_episode(sim, agent, ep, RunConfig(sim.cfg))
            assert agent.matched is not None
            assert agent.stop_reason == "matched", (r["stop_reason"], r["steps"])
            assert r["success"] == 1.0, r["distance_to_goal"]
    finally:
        sim.close()


def _matched_on_an_open_map() -> SplatSearchAgent:
    """An agent past its initial turns on a hand-made map, explored and free, that matched an object
    at the world origin."""
    from types import SimpleNamespace

    cfg = AgentConfig(recognition="frame", use_gaussian_map=False)
    agent = oracle_agent(cfg)
    agent.reset(None, None)
    agent.occupancy = OccupancyMap(cfg.occupancy, np.zeros(2))
    agent.occupancy.explored[:] = True
    agent.planner = FMMPlanner(agent.occupancy.grid, cfg.planner, agent.body.turn_deg)
    agent.matched = SimpleNamespace(points=np.array([[0.0, 0.5, 0.0]]))
    agent.steps = agent.initial_turns + 1
    return agent


def test_stop_target_falls_back_to_the_reachable_cell_nearest_the_object():
    """An object walled in, nothing within reach of it reachable: the stop target is the one reachable
    cell nearest it (just outside the wall's thinner dilation), so the agent still stops there."""
    agent = _matched_on_an_open_map()
    occ = agent.occupancy
    xz = occ.grid.to_world(np.stack(np.mgrid[:occ.grid.size, :occ.grid.size], -1))
    ring = np.abs(xz).max(axis=-1)
    occ.occupied[:] = (ring > 1.5) & (ring < 1.55)  # a closed square wall around the object
    cells = agent._stop_cells(agent.matched, np.array([3.0, 0.0]))
    assert len(cells) == 1
    d = float(np.linalg.norm(occ.grid.to_world(cells[0])))
    assert 1.55 + 0.15 < d < 1.55 + 0.15 + 0.1, d


def test_after_a_match_one_cell_from_the_stop_target_is_there():
    """A blocked step may leave the robot a few centimetres short of the target: it stops there rather
    than push forward for the rest of the episode (0.9 m from the object is tau_succ - 0.1)."""
    from splatsearch.task import Action

    agent = _matched_on_an_open_map()
    assert agent._ep(np.array([0.93, 0.0]), math.pi / 2) == Action.STOP
    assert agent._ep(np.array([1.0, 0.0]), math.pi / 2) != Action.STOP  # two cells out: go closer


def test_the_initial_look_around_is_a_full_circle_and_the_body_comes_from_the_simulator(home):
    from splatsearch.agents import AgentFactory
    from splatsearch.sim import CameraSpec, EmbeddedSimulator, RobotBody, SimConfig

    sim, _ = home
    assert oracle_agent(AgentConfig(recognition="frame", use_gaussian_map=False)).initial_turns == 11  # 12 x 30 deg
    body = RobotBody(camera_height_m=0.88, turn_deg=15.0)
    assert oracle_agent(AgentConfig(recognition="frame", use_gaussian_map=False), body=body).initial_turns == 23
    assert oracle_agent(AgentConfig(recognition="frame", use_gaussian_map=False, look_around=False)).initial_turns == 0
    other = EmbeddedSimulator(sim.scene_id, SimConfig(turn_deg=15.0, camera=CameraSpec(height_m=1.2)), scene=sim.scene)
    agent = AgentFactory("frontier_greedy")(other)  # the body is stated once: by the simulator
    assert agent.body == RobotBody(camera_height_m=1.2, turn_deg=15.0) and agent.initial_turns == 23


def test_the_floor_comes_from_the_camera_pose(home):
    """The agent knows its camera's height above the floor (its body's), so the floor under it is the camera's
    y minus that: 0 in the embedded homes, 0.5 m up when the whole world is lifted by 0.5 m, and 0.5 m down
    for a camera 0.5 m higher on the robot."""
    from splatsearch.perception.factories import Backends, make_encoder, make_matcher
    from splatsearch.sim import RobotBody

    sim, eps = home
    nothing = _Precomputed()  # sees no object: the lifted frame below is no simulator observation
    agent = SplatSearchAgent(AgentConfig(recognition="frame", use_gaussian_map=False),
                             Backends(nothing, nothing, make_encoder("color_histogram"), make_matcher("sift")))
    obs = sim.reset(eps[0])
    agent.reset(None, None)
    agent.act(obs)
    assert agent.floor_y == pytest.approx(0.0, abs=1e-9)
    lifted = obs.pose_c2w.copy()
    lifted[1, 3] += 0.5
    agent.act(type(obs)(obs.rgb, obs.depth, lifted, obs.K, 1, False))
    assert agent.floor_y == pytest.approx(0.5)
    taller = SplatSearchAgent(agent.cfg, agent.backends, body=RobotBody(camera_height_m=1.38))
    taller.reset(None, None)
    taller.act(obs)
    assert taller.floor_y == pytest.approx(-0.5)  # the same camera pose on a taller robot: the floor 0.5 m lower


def _two_rooms(door_m: float) -> SplatSearchAgent:
    """An agent past its initial turns at (-1, 0) in a closed 2 x 4 m room whose only opening is a door of
    ``door_m`` in the wall x = 0; the room beyond, x in (0, 2], is explored and open to unknown space at
    x = 2 (the frontier). A door of 0.45 m is shut to the planner's full obstacle dilation (0.25 m each
    side), open to its thinner fallback (0.15 m), as a doorway seen at an angle can be at first."""
    cfg = AgentConfig(recognition="frame", use_gaussian_map=False)
    agent = oracle_agent(cfg)
    agent.reset(None, None)
    occ = agent.occupancy = OccupancyMap(cfg.occupancy, np.zeros(2))
    agent.planner = FMMPlanner(occ.grid, cfg.planner, 30.0)
    agent.value_map = ValueMap(occ.grid, cfg.value_map)
    x, z = np.moveaxis(occ.grid.to_world(np.stack(np.mgrid[:occ.grid.size, :occ.grid.size], -1)), -1, 0)
    occ.explored[:] = (np.abs(x) <= 2.0) & (np.abs(z) <= 2.0)
    edge = occ.explored & ((np.abs(z) > 1.95) | (x < -1.95))
    wall = (np.abs(x) < 0.05) & ~(np.abs(z - 0.025) < door_m / 2)
    occ.occupied[:] = occ.explored & ((edge & (x <= 0.05)) | wall)
    agent.steps = agent.initial_turns + 1
    return agent


def test_a_doorway_shut_to_the_full_dilation_is_not_the_end_of_exploration():
    """Issue 25.12: frontiers the planner reaches only with its thinner dilation were left out of the choice,
    and the agent stopped "explored" with frontiers on its map. Now the choice plans as the planner does."""
    from splatsearch.task import Action

    agent = _two_rooms(0.45)
    here = np.array([-1.0, 0.0])
    target = agent._best_frontier(here)
    assert target is not None and target[0] > 1.5  # the frontier beyond the door
    assert agent._ep(here, 0.0) in (Action.TURN_LEFT, Action.TURN_RIGHT, Action.MOVE_FORWARD)
    assert agent.stop_reason is None


def test_cells_of_blocked_steps_that_seal_the_way_out_are_forgotten():
    agent = _two_rooms(1.0)
    occ = agent.occupancy
    x, z = np.moveaxis(occ.grid.to_world(np.stack(np.mgrid[:occ.grid.size, :occ.grid.size], -1)), -1, 0)
    agent.planner.collision[:] = (np.abs(x + 0.1) < 0.05) & (np.abs(z) < 0.6)  # bumps marked across the door
    assert agent._best_frontier(np.array([-1.0, 0.0])) is not None
    assert not agent.planner.collision.any()


def test_a_frontier_unreachable_now_is_set_aside_for_this_step_only(monkeypatch):
    from splatsearch.task import Action

    agent = _two_rooms(1.0)
    here = np.array([-1.0, 0.0])
    act = agent.planner.act
    monkeypatch.setattr(agent.planner, "act", lambda *a, **k: (None, math.inf))  # every frontier out of reach
    assert agent._ep(here, 0.0) == Action.STOP and agent.stop_reason == "frontiers unreachable"
    assert agent.visited_frontiers == []  # not set aside for good
    monkeypatch.setattr(agent.planner, "act", act)
    agent.stop_reason = None
    assert agent._ep(here, 0.0) != Action.STOP  # reachable again: chosen again


def test_the_last_frontier_is_kept_while_the_robot_turns_to_it_or_its_utility_holds(monkeypatch):
    """Issue 28: Eq. 9's argmax re-picked every step flipped between two frontiers as each came into view and
    lost value, and the robot turned left, right, left in place. The last frontier (found again within
    frontier_reached_m) is kept while the robot turns in place towards it (up to a full turn), then while its
    utility falls by no more than keep_frontier_drop a step; with keep_frontier off, the argmax decides."""
    import splatsearch.agent as agent_module

    agent = _two_rooms(1.0)
    g = agent.occupancy.grid
    a, b = g.to_cells(np.array([[1.9, -1.0], [1.9, 1.0]]))
    cells = [a, b]
    u = np.array([0.9, 0.5])
    monkeypatch.setattr(agent_module, "detect_frontiers", lambda *_: [type("F", (), {"cell": tuple(c)}) for c in cells])
    monkeypatch.setattr(agent_module, "frontier_utilities", lambda *_: u)

    def choose(u_now, x: float, steps: int = 1) -> np.ndarray:
        u[:] = u_now
        agent.steps += steps
        return agent._best_frontier(np.array([x, 0.0]))

    A, B = g.to_world(a[None])[0], g.to_world(b[None])[0]
    assert np.allclose(choose([0.9, 0.5], -1.0), A)
    assert np.allclose(choose([0.5, 0.95], -1.0), A)  # turning in place towards A: kept, however far A fell
    assert np.allclose(choose([0.495, 0.95], -0.75), A)  # moved; A fell by 0.005 since the last step: kept
    cells[0] = a + np.array([4, 0])  # A detected 0.2 m away: still the same frontier
    A = g.to_world(cells[0][None])[0]
    assert np.allclose(choose([0.49, 0.95], -0.5), A)
    assert np.allclose(choose([0.47, 0.95], -0.25), B)  # A fell by 0.02: Eq. 9's argmax
    assert np.allclose(choose([0.96, 0.5], -0.25, steps=agent.initial_turns + 2), A)  # a full turn in place: argmax
    agent.cfg.keep_frontier = False
    assert np.allclose(choose([0.955, 0.96], -0.25), B)  # off: the argmax, however little A fell, in place too


def test_explored_means_no_frontier_left():
    from splatsearch.task import Action

    agent = _two_rooms(1.0)
    agent.occupancy.explored[:] = True  # nothing unknown: no frontier anywhere
    agent.occupancy.occupied[[0, -1], :] = agent.occupancy.occupied[:, [0, -1]] = True
    assert agent._ep(np.array([-1.0, 0.0]), 0.0) == Action.STOP and agent.stop_reason == "explored"


@pytest.mark.parametrize("asynchronous", [False, True])
def test_vcicn_completions_are_what_fem_scores(home, monkeypatch, asynchronous):
    """With VCICN on, FEM scores the pipeline's completed views 1.. (here a stand-in pipeline that paints each
    view a colour of its own) beside the robot's frame as view 0, and the recognition says "vcicn"; a pipeline
    that fails leaves the paper's fallback, the robot's own view."""
    import splatsearch.agent as agent_module
    from splatsearch.fem import ObjectScore
    from splatsearch.perception.oracle import OracleViews

    sim, eps = home
    ep = next(e for e in eps if e.object_category == "chair")
    scored = []

    def record(goal, images, matcher, cfg, masks, feats, appearance):
        scored.append([np.asarray(im).copy() for im in images])
        return ObjectScore(0, 0, [0] * len(images), False)

    class Painter:
        calls = 0

        def __call__(self, images, masks, prompt, **kw):
            Painter.calls += 1
            out = np.stack([np.full_like(im, 10 * (i + 1)) for i, im in enumerate(images[0])])[None]
            return type("Out", (), {"images": out})

    monkeypatch.setattr(agent_module, "object_score", record)
    cfg = AgentConfig(nvsm_views="simulator", use_gaussian_map=False, use_vcicn=True, score_frames=False)
    cfg.soim.f_O, cfg.nvsm.image_size, cfg.vcicn.asynchronous = 2, 32, asynchronous
    agent = oracle_agent(cfg, sim, view_source=OracleViews(sim), pipeline=Painter())
    run_episode(sim, agent, ep, RunConfig(sim.cfg))
    agent.close()
    assert Painter.calls > 0 and {r.source for r in agent.recognitions} == {"vcicn"}
    assert len(scored) == len(agent.recognitions) >= Painter.calls - 1  # the last may finish after the episode
    for images in scored:
        assert len(images) == cfg.nvsm.n_views and images[0].shape != images[1].shape  # view 0: the robot's frame
        assert all((images[i] == 10 * (i + 1)).all() for i in range(1, len(images)))  # VCICN's fills, as painted
