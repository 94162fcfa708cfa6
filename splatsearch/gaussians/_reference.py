"""A small, readable pure-PyTorch rasterizer: the ground truth that tests hold the fast backends to.

Dense: every pixel against every visible Gaussian, sorted by depth, composited with cumulative
products, with the same projection and constants as the fast backends (alpha clamp 0.999, skip
alpha < 1/255, stop at transmittance <= 1e-4). Memory is O(C H W N): small scenes only.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._kernels import ALPHA_MAX, T_MIN
from .params import Gaussians
from .projection import ALPHA_MIN, opacity_extent, project
from .rasterizer import RenderOutput, check_cameras, expected_depth


def _composite_camera(means2d: Tensor, conics: Tensor, colors: Tensor, opacities: Tensor, depths: Tensor,
                      width: int, height: int) -> tuple[Tensor, Tensor, Tensor]:
    """One camera's N' visible Gaussians -> rgb [H, W, 3], alpha-weighted depth [H, W], alpha [H, W]."""
    order = torch.argsort(depths.detach())
    means2d, conics, colors, opacities, depths = (t[order] for t in (means2d, conics, colors, opacities, depths))
    ys, xs = torch.meshgrid(torch.arange(height, dtype=means2d.dtype), torch.arange(width, dtype=means2d.dtype),
                            indexing="ij")
    pix = torch.stack([xs, ys], -1).reshape(-1, 1, 2) + 0.5  # [P, 1, 2] pixel centres
    d = pix - means2d[None]  # [P, N', 2]
    a, b, c = conics.unbind(-1)
    sigma = 0.5 * (a * d[..., 0] ** 2 + c * d[..., 1] ** 2) + b * d[..., 0] * d[..., 1]  # [P, N']
    alpha = torch.clamp(opacities * torch.exp(-sigma), max=ALPHA_MAX)
    alpha = torch.where((sigma >= 0) & (alpha >= ALPHA_MIN), alpha, torch.zeros_like(alpha))
    # A pixel stops at the first Gaussian that would take its transmittance to <= T_MIN; T only falls,
    # so the Gaussians dropped are exactly those whose inclusive transmittance is <= T_MIN.
    keep = torch.cumprod(1.0 - alpha.detach(), dim=1) > T_MIN
    alpha = alpha * keep
    T = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1.0 - alpha[:, :-1]], 1), dim=1)
    w = alpha * T  # [P, N']
    shape = (height, width)
    return (w @ colors).reshape(*shape, 3), (w @ depths).reshape(shape), w.sum(1).reshape(shape)


def reference_rasterize(gaussians: Gaussians, viewmats: Tensor, Ks: Tensor, width: int, height: int) -> RenderOutput:
    """Same contract as :class:`splatsearch.gaussians.rasterizer.Rasterizer`; any float dtype.

    Args:
        gaussians: N Gaussians, any float dtype (the cameras are cast to it).
        viewmats: [C, 4, 4] OpenCV world-to-camera matrices.
        Ks: [C, 3, 3] pinhole intrinsics.
        width: image width W, pixels.
        height: image height H, pixels.

    Returns:
        rgb [C, H, W, 3], expected z-depth [C, H, W] in metres (0 where nothing was rendered) and
        alpha [C, H, W], all in the Gaussians' dtype.
    """
    check_cameras(viewmats, Ks, width, height)
    dtype = gaussians.means.dtype
    opac = gaussians.opacities
    proj = project(gaussians.means[None], gaussians.quats[None], gaussians.scales[None], viewmats.to(dtype)[:, None],
                   Ks.to(dtype)[:, None], width, height, extent=opacity_extent(opac.detach()))  # [C, N, ...]
    outs = []
    for cam in range(viewmats.shape[0]):
        vis = (proj.radii[cam] > 0).all(-1)
        outs.append(_composite_camera(proj.means2d[cam][vis], proj.conics[cam][vis], gaussians.colors[vis],
                                      opac[vis], proj.depths[cam][vis], width, height))
    rgb, acc_depth, alpha = (torch.stack(t) for t in zip(*outs))
    return rgb, expected_depth(acc_depth, alpha), alpha
