"""The embedded simulator: determinism, rendering against an analytic ray cast, projection,
collisions, geodesics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch import geometry
from splatsearch.sim import Action, EmbeddedSimulator, build_scene, make_simulator
from splatsearch.sim.objects import Part
from splatsearch.sim.scene import Scene


def _box_scene() -> Scene:
    """A 4 x 4 m room-less floor with two boxes of known size (instances 1 and 2)."""
    parts = [Part(np.array([0.0, -0.05, 0.0]), np.array([4.0, 0.0, 4.0]), 0),
             Part(np.array([1.0, 0.0, 1.0]), np.array([1.6, 0.9, 1.5]), 1),
             Part(np.array([2.4, 0.0, 2.0]), np.array([3.0, 1.5, 2.8]), 2)]
    from splatsearch.sim.base import ObjectInfo

    objs = [ObjectInfo(1, "chair", (1.3, 0.45, 1.25), (0.6, 0.9, 0.5), 0, "office"),
            ObjectInfo(2, "table", (2.7, 0.75, 2.4), (0.6, 1.5, 0.8), 0, "office")]
    tex = np.random.default_rng(0).integers(0, 255, size=(3, 16, 16, 3), dtype=np.uint8)
    return Scene("embedded/test/0", 0, [], [], parts, [0, 1, 2], objs, tex, np.zeros(2), np.array([4.0, 4.0]),
                 {1: [1], 2: [2]})


def _raycast(parts, instances, pose, K, w, h):
    """Analytic z-depth and instance id of axis-aligned boxes (slab method) per pixel centre."""
    v, u = np.mgrid[0:h, 0:w]
    dirs_c = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    dirs = dirs_c.reshape(-1, 3) @ pose[:3, :3].T  # world directions with camera z = 1
    o = pose[:3, 3]
    best = np.full(len(dirs), np.inf)
    inst = np.zeros(len(dirs), np.int32)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, i in zip(parts, instances):
            t0, t1 = (p.lo - o) / dirs, (p.hi - o) / dirs
            tn = np.nanmax(np.minimum(t0, t1), axis=1)
            tf = np.nanmin(np.maximum(t0, t1), axis=1)
            hit = (tf >= tn) & (tn > 0) & (tn < best)
            best[hit], inst[hit] = tn[hit], i
    depth = np.where(np.isfinite(best), best, 0.0)  # t along a ray of camera-z 1 is the z-depth
    return depth.reshape(h, w), inst.reshape(h, w)


@pytest.fixture(scope="module")
def box_sim():
    sim = EmbeddedSimulator("embedded/test/0", scene=_box_scene())
    yield sim
    sim.close()


def test_render_matches_analytic_raycast(box_sim):
    K = geometry.intrinsics_from_hfov(160, 120, 79.0)
    pose = geometry.look_at([0.3, 1.2, 0.2], [2.0, 0.5, 2.0])
    r = box_sim.render(pose, K, (160, 120))
    depth, inst = _raycast(box_sim.scene.parts, box_sim.scene.part_instance, pose, K, 160, 120)
    agree = (r.instance == inst).mean()
    assert agree > 0.99, agree  # only silhouette pixels may differ
    both = (depth > 0) & (r.depth > 0) & (r.instance == inst)
    assert np.median(np.abs(r.depth[both] - depth[both])) < 1e-4
    assert np.percentile(np.abs(r.depth[both] - depth[both]), 99) < 1e-2
    assert set(np.unique(r.semantic)) <= {0, 3, 4}  # chair and table class ids


def test_projected_point_lands_where_it_renders(box_sim):
    K = geometry.intrinsics_from_hfov(200, 150, 60.0)
    pose = geometry.look_at([0.2, 2.4, 3.8], [2.7, 0.75, 2.4])  # from above: the top face shows
    r = box_sim.render(pose, K, (200, 150))
    centre_top = np.array([[2.7, 1.5, 2.4]])  # top face centre of box 2
    uv, z = geometry.project(centre_top, pose, K)
    u, v = int(uv[0, 0]), int(uv[0, 1])
    assert r.instance[v + 1, u] == 2
    assert abs(r.depth[v + 1, u] - z[0]) < 0.05
    # and back: the pixel's depth back-projects onto the box's top face
    p = geometry.backproject(r.depth, K, pose, np.array([[u, v + 2]]))[0]
    assert abs(p[1] - 1.5) < 0.03


def test_same_seed_same_home():
    a, b = build_scene("embedded/val/4"), build_scene("embedded/val/4")
    assert np.array_equal(a.textures, b.textures)
    assert [(p.lo.tolist(), p.hi.tolist(), p.layer) for p in a.parts] == [(p.lo.tolist(), p.hi.tolist(), p.layer)
                                                                          for p in b.parts]
    c = build_scene("embedded/val/5")
    assert len(c.parts) != len(a.parts) or not np.array_equal(c.textures, a.textures)


def test_homes_have_rooms_classes_and_several_instances():
    counts = {}
    for i in range(4):
        s = build_scene(f"embedded/train/{i}")
        assert len(s.rooms) >= 3 and len(s.doors) == len(s.rooms) - 1
        for o in s.objects:
            counts[o.category] = counts.get(o.category, 0) + 1
    for cls in ("tv", "sofa", "chair", "table", "plant", "monitor"):
        assert counts.get(cls, 0) >= 2, counts


def test_walls_block_motion():
    sim = EmbeddedSimulator("embedded/train/0")
    try:
        rng = np.random.default_rng(1)
        for _ in range(5):
            sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-math.pi, math.pi)))
            for _ in range(60):
                before = sim.state.position.copy()
                obs = sim.step(Action.MOVE_FORWARD)
                if obs.collided:
                    assert np.allclose(sim.state.position, before)  # no sliding by default
                assert sim.nav.is_navigable(sim.state.position[[0, 2]])
                if sim.episode_over:
                    break
    finally:
        sim.close()


def test_geodesic_at_least_euclidean_and_inf_when_unreachable():
    sim = EmbeddedSimulator("embedded/train/1")
    try:
        rng = np.random.default_rng(2)
        for _ in range(20):
            a, b = sim.random_navigable_point(rng), sim.random_navigable_point(rng)
            d = sim.geodesic_distance(a, [b])
            assert d >= np.linalg.norm(a - b) - 1e-6
        blocked = np.argwhere(sim.nav.occupied)[len(np.argwhere(sim.nav.occupied)) // 2]
        xz = sim.nav.to_world(blocked)
        assert sim.geodesic_distance(sim.random_navigable_point(rng), [[xz[0], 0, xz[1]]]) == math.inf
    finally:
        sim.close()


def test_observation_shapes_and_turns():
    sim = make_simulator("embedded/train/2")
    try:
        obs = sim.reset_to(sim.random_navigable_point(np.random.default_rng(0)), 0.0)
        assert obs.rgb.shape == (240, 320, 3) and obs.rgb.dtype == np.uint8
        assert obs.depth.shape == (240, 320) and obs.depth.dtype == np.float32
        assert obs.pose_c2w.shape == (4, 4) and np.allclose(obs.K, geometry.intrinsics_from_hfov(320, 240, 79))
        sim.step(Action.TURN_LEFT)
        assert math.isclose(sim.state.yaw, math.radians(30))
        sim.step(Action.STOP)
        assert sim.episode_over
        with pytest.raises(RuntimeError, match="episode is over"):
            sim.step(Action.MOVE_FORWARD)
    finally:
        sim.close()


@pytest.mark.parametrize("bad", ["embedded/nosuch/0", "hm3d/val/3", "embedded/val/x", "val/3"])
def test_unknown_scene_id_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="unknown scene id"):
        make_simulator(bad)


def test_geometry_roundtrips():
    rng = np.random.default_rng(0)
    for _ in range(10):
        yaw = float(rng.uniform(-3, 3))
        assert math.isclose(geometry.yaw_from_quat_xyzw(geometry.quat_xyzw_from_yaw(yaw)), yaw, abs_tol=1e-9)
        pose = geometry.look_at(rng.normal(size=3), rng.normal(size=3) + 3)
        pos, rot = geometry.c2w_to_habitat_camera(pose)
        assert np.allclose(geometry.habitat_camera_to_c2w(pos, rot), pose, atol=1e-9)
    # an agent with yaw 0 looks down -Z with an upright OpenCV camera (y down)
    c2w = geometry.camera_pose([0, 0, 0], 0.0, 0.88)
    assert np.allclose(c2w[:3, 2], [0, 0, -1]) and np.allclose(c2w[:3, 1], [0, -1, 0])
