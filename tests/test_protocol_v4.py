"""Bench protocol version 4: val_hard is val re-sampled as the paper builds HM3D-val-hard (every episode has
a val twin that differs only in its goal image, the goal cameras drawn as the paper's V.A says), starts the
robot's actions cannot leave are refused, and the shipped files are what the generator writes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch.protocol import load_protocol, protocol_of_cells, set_folder
from splatsearch.sim.episodes import load_episodes
from splatsearch.sim.lattice import lattice_path
from splatsearch.sim.navgrid import NavGrid

PROTO = load_protocol()


def _splits(set_name):
    root = set_folder(PROTO.episodes, set_name)
    return load_episodes(root, "val"), load_episodes(root, "val_hard")


def test_the_shipped_protocol_is_version_4_with_val_hard_twinned_to_val():
    assert PROTO.version == 4 and PROTO.generator == "protocol_v4"
    for set_name in ("tune", "test"):
        specs = PROTO.split_specs(set_name)
        assert specs["val_hard"].twin_of == "val" and specs["val_hard"].scenes == specs["val"].scenes


@pytest.mark.parametrize("set_name", ["tune", "test"])
def test_every_val_hard_episode_has_its_val_twin(set_name):
    """Same id, home, start, heading, goal object and view points; another goal image."""
    val, hard = _splits(set_name)
    twins = {(e.scene_id, e.episode_id): e for e in val}
    assert len(hard) == len(val) == PROTO.split_specs(set_name)["val_hard"].episodes
    for h in hard:
        v = twins[(h.scene_id, h.episode_id)]
        assert (h.start_position, h.start_rotation, h.goal_object_id, h.object_category) == \
            (v.start_position, v.start_rotation, v.goal_object_id, v.object_category)
        assert h.goal.view_points == v.goal.view_points and h.goal.position == v.goal.position
        assert h.image_goal.position != v.image_goal.position
        assert h.info["split"] == "val_hard" and v.info["split"] == "val"


@pytest.mark.parametrize("set_name", ["tune", "test"])
def test_val_hard_goal_cameras_are_drawn_as_the_paper_says(set_name):
    """r in [0.5, 2.5] m from the object (horizontally), azimuth in (0, pi] (no mirror), 1-2 m above the
    floor, looking at the object within the +-10 degree yaw and pitch perturbation, and the coverage filters."""
    _, hard = _splits(set_name)
    cameras = 0
    for ep in hard:
        centre = np.asarray(ep.goal.position)
        for img in ep.goal.image_goals:
            eye = np.asarray(img.position)
            dx, dz = eye[0] - centre[0], eye[2] - centre[2]
            assert 0.5 - 1e-6 <= math.hypot(dx, dz) <= 2.5 + 1e-6
            assert 0.0 < math.atan2(dz, dx) <= math.pi + 1e-9
            assert 1.0 - 1e-6 <= eye[1] - ep.start_position[1] <= 2.0 + 1e-6
            forward = img.pose_c2w()[:3, 2]  # the camera looks along its +z
            to_object = (centre - eye) / np.linalg.norm(centre - eye)
            assert math.degrees(math.acos(np.clip(forward @ to_object, -1, 1))) <= math.hypot(10, 10) + 0.5
            assert img.object_coverage >= 0.7 and img.frame_coverage >= 0.03
            cameras += 1
    assert cameras >= len(hard)


def test_goal_cameras_and_distances_are_rounded():
    val, hard = _splits("tune")
    for ep in [*val, *hard]:
        values = [*ep.start_rotation, ep.goal.radius, ep.info["geodesic_distance"]]
        values += [v for img in ep.goal.image_goals for v in (*img.position, *img.rotation)]
        assert all(round(v, 6) == v for v in values)


def _pocket_grid() -> NavGrid:
    """An open area (x 2-3 m) and, 1.6 m away, a pocket joined to it by a corridor one cell wide along +x: FMM
    calls the pocket reachable, but a robot in it reaches the corridor only facing along x."""
    nav = np.zeros((60, 60), bool)
    nav[:, 40:60] = True
    nav[28:31, 5:8] = True
    nav[29, 5:41] = True
    return NavGrid(nav, (0.0, 0.0), 0.05)


def test_a_boxed_in_start_has_no_lattice_path_though_fmm_reaches_it():
    g = _pocket_grid()
    start, end = g.to_world((29, 6)), np.array([[2.5, 1.45]])
    assert g.reachable[29, 6] and math.isfinite(g.geodesic_distance(start, end))
    assert lattice_path(g, start, math.radians(15), end, 0.25, 30.0, 0.1) is None  # no heading along x
    path = lattice_path(g, start, 0.0, end, 0.25, 30.0, 0.1)  # turning by 30 degrees reaches +-x
    assert path is not None and path[-1].name == "STOP"


def test_the_generator_refuses_a_start_without_a_lattice_path(monkeypatch):
    """With require_lattice_path, a start whose lattice search fails is drawn again, and after start_tries
    failures the episode is not written."""
    import splatsearch.sim.episode_generation as gen
    from splatsearch.sim.episode_generation import EpisodeConfig, generate_scene_episodes

    calls = []
    monkeypatch.setattr(gen, "lattice_path", lambda *a, **k: calls.append(1))  # never a path
    cfg = EpisodeConfig(require_lattice_path=True, start_tries=3)
    assert generate_scene_episodes("embedded/val/0", "val", 2, 0, cfg=cfg) == []
    assert len(calls) == 6  # 3 tries for each of the 2 episodes
    assert len(generate_scene_episodes("embedded/val/0", "val", 2, 0)) == 2  # versions 1-3: no check


def test_a_report_reads_version_3_cells_against_version_3():
    """Table II and III of version 3 name a protocol file that no longer exists: their episodes' hashes find
    configs/bench/protocol_v3.yaml, not today's version 4."""
    v3 = protocol_of_cells("/nowhere/protocol.yaml", "test",
                           {"a995103b4d23ed08a9ed24d03265ec3a0b327df22a9f37291fd090d5a43b5d53"})
    assert v3.version == 3 and v3.path.name == "protocol_v3.yaml" and v3.table("II").baseline == "frontier_greedy"
    assert protocol_of_cells(None, "test", {"f" * 64}).version == 4
