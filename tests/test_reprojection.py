"""Keyframe reprojection (an NVSM view source of ours): warps against the simulator's renders."""

from __future__ import annotations

import numpy as np
import pytest

from perception_scenes import H, W, observe, orbit_pose, simulator
from splatsearch import geometry
from splatsearch.gaussians.online_map import MapRender
from splatsearch.reprojection import HybridViews, KeyframeStore, ReprojectionConfig, ReprojectionViews


@pytest.fixture(scope="module")
def home():
    sim = simulator()
    yield sim, np.asarray(sim.scene.object(1).center)
    sim.close()


def _store(frames, every=1):
    store = KeyframeStore(ReprojectionConfig(keyframe_every=every))
    for f in frames:
        store.add(f.rgb, f.depth, f.K, f.pose_c2w, [(1, np.zeros(3))])
    return store


def test_a_frame_warped_into_its_own_camera_is_itself_with_holes_where_depth_is_missing(home):
    sim, center = home
    obs = observe(sim, orbit_pose(center, 30.0))
    depth = obs.depth.copy()
    depth[:, :40] = 0.0  # no depth in the left quarter: nothing reaches those pixels
    store = KeyframeStore()
    store.add(obs.rgb, depth, obs.K, obs.pose_c2w, [(1, center)])
    r = store.views(1, center).render(obs.pose_c2w, obs.K, W, H)
    hit = r.opacity > 0
    expected = depth > 0
    np.testing.assert_array_equal(hit, expected)
    same = (r.rgb[hit] == obs.rgb[hit]).all(axis=1) & np.isclose(r.depth[hit], depth[hit], rtol=1e-5)
    assert same.mean() > 0.999  # the depth test may hide a lone far pixel between near ones


def test_novel_view_matches_the_simulator_where_frames_reach(home):
    sim, center = home
    frames = [observe(sim, orbit_pose(center, az)) for az in (0.0, 40.0, 80.0)]
    store = _store(frames)
    pose = orbit_pose(center, 20.0, radius=1.4, height=1.1)  # between the frames, closer and higher
    K = geometry.intrinsics_from_hfov(96, 96, 60.0)
    r = store.views(1, center).render(pose, K, 96, 96)
    truth = sim.render(pose, K, (96, 96))
    hit, seen = r.opacity > 0, truth.depth > 0
    assert (hit & seen).sum() > 0.9 * seen.sum() and not (hit & ~seen).sum() > 0.02 * hit.sum()
    hit &= seen
    depth_err = np.abs(r.depth[hit] - truth.depth[hit])
    assert np.median(depth_err) < 0.01
    mse = ((r.rgb[hit].astype(float) - truth.rgb[hit].astype(float)) ** 2).mean()
    assert 10 * np.log10(255 ** 2 / mse) > 20.0  # dB on the reached pixels
    # a camera looking where no frame looked sees holes only
    away = geometry.look_at(np.array([center[0], 1.0, center[2]]), np.array([center[0] + 1.0, 1.0, -5.0]))
    assert store.views(1, center).render(away, K, 96, 96).opacity.mean() < 0.05


def test_points_cover_their_pixel_footprint_and_holes_stay_exactly_where_nothing_lands():
    """A fronto-parallel wall at 2 m covering the left half of a 64x64 view, from points 4x sparser than
    its pixels: the splats close the gaps, and the right half stays a hole, to the column."""
    from splatsearch.reprojection import forward_warp

    K = geometry.intrinsics_from_hfov(64, 64, 60.0)
    pose = np.eye(4)
    step = 2.0 / K[0, 0] * 2  # two pixels apart
    xs = np.arange(-2.0 * K[0, 2] / K[0, 0], 0.0, step) + step / 2
    ys = np.arange(-2.0 * K[1, 2] / K[1, 1], 2.0 * K[1, 2] / K[1, 1], step) + step / 2
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, 2.0)], axis=1)
    colors = np.full((len(pts), 3), 200, np.uint8)
    r = forward_warp(pts, colors, np.full(len(pts), step), pose, K, 64, 64)
    assert r.opacity[:, :32].all() and not r.opacity[:, 32:].any()
    assert (r.rgb[:, :32] == 200).all()


def test_the_store_keeps_first_sightings_and_drops_the_farthest_frame():
    cfg = ReprojectionConfig(keyframe_every=3, frames_per_object=2)
    store = KeyframeStore(cfg)
    rgb, depth, K = np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.float32), np.eye(3)

    def pose(x):
        p = np.eye(4)
        p[0, 3] = x
        return p

    kept = [store.add(rgb, depth, K, pose(x), [(7, np.zeros(3))]) for x in (5.0, 1.0, 2.0, 3.0)]
    assert kept == [True, False, False, True]  # the first sighting, then every 3rd frame
    assert store.add(rgb, depth, K, pose(9.0), [(8, np.zeros(3))])  # a new object's first sighting
    assert store.add(rgb, depth, K, pose(0.5), []) is False
    store.add(rgb, depth, K, pose(0.5), [(7, np.zeros(3))])
    store.add(rgb, depth, K, pose(0.5), [(7, np.zeros(3))])
    store.add(rgb, depth, K, pose(0.5), [(7, np.zeros(3))])  # the 3rd again: kept, the one at x = 5 is dropped
    xs = sorted(store.frames[i].position[0] for i in store.by_entry[7])
    assert xs == [0.5, 3.0] and len(store.frames) == 3
    with pytest.raises(ValueError, match="no keyframe"):
        store.views(99, np.zeros(3))


