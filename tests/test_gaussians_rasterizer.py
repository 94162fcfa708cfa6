"""The CPU rasterizer against the pure-torch reference, finite differences, gsplat's projection."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from gaussians_scenes import cameras, random_gaussians
from splatsearch import geometry
from splatsearch.gaussians import CPURasterizer, Gaussians, default_rasterizer
from splatsearch.gaussians._reference import reference_rasterize
from splatsearch.gaussians.projection import covariances, project

W, H = 64, 48
POSES = [np.eye(4), geometry.look_at([0.8, -0.3, 0.2], [0.0, 0.0, 3.0])]


def _loss(out):
    rgb, depth, alpha = out
    return (rgb * torch.tensor([0.3, -0.5, 1.0])).sum() + 0.1 * depth.sum() + (alpha ** 2).sum()


@pytest.mark.parametrize("seed", [0, 1])
def test_cpu_matches_reference_images_and_gradients(seed):
    g = random_gaussians(400, seed).requires_grad_()
    viewmats, Ks = cameras(W, H, POSES)
    fast = CPURasterizer()(g, viewmats, Ks, W, H)
    ref = reference_rasterize(g, viewmats, Ks, W, H)
    assert fast[2].mean() > 0.3  # the scene covers the images
    for a, b in zip(fast, ref):
        assert a.shape == b.shape
        torch.testing.assert_close(a, b, atol=2e-4, rtol=1e-4)
    grads_fast = torch.autograd.grad(_loss(fast), list(g.tensors().values()))
    grads_ref = torch.autograd.grad(_loss(ref), list(g.tensors().values()))
    for name, a, b in zip(g.tensors(), grads_fast, grads_ref):
        scale = b.abs().max().item()
        assert (a - b).abs().max().item() <= 2e-4 * scale + 1e-5, name


def test_reference_gradients_match_finite_differences():
    g = random_gaussians(6, seed=3, dtype=torch.float64)
    viewmats, Ks = cameras(12, 10, [np.eye(4)], dtype=torch.float64)
    params = [t.requires_grad_() for t in g.tensors().values()]

    def f(*ps):
        rgb, depth, alpha = reference_rasterize(Gaussians(*ps), viewmats, Ks, 12, 10)
        return rgb.sum() + 0.1 * depth.sum() + alpha.sum()

    assert torch.autograd.gradcheck(f, params, eps=1e-6, atol=1e-5, rtol=1e-3)


def test_single_gaussian_renders_where_its_mean_projects():
    pose = geometry.look_at([0.3, 1.2, -0.5], [0.5, 1.0, 2.0])
    mean = np.array([0.9, 1.1, 2.5])
    uv, z = geometry.project(mean[None], pose, geometry.intrinsics_from_hfov(W, H, 70.0))
    g = Gaussians(torch.tensor(mean[None]).float(), torch.tensor([[1.0, 0, 0, 0]]), torch.full((1, 3), np.log(0.15)),
                  torch.tensor([3.0]), torch.tensor([[1.0, 0.5, 0.2]]))
    viewmats, Ks = cameras(W, H, [pose])
    rgb, depth, alpha = CPURasterizer()(g, viewmats, Ks, W, H)
    row, col = np.unravel_index(int(alpha[0].argmax()), (H, W))
    assert abs(col + 0.5 - uv[0, 0]) <= 1.0 and abs(row + 0.5 - uv[0, 1]) <= 1.0
    assert depth[0, row, col].item() == pytest.approx(z[0], rel=1e-4)
    assert alpha[0].max().item() == pytest.approx(torch.sigmoid(torch.tensor(3.0)).item(), rel=0.03)


def test_nothing_visible_gives_empty_images():
    g = random_gaussians(50, seed=0, centre=(0.0, 0.0, -5.0))  # all behind the camera
    viewmats, Ks = cameras(W, H, [np.eye(4)])
    for out in CPURasterizer()(g, viewmats, Ks, W, H):
        assert torch.count_nonzero(out) == 0
    for out in CPURasterizer()(Gaussians.empty(), viewmats, Ks, W, H):
        assert torch.count_nonzero(out) == 0


def test_bad_camera_inputs_raise():
    g = random_gaussians(10, seed=0)
    viewmats, Ks = cameras(W, H, [np.eye(4)])
    with pytest.raises(ValueError, match="viewmats"):
        CPURasterizer()(g, viewmats[0], Ks, W, H)
    with pytest.raises(ValueError, match="Ks"):
        CPURasterizer()(g, viewmats, Ks.repeat(2, 1, 1), W, H)
    with pytest.raises(ValueError, match="size"):
        CPURasterizer()(g, viewmats, Ks, 0, H)
    with pytest.raises(ValueError, match="shape"):
        Gaussians(g.means, g.quats[:, :3], g.log_scales, g.logit_opacities, g.colors)


def test_default_backend_follows_cuda_availability():
    assert isinstance(default_rasterizer(), CPURasterizer) == (not torch.cuda.is_available())


@pytest.mark.skipif(importlib.util.find_spec("gsplat") is None,
                    reason="gsplat not installed (pip install gsplat packaging)")
def test_projection_matches_gsplat_torch_reference():
    from gsplat.cuda._torch_impl import _fully_fused_projection

    g = random_gaussians(300, seed=5)
    viewmats, Ks = cameras(W, H, POSES)
    ours = project(g.means[None], g.quats[None], g.scales[None], viewmats[:, None], Ks[:, None], W, H)
    radii, means2d, depths, conics, _ = _fully_fused_projection(
        g.means, covariances(g.quats, g.scales), viewmats, Ks, W, H, eps2d=0.3, near_plane=0.01)
    visible = (radii > 0).all(-1)
    assert visible.sum() > 100
    torch.testing.assert_close(ours.radii, radii.to(torch.int32))
    torch.testing.assert_close(ours.means2d[visible], means2d[visible])
    torch.testing.assert_close(ours.depths, depths)
    torch.testing.assert_close(ours.conics[visible], conics[visible], rtol=1e-4, atol=1e-5)


def test_cheap_culling_keeps_every_pair_the_projection_keeps():
    """may_be_visible is a superset of project()'s visible pairs (so culling with it changes no
    image), and it does cull: Gaussians spread far around and behind the cameras."""
    from splatsearch.gaussians.projection import may_be_visible, opacity_extent

    g = random_gaussians(3000, seed=7)
    rng = np.random.default_rng(7)
    means = torch.as_tensor(rng.uniform(-6, 6, (3000, 3)), dtype=torch.float32)
    scales = g.scales * torch.as_tensor(rng.uniform(0.2, 20.0, (3000, 1)), dtype=torch.float32)
    viewmats, Ks = cameras(W, H, POSES)
    extent = opacity_extent(g.opacities)
    exact = (project(means[None], g.quats[None], scales[None], viewmats[:, None], Ks[:, None], W, H,
                     extent=extent).radii > 0).all(-1)
    cheap = may_be_visible(means, scales, viewmats, Ks, W, H, extent)
    assert exact.sum() > 100
    assert not (exact & ~cheap).any()
    assert cheap.float().mean() < 0.6
