"""The online sparse map (Eq. 3-5): SSIM, the densification mask, growth, opacity, reload, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from gaussians_scenes import box_room_frame
from splatsearch import geometry
from splatsearch.gaussians.io import load_ply, save_ply
from splatsearch.gaussians.online_map import MapConfig, OnlineGaussianMap, densify_mask
from splatsearch.gaussians.ssim import ssim, ssim_map

W, H = 96, 72
K = geometry.intrinsics_from_hfov(W, H, 79.0)
POSE = geometry.look_at([0.0, 1.2, 0.0], [0.3, 1.1, 2.0])


def _mapped(hole=None, frames=4) -> OnlineGaussianMap:
    """A map of one view, updated ``frames`` times (4 = every offset of the densification grid)."""
    m = OnlineGaussianMap(MapConfig(iterations=3))
    rgb, depth = box_room_frame(POSE, K, W, H, hole=hole)
    for _ in range(frames):
        m.update(rgb, depth, K, POSE)
    return m


def test_ssim_matches_skimage():
    rng = np.random.default_rng(0)
    a = rng.random((40, 52, 3))
    b = np.clip(a + 0.15 * rng.standard_normal(a.shape), 0, 1)
    ref = structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                data_range=1.0, channel_axis=2)
    assert ssim(torch.tensor(a), torch.tensor(b)).item() == pytest.approx(ref, abs=1e-6)
    _, full = structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                    data_range=1.0, channel_axis=2, full=True)
    np.testing.assert_allclose(ssim_map(torch.tensor(a), torch.tensor(b)).numpy(), full[5:-5, 5:-5].mean(-1), atol=1e-6)
    assert ssim(torch.tensor(a), torch.tensor(a)).item() == pytest.approx(1.0, abs=1e-6)


def test_densify_mask_is_eq5():
    opacity = torch.tensor([[0.1, 0.9, 0.9, 0.9], [0.9, 0.9, 0.9, 0.9]])
    rendered = torch.tensor([[2.0, 2.0, 2.0, 2.0], [2.0, 2.0, 2.0, 2.0]])
    observed = torch.tensor([[2.0, 1.0, 3.0, 2.01], [2.0, 2.02, 1.98, 0.0]])  # 0 = invalid
    valid = observed > 0
    mask, tau_M = densify_mask(opacity, rendered, observed, valid, tau_o=0.5, depth_error_factor=1.0)
    errors = torch.tensor([1.0, 1.0, 0.01, 0.0, 0.02, 0.02])  # |D - D^| on the 6 valid, mapped pixels
    assert tau_M == pytest.approx(float(errors.median()))
    expected = torch.tensor([[True, True, False, False], [False, False, False, False]])
    assert torch.equal(mask, expected)  # low opacity; in front by > tau_M; never behind or invalid


def test_unobserved_regions_have_low_opacity_and_mapped_high():
    hole = (20, 20, 50, 50)  # no depth in this box: the map cannot observe it
    m = _mapped(hole=hole)
    opacity = m.render(POSE, K, W, H).opacity
    inner = opacity[28:42, 28:42]
    outside = np.ones((H, W), bool)
    outside[16:54, 16:54] = False
    assert inner.mean() < 0.3
    assert (opacity[outside] > 0.7).mean() > 0.97
    mask = opacity < 0.5  # NVSM's missing pixels (nvsm.opacity_threshold)
    assert mask[28:42, 28:42].mean() > 0.8 and mask[outside].mean() < 0.05


def test_map_grows_only_where_eq5_says():
    m = _mapped()
    n0 = len(m)
    rgb, depth = box_room_frame(POSE, K, W, H)
    assert m.update(rgb, depth, K, POSE).added <= 0.01 * n0  # the same view adds (almost) nothing
    # An object appears 1 m in front of the wall in a box of pixels: only there may the map grow.
    near = depth.copy()
    near[10:40, 50:80] -= 1.0
    stats = m.update(rgb, near, K, POSE)
    assert stats.added > 20
    uv, z = geometry.project(m.means[-stats.added:].double().numpy(), POSE, K)
    assert np.all((uv[:, 0] >= 50 - 2) & (uv[:, 0] <= 80 + 2) & (uv[:, 1] >= 10 - 2) & (uv[:, 1] <= 40 + 2))
    v, u = np.clip(uv[:, 1].astype(int), 0, H - 1), np.clip(uv[:, 0].astype(int), 0, W - 1)
    np.testing.assert_allclose(z, near[v, u], rtol=0.05)


def test_map_reloads_to_the_same_renders(tmp_path):
    m = _mapped(frames=1)
    before = m.render(POSE, K, W, H)
    again = OnlineGaussianMap.load(m.save(tmp_path / "map.safetensors"))
    assert again.config == m.config and len(again) == len(m)
    for a, b in zip(before, again.render(POSE, K, W, H)):
        np.testing.assert_array_equal(a, b)
    from_ply = OnlineGaussianMap(m.config, gaussians=load_ply(save_ply(tmp_path / "map.ply", m.gaussians)))
    for a, b in zip(before, from_ply.render(POSE, K, W, H)):
        np.testing.assert_allclose(a.astype(np.float32), b.astype(np.float32), atol=1.0)


def test_bad_frames_raise_or_are_masked():
    m = OnlineGaussianMap()
    rgb, depth = box_room_frame(POSE, K, W, H)
    with pytest.raises(ValueError, match="does not match"):
        m.update(rgb[:-1], depth, K, POSE)
    with pytest.raises(ValueError, match="at least"):
        m.update(rgb[:0], depth[:0], K, POSE)
    with pytest.raises(ValueError, match="uint8"):
        m.update(rgb.astype(np.float32), depth, K, POSE)
    with pytest.raises(ValueError, match="4x4"):
        m.update(rgb, depth, K, POSE[:3])
    with pytest.raises(ValueError, match="finite"):
        m.update(rgb, depth, K, np.full((4, 4), np.nan))
    assert m.update(rgb, np.zeros_like(depth), K, POSE).added == 0  # no valid depth: nothing to add
    bad = depth.copy()
    bad[:, :40] = np.nan
    bad[:5] = np.inf
    stats = m.update(rgb, bad, K, POSE)  # NaN / inf depth are masked out
    assert stats.added > 0 and len(m) == stats.gaussians
    assert all(torch.isfinite(t).all() for t in m.gaussians.tensors().values())
    uv, _ = geometry.project(m.means.double().numpy(), POSE, K)
    assert np.all(uv[:, 0] >= 40 - 2) and np.all(uv[:, 1] >= 5 - 2)


def test_map_fidelity_on_training_and_novel_views():
    """PSNR of the map built from three frames (each seen twice) against the analytic room: the
    middle training view, and the observed pixels (opacity >= 0.5, 61% of them) of a novel view turned
    towards the corner; both rise with the Adam iterations per frame (measured: train 27.9 / 29.5 /
    31.5 dB and novel 25.4 / 26.4 / 27.9 dB for 1 / 2 / 4 iterations)."""
    from splatsearch.image_metrics import psnr

    train = [geometry.look_at([x, 1.2, 0.0], [0.3, 1.1, 2.0]) for x in (-0.2, 0.0, 0.2)]
    novel = geometry.look_at([0.1, 1.3, 0.1], [1.4, 1.0, 1.6])
    scores = []
    for iterations in (1, 2, 4):
        m = OnlineGaussianMap(MapConfig(iterations=iterations))
        for pose in train + train:
            m.update(*box_room_frame(pose, K, W, H), K, pose)
        seen = m.render(novel, K, W, H)
        scores.append((psnr(m.render(train[1], K, W, H).rgb, box_room_frame(train[1], K, W, H)[0]),
                       psnr(seen.rgb, box_room_frame(novel, K, W, H)[0], seen.opacity >= 0.5)))
    assert scores[0][0] > 27.5 and scores[0][1] > 25.0  # the default, 1 iteration
    for (train_a, novel_a), (train_b, novel_b) in zip(scores, scores[1:]):
        assert train_b > train_a - 0.2 and novel_b > novel_a - 0.2
