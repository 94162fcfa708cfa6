"""The habitat-sim adapter, driven through the test double in tests/habitat_double (NOT habitat-sim: the
double follows habitat-sim v0.3.4's names and layouts over an embedded home). What it checks: the sensor
specs and action space the adapter builds, the category mapping, that frames and goal images come out in
the embedded simulator's conventions (the same pixels at the same poses), and whole episodes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from splatsearch.cli import main
from splatsearch.errors import UserError
from splatsearch.sim import EmbeddedSimulator, SimConfig, make_simulator
from splatsearch.sim.base import CameraSpec
from splatsearch.task import Action

DOUBLE = str(Path(__file__).parent / "habitat_double")
CAMERA = CameraSpec(width=96, height=72)


@pytest.fixture()
def double(monkeypatch):
    monkeypatch.syspath_prepend(DOUBLE)
    monkeypatch.delitem(sys.modules, "habitat_sim", raising=False)
    yield
    sys.modules.pop("habitat_sim", None)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("episodes")
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:1", "--per-scene", "2", "--seed", "3",
                 "--out", str(root)]) == 0
    return root


def test_without_habitat_sim_the_error_names_the_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "habitat_sim", None)  # import habitat_sim raises ImportError
    with pytest.raises(UserError, match="conda install .*habitat-sim=0.3.4"):
        make_simulator("data/scene_datasets/hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb", kind="habitat")
    with pytest.raises(UserError, match="unknown simulator"):
        make_simulator("embedded/val/0", kind="mujoco")


def test_the_sensors_and_actions_are_habitat_labs_iin_setup(double):
    import habitat_sim

    from splatsearch.sim.habitat import configuration

    cfg = configuration(habitat_sim, "x.glb", SimConfig(), "hm3d.scene_dataset_config.json")
    assert cfg.sim_cfg.scene_id == "x.glb" and cfg.sim_cfg.scene_dataset_config_file == "hm3d.scene_dataset_config.json"
    assert cfg.sim_cfg.allow_sliding is False and cfg.sim_cfg.navmesh_settings.agent_radius == 0.18
    (agent,) = cfg.agents
    assert (agent.height, agent.radius) == (0.88, 0.18)
    specs = {s.uuid: s for s in agent.sensor_specifications}
    kinds = {k: s.sensor_type.name for k, s in specs.items()}
    assert kinds == {"rgb": "COLOR", "depth": "DEPTH", "semantic": "SEMANTIC"}
    assert all(s.resolution == [240, 320] and s.hfov == 79.0 and s.position == [0.0, 0.88, 0.0]  # [H, W]
               for s in specs.values())
    assert {k: (a.name, a.actuation.amount) for k, a in agent.action_space.items()} == {
        "move_forward": ("move_forward", 0.25), "turn_left": ("turn_left", 30.0), "turn_right": ("turn_right", 30.0)}


def test_hm3d_categories_map_to_the_goal_classes():
    from splatsearch.sim.habitat import class_of

    assert [class_of(n) for n in ("chair", "couch", "Potted Plant", "tv_monitor", "table", "toilet")] == \
        ["chair", "sofa", "plant", "tv", "table", None]


def _same_image(a, b, tol=1):
    """Within ``tol`` everywhere but at most 0.5% of the pixels (edges where a last bit of the pose moved)."""
    assert a.shape == b.shape and a.dtype == b.dtype
    off = np.abs(a.astype(np.float64) - b) > tol
    assert off.mean() <= 0.005, off.mean()


def test_frames_goal_images_and_geodesics_match_the_embedded_simulator(double, dataset):
    """The adapter over the double and the embedded simulator at the same states give the same frames,
    poses, ground truth, goal images and geodesic distances: the quaternion and camera-frame conversions
    (habitat's -Z-forward camera against OpenCV's) and the image layouts hold."""
    from splatsearch.sim.episodes import load_episodes

    ep = load_episodes(str(dataset), "val")[0]
    cfg = SimConfig(camera=CAMERA)
    hab, emb = make_simulator(ep.scene_id, cfg, kind="habitat"), EmbeddedSimulator(ep.scene_id, cfg)
    try:
        assert {o.object_id: o.category for o in hab.objects()} == {o.object_id: o.category for o in emb.objects()}
        a, b = hab.reset(ep), emb.reset(ep)
        for _ in range(4):
            a, b = hab.step(Action.TURN_LEFT), emb.step(Action.TURN_LEFT)
            a, b = hab.step(Action.MOVE_FORWARD), emb.step(Action.MOVE_FORWARD)
        np.testing.assert_allclose(a.pose_c2w, b.pose_c2w, atol=1e-6)
        _same_image(a.rgb, b.rgb)  # the double renders from the quaternion: last-bit differences at edges
        _same_image(a.depth, b.depth, tol=1e-3)
        _same_image(hab.ground_truth(a).instance, emb.ground_truth(b).instance, tol=0)
        _same_image(hab.ground_truth(a).semantic, emb.ground_truth(b).semantic, tol=0)
        assert a.collided == b.collided and hab.steps == emb.steps == 8
        ga, gb = hab.goal_observation(ep), emb.goal_observation(ep)
        _same_image(ga.rgb, gb.rgb)  # rendered as habitat-lab's InstanceImageGoalSensor does
        assert set(hab._sim.sensors) == {"rgb", "depth", "semantic"}  # the temporary sensors are gone
        ends = ep.goal.view_point_positions()
        assert hab.geodesic_distance(hab.state.position, ends) == pytest.approx(
            emb.geodesic_distance(emb.state.position, ends))
        a = hab.step(Action.STOP)
        assert hab.stopped and hab.episode_over and a.rgb.shape == (72, 96, 3)
    finally:
        hab.close()
        emb.close()


def test_navigate_run_sim_habitat_runs_the_oracle_to_success_through_the_double(double, dataset, tmp_path):
    import json

    assert main(["navigate", "run", "--agent", "oracle", "--sim", "habitat", "--episodes", str(dataset),
                 "--split", "val", "--limit", "2", "--out", str(tmp_path), "--set", "sim.camera.width=96",
                 "--set", "sim.camera.height=72", "--pictures"]) == 0
    assert len(list((tmp_path / "pictures").glob("*.png"))) == 2
    rows = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all("error" not in r for r in rows), rows
    assert [r["success"] for r in rows] == [1.0, 1.0]


def test_check_habitat_passes_every_check_through_the_double(double, dataset, capsys):
    assert main(["sim", "check-habitat", "--episodes", str(dataset), "--split", "val", "--set", "sim.camera.width=96",
                 "--set", "sim.camera.height=72"]) == 0
    out = capsys.readouterr().out
    assert "8 of 8 checks pass" in out and "FAIL" not in out
    assert "| PASS   | TURN_LEFT turned +30.00 deg" in out


def test_check_habitat_fails_loudly_when_the_turn_is_wrong(double, dataset, capsys, monkeypatch):
    """A check that can fail: an adapter whose turns went the other way."""
    from splatsearch.sim import habitat

    monkeypatch.setitem(habitat.ACTIONS, Action.TURN_LEFT, "turn_right")
    assert main(["sim", "check-habitat", "--episodes", str(dataset), "--split", "val", "--set", "sim.camera.width=96",
                 "--set", "sim.camera.height=72"]) == 1
    assert "TURN_LEFT is +turn_deg" in capsys.readouterr().out


def test_val_hard_is_resampled_from_val_episodes_through_the_adapter(double, dataset, tmp_path):
    """The paper's val-hard from val episodes: same starts and goals, goal cameras 0.5-2.5 m from the
    object and 1-2 m above the floor (+-10 deg of jitter), each showing the goal object in >= 3% of I^g."""
    from splatsearch.sim.episodes import load_episodes

    assert main(["episodes", "resample-hard", "--episodes", str(dataset), "--split", "val", "--sim", "habitat",
                 "--out", str(tmp_path), "--set", "sim.camera.width=96", "--set", "sim.camera.height=72"]) == 0
    val = {e.episode_id: e for e in load_episodes(str(dataset), "val")}
    hard = load_episodes(str(tmp_path), "val_hard")
    assert hard and all(e.episode_id in val for e in hard)
    sim = make_simulator(hard[0].scene_id, SimConfig(camera=CAMERA), kind="habitat")
    try:
        for ep in hard:
            before = val[ep.episode_id]
            assert (ep.start_position, ep.goal_object_id, ep.info["split"]) == \
                (before.start_position, before.goal_object_id, "val_hard")
            centre = np.asarray(sim.object(int(ep.goal_object_id)).center)
            for g in ep.goal.image_goals:
                eye = np.asarray(g.position)
                assert 0.5 - 1e-6 <= np.linalg.norm((eye - centre)[[0, 2]]) <= 2.5 + 1e-6 and 1.0 <= eye[1] <= 2.0
                assert g.frame_coverage >= 0.03 and g.object_coverage is None
            goal = sim.goal_observation(ep)
            assert (sim.ground_truth(goal).instance == int(ep.goal_object_id)).mean() >= 0.03
    finally:
        sim.close()
