"""NVSM (paper IV.C): cameras on the hemisphere, the occlusion check, view 0, masks; run without ground truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from perception_scenes import TRUTH, chair_frames
from splatsearch import geometry
from splatsearch.fem import object_score
from splatsearch.nvsm import NVSMConfig, hemisphere_poses, synthesize_views, view_elevation, view_radius
from splatsearch.perception import make_detector, make_matcher, make_segmenter
from splatsearch.soim import ObjectDatabase


class FixedMatcher:
    """E(a, b) = a constant: 0 makes every view look occluded."""

    def __init__(self, n: int):
        self.n, self.calls = n, 0

    def correspondences(self, a, b) -> int:
        self.calls += 1
        return self.n


@pytest.fixture(scope="module")
def entry():
    """The chair's database entry, built from observations whose ground truth was stripped after the
    oracle detected and segmented them."""
    _, frames, gmap = chair_frames()
    db = ObjectDatabase()
    for obs in frames:
        dets = make_segmenter("oracle", ground_truth=TRUTH).segment(
            obs, make_detector("oracle", ground_truth=TRUTH).detect(obs, ["chair"]))
        db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, gmap)
    return db.entries[0]


def test_cameras_lie_on_the_upper_hemisphere_and_look_at_the_centroid():
    c = np.array([1.0, 0.5, -2.0])
    poses = hemisphere_poses(c, np.arange(0, 360, 45.0), 1.5, 20.0)
    K = geometry.intrinsics_from_hfov(64, 64, 60.0)
    eyes = poses[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes - c, axis=1), 1.5)
    np.testing.assert_allclose(eyes[:, 1], c[1] + 1.5 * np.sin(np.radians(20.0)))
    for p in poses:
        uv, z = geometry.project(c[None], p, K)
        np.testing.assert_allclose(uv[0], [32.0, 32.0], atol=1e-9)
        assert z[0] > 0


def test_elevation_is_raised_to_keep_cameras_above_the_floor():
    cfg = NVSMConfig(elevation_deg=0.0, radius_m=1.0, min_camera_height_m=0.3)
    el = view_elevation(np.array([0.0, 0.1, 0.0]), cfg)
    assert 0.1 + np.sin(np.radians(el)) == pytest.approx(0.3)
    assert view_elevation(np.array([0.0, 1.0, 0.0]), cfg) == 0.0
    with pytest.raises(ValueError, match="radius_m"):
        view_elevation(np.array([0.0, -2.0, 0.0]), cfg)


def test_views_are_what_vcicn_consumes(entry):
    _, _, gmap = chair_frames()
    cfg = NVSMConfig(image_size=96)
    nv = synthesize_views(entry, gmap, FixedMatcher(10), cfg)
    n = cfg.n_views
    assert nv.images.shape == (n, 96, 96, 3) and nv.images.dtype == np.uint8
    assert nv.masks.shape == (n, 96, 96) and nv.masks.dtype == bool
    assert nv.poses_c2w.shape == (n, 4, 4) and nv.Ks.shape == (n, 3, 3)
    assert not nv.masks[0].any()  # view 0: the robot's observation, unmasked
    np.testing.assert_array_equal(nv.masks[1:], nv.opacity[1:] < cfg.opacity_threshold)
    assert 0.0 < nv.masks[1:].mean() < 1.0
    eyes = nv.poses_c2w[1:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes - entry.centroid, axis=1), cfg.radius_m)
    assert (eyes[:, 1] >= 0.0 + cfg.min_camera_height_m).all()  # the tiny home's floor is at y = 0
    steps = np.diff(np.unwrap(np.radians(nv.azimuths_deg)))
    np.testing.assert_allclose(np.degrees(steps), 360.0 / n)  # no view was occluded
    # each render is the map seen from its pose
    r = gmap.render(nv.poses_c2w[3], nv.Ks[3], 96, 96)
    np.testing.assert_array_equal(r.rgb, nv.images[3])


def test_view_0_is_the_robot_frame_at_its_pose_and_cropped_K(entry):
    """So the harvester can render the simulator's complete target at every view's (pose, K)."""
    sim, _, gmap = chair_frames()
    nv = synthesize_views(entry, gmap, FixedMatcher(10), NVSMConfig(image_size=96))
    target = sim.render(nv.poses_c2w[0], nv.Ks[0], (96, 96)).rgb
    assert np.abs(target.astype(int) - nv.images[0].astype(int)).mean() < 25  # resampled, same content
    uv, z = geometry.project(entry.centroid[None], nv.poses_c2w[0], nv.Ks[0])
    assert z[0] > 0 and ((uv[0] > 0) & (uv[0] < 96)).all()


def test_occluded_views_are_replaced_by_the_next_angle(entry):
    _, _, gmap = chair_frames()
    cfg = NVSMConfig(image_size=48, max_replacements=2, replacement_step_deg=15.0, backoff_steps=0)
    never = FixedMatcher(0)
    nv = synthesize_views(entry, gmap, never, cfg)
    assert never.calls == 7 * 3 and nv.occluded[1:].all() and not nv.occluded[0]
    assert nv.renders == 7 * 3
    always = synthesize_views(entry, gmap, FixedMatcher(5), cfg)
    np.testing.assert_allclose((nv.azimuths_deg - always.azimuths_deg)[1:] % 360.0, 30.0)
    off = synthesize_views(entry, gmap, never, dataclasses.replace(cfg, occlusion_check=False))
    assert not off.occluded.any()
    # with a back-off step, each angle is first tried 0.7 x closer: (3 angles x 2 radii) tries per view
    backed = synthesize_views(entry, gmap, FixedMatcher(0), dataclasses.replace(cfg, backoff_steps=1))
    assert backed.renders == 7 * 3 * 2


def test_a_camera_in_a_wall_moves_closer_before_it_turns(entry):
    """camera_free rejects every camera farther than 1.2 m: each view is kept at the same angle, 0.7 r_v away."""
    _, _, gmap = chair_frames()
    cfg = NVSMConfig(image_size=48, radius_m=1.5, backoff_factor=0.7, backoff_steps=1)
    nv = synthesize_views(entry, gmap, FixedMatcher(5), cfg,
                          lambda pose: np.linalg.norm(pose[:3, 3] - entry.centroid) < 1.2)
    eyes = nv.poses_c2w[1:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes - entry.centroid, axis=1), 1.05, atol=1e-9)
    np.testing.assert_allclose(np.diff(nv.azimuths_deg[1:]) % 360.0, 45.0, atol=1e-9)
    assert not nv.occluded.any()


def test_cameras_on_two_rings_take_their_elevations_in_turn(entry):
    """elevation_rings_deg [20, 50]: views 1..7 at 20, 50, 20, ... degrees (the camera sets issue 51 compares),
    r_v from the centroid and 45 degrees apart; without rings every view is on elevation_deg's ring, the same
    poses as one elevation for all."""
    _, _, gmap = chair_frames()
    cfg = NVSMConfig(image_size=48, radius_m=1.5, occlusion_check=False)
    two = synthesize_views(entry, gmap, FixedMatcher(5), dataclasses.replace(cfg, elevation_rings_deg=[20.0, 50.0]))
    np.testing.assert_allclose(two.elevations_deg[1:], [20, 50, 20, 50, 20, 50, 20], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(two.poses_c2w[1:, :3, 3] - entry.centroid, axis=1), 1.5, atol=1e-9)
    np.testing.assert_allclose(np.diff(two.azimuths_deg[1:]) % 360.0, 45.0, atol=1e-9)
    one = synthesize_views(entry, gmap, FixedMatcher(5), cfg)
    np.testing.assert_allclose(one.elevations_deg[1:], 20.0, atol=1e-6)
    az = np.arange(7) * 45.0 + 12.5
    np.testing.assert_array_equal(hemisphere_poses(entry.centroid, az, 1.5, 20.0),
                                  hemisphere_poses(entry.centroid, az, 1.5, [20.0] * 7))  # the same floats


def test_object_radius_scales_with_the_object(entry):
    cfg = NVSMConfig(radius_mode="object", radius_per_extent=1.2, min_radius_m=0.8, max_radius_m=2.5)
    x = np.linspace(0.0, 2.0, 101)  # 5-95 percentile span: 1.8 m along x, 0.18 m along y and z
    e = dataclasses.replace(entry, points=np.stack([x, 0.1 * x, 0.1 * x], axis=1))
    assert view_radius(e, cfg) == pytest.approx(1.2 * 1.8)
    small = dataclasses.replace(entry, points=np.zeros((4, 3)))
    assert view_radius(small, cfg) == 0.8
    with pytest.raises(ValueError, match="radius_mode"):
        view_radius(entry, dataclasses.replace(cfg, radius_mode="huge"))


def test_the_recognition_chain_runs_without_ground_truth(entry):
    """SOIM (the fixture) -> NVSM -> FEM with SIFT: nothing after SOIM's oracle detections reads ground truth."""
    sim, frames, gmap = chair_frames()
    sift = make_matcher("sift")
    nv = synthesize_views(entry, gmap, sift, NVSMConfig(image_size=128))
    goal = frames[0].rgb
    score = object_score(goal, nv.images, sift)
    assert score.s_max == max(score.counts) and len(score.counts) == 8
    assert score.best_view == 0  # the goal is the robot's own frame, which view 0 crops
    for i in range(1, 8):  # every novel view shows the chair, rendered (not missing) and textured, from its own angle
        shown = nv.object_masks[i] & ~nv.masks[i].astype(bool)
        assert shown.sum() > 0.3 * nv.object_masks[i].size and nv.images[i][shown].std() > 8, i
        assert np.abs(nv.images[i].astype(int) - nv.images[i - 1]).mean() > 5, i