class _Const:
    def __init__(self, value, opacity):
        self.value, self.opacity = value, opacity

    def render_views(self, poses, K, w, h):
        n = len(poses)
        op = np.broadcast_to(self.opacity, (n, h, w)).astype(np.float32)
        return MapRender(np.full((n, h, w, 3), self.value, np.uint8), np.full((n, h, w), 1.0, np.float32), op)


def test_hybrid_fills_only_the_reprojection_holes_and_only_where_the_map_has_data():
    cols = np.arange(8)[None, :].repeat(4, 0)
    primary, fill = _Const(10, (cols < 4).astype(float)), _Const(200, (cols < 6).astype(float))
    r = HybridViews(primary, fill).render(np.eye(4), np.eye(3), 8, 4)
    assert (r.rgb[:, :4] == 10).all() and (r.rgb[:, 4:6] == 200).all()
    np.testing.assert_array_equal(r.opacity > 0.5, cols < 6)


def test_views_use_the_frames_seen_from_the_nearest_directions():
    center = np.zeros(3)
    frames = [type("F", (), {"position": np.array(p, float)})() for p in ([3, 0, 0], [0, 0, 3], [-3, 0, 0])]
    v = ReprojectionViews(frames, center, ReprojectionConfig(frames_per_view=2))
    near = v._nearest_frames(np.array([1.0, 0.0, 1.2]))
    assert [f.position.tolist() for f in near] == [[0, 0, 3], [3, 0, 0]]


def _splat_by_hand(points, colors, footprint, pose, K, width, height, max_splat):
    """forward_warp's z-buffer written pixel by pixel: nearest point wins, the earlier on a tie."""
    depth, rgb = np.full((height, width), np.inf), np.zeros((height, width, 3), np.uint8)
    uv, z = geometry.project(points.astype(np.float64), pose, K)
    for i in range(len(points)):
        u, v = uv[i]
        if not (z[i] > 0.05 and 0 <= u < width and 0 <= v < height):
            continue
        k = int(np.clip(np.ceil(footprint[i] * K[0, 0] / z[i] - 1e-3), 1, max_splat))
        for a in range(k):
            for b in range(k):
                row, col = int(np.floor(v + a - (k - 1) / 2)), int(np.floor(u + b - (k - 1) / 2))
                if 0 <= row < height and 0 <= col < width and z[i] < depth[row, col]:
                    depth[row, col], rgb[row, col] = z[i], colors[i]
    return depth, rgb


def _depth_test_by_hand(depth, rgb, ratio, min_front=4):
    out_d, out_c = depth.copy(), rgb.copy()
    h, w = depth.shape
    for y in range(h):
        for x in range(w):
            if not np.isfinite(depth[y, x]):
                continue
            nbrs = [(y + dy, x + dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
                    if (dy or dx) and 0 <= y + dy < h and 0 <= x + dx < w]
            if sum(depth[p] * ratio < depth[y, x] for p in nbrs) >= min_front:
                best = min(nbrs, key=lambda p: depth[p])  # min keeps the first of equal depths
                out_d[y, x], out_c[y, x] = depth[best], rgb[best]
    return out_d, out_c


def test_forward_warp_equals_the_z_buffer_and_depth_test_written_by_hand():
    """Random points at 1-4 m with splats of 1-4 px, as lists of keyframes and as one array."""
    from splatsearch.reprojection import _depth_test, forward_warp

    rng = np.random.default_rng(3)
    K = geometry.intrinsics_from_hfov(24, 20, 70.0)
    pose = geometry.look_at(np.array([0.1, 1.0, -0.2]), np.array([0.3, 0.9, 3.0]))
    pts = np.stack([rng.uniform(-1.5, 2.0, 600), rng.uniform(0.0, 2.0, 600), rng.uniform(1.0, 4.0, 600)], 1)
    pts[300:320] = pts[280:300]  # exact duplicates: the earlier point wins
    colors = rng.integers(0, 256, (600, 3)).astype(np.uint8)
    footprint = rng.uniform(0.002, 0.3, 600).astype(np.float32)
    depth, rgb = _splat_by_hand(pts.astype(np.float32), colors, footprint, pose, K, 24, 20, 4)
    want_d, want_c = _depth_test_by_hand(depth, rgb, 1.05)
    assert (want_d != depth).any()  # the case exercises the see-through test
    got_d, got_c = _depth_test(depth, rgb, 1.05)
    assert np.array_equal(got_d, want_d) and np.array_equal(got_c, want_c)
    one = forward_warp(pts.astype(np.float32), colors, footprint, pose, K, 24, 20)
    split = forward_warp([pts[:250].astype(np.float32), pts[250:].astype(np.float32)], [colors[:250], colors[250:]],
                         [footprint[:250], footprint[250:]], pose, K, 24, 20)
    for r in (one, split):
        hit = np.isfinite(want_d)
        assert np.array_equal(r.opacity, hit.astype(np.float32)) and np.array_equal(r.rgb, want_c)
        np.testing.assert_allclose(r.depth, np.where(hit, want_d, 0.0), rtol=1e-6)