def test_a_real_occluder_makes_the_check_replace_the_view():
    """An opaque grey board of Gaussians 0.3 m in front of camera 3 of a textured map: SIFT finds no
    correspondence between view 2 and the board, so view 3 is replaced by a camera the board does not
    block (closer along its ray, or the next angle); the views before it do not change."""
    import torch

    from perception_scenes import observe, orbit_pose
    from splatsearch.gaussians import Gaussians
    from splatsearch.gaussians.online_map import OnlineGaussianMap

    sim, _, _ = chair_frames()
    center = np.asarray(sim.scene.object(1).center)
    frames = [observe(sim, orbit_pose(center, az)) for az in range(0, 360, 30)]
    seen = [o.depth[::2, ::2] > 0 for o in frames]
    pts = np.concatenate([geometry.backproject(o.depth, o.K, o.pose_c2w)[::2, ::2][s] for o, s in zip(frames, seen)])
    rgb = np.concatenate([o.rgb[::2, ::2][s] / 255.0 for o, s in zip(frames, seen)])

    def textured_map(board=None):  # Gaussians on the surfaces the frames see, in their colours
        g = Gaussians.from_points(torch.tensor(pts, dtype=torch.float32), torch.tensor(rgb, dtype=torch.float32),
                                  torch.full((len(pts),), 0.01), 0.9)
        if board is not None:
            g.grow(Gaussians.from_points(board, torch.full_like(board, 0.3), torch.full((len(board),), 0.02), 0.99))
        return OnlineGaussianMap(gaussians=g)

    gmap, db = textured_map(), ObjectDatabase()
    for obs in frames[:4]:
        db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w,
                   make_segmenter("oracle", ground_truth=TRUTH).segment(
                       obs, make_detector("oracle", ground_truth=TRUTH).detect(obs, ["chair"])), gmap)
    sift, k = make_matcher("sift"), 3
    cfg = NVSMConfig(n_views=12, image_size=128, replacement_step_deg=20.0)
    free = synthesize_views(db.entries[0], gmap, sift, cfg)
    step = 360.0 / cfg.n_views
    assert not free.occluded[k] and (free.azimuths_deg[k] - free.azimuths_deg[0]) % 360.0 == pytest.approx(k * step)
    eye, (right, up, fwd) = free.poses_c2w[k][:3, 3], free.poses_c2w[k][:3, :3].T
    s = np.linspace(-0.25, 0.25, 26)  # the board fills camera k's 60 deg view at 0.3 m
    board = eye + 0.3 * fwd + s[:, None, None] * right + s[None, :, None] * up
    with_board = textured_map(torch.tensor(board.reshape(-1, 3), dtype=torch.float32))
    behind_board = with_board.render(free.poses_c2w[k], free.Ks[k], cfg.image_size, cfg.image_size).rgb
    assert sift.correspondences(free.images[k - 1], behind_board) < cfg.min_correspondences
    blocked = synthesize_views(db.entries[0], with_board, sift, cfg)
    np.testing.assert_array_equal(blocked.poses_c2w[:k], free.poses_c2w[:k])
    assert not np.allclose(blocked.poses_c2w[k][:3, 3], free.poses_c2w[k][:3, 3]) and not blocked.occluded[k]
    assert sift.correspondences(blocked.images[k - 1], blocked.images[k]) >= cfg.min_correspondences
