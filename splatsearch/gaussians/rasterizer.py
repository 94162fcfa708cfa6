"""The one Rasterizer interface and its backends.

``rasterizer(gaussians, viewmats [C, 4, 4], Ks [C, 3, 3], width, height) -> (rgb [C, H, W, 3],
depth [C, H, W], alpha [C, H, W])``: RGB and depth alpha-composited front to back as in Eq. 2
(Kerbl et al. 2023) over a black background, depth the *expected* z-depth (alpha-weighted camera z
divided by alpha; 0 where nothing was rendered, as gsplat's ``render_mode="RGB+ED"``), alpha the
accumulated opacity O^. Differentiable with respect to every Gaussian parameter. Cameras are OpenCV
world-to-camera viewmats (``geometry.invert_pose`` of a c2w pose).

Backends, chosen by :func:`default_rasterizer`:
- :class:`CPURasterizer`: EWA projection in torch, tile binning in torch, numba forward and
  hand-written backward (``_kernels``).
- :class:`CUDARasterizer`: ``gsplat.rasterization`` (``pip install splatsearch[cuda]``).
Both use gsplat's constants: alpha = min(0.999, o exp(-sigma)), skip alpha < 1/255, stop a pixel at
transmittance <= 1e-4, eps2d = 0.3 px^2, near plane 0.01 m.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from . import _kernels
from .params import Gaussians
from .projection import EPS2D, NEAR_PLANE, Projected, may_be_visible, opacity_extent, project
from .tiles import TILE, bin_gaussians

RenderOutput = tuple[Tensor, Tensor, Tensor]  # rgb [C, H, W, 3], depth [C, H, W], alpha [C, H, W]


class Rasterizer(Protocol):
    """Renders N Gaussians into C pinhole cameras: ``rasterizer(gaussians, viewmats, Ks, width, height)``.

    Args:
        gaussians: N Gaussians; the outputs are differentiable w.r.t. each of their tensors.
        viewmats: [C, 4, 4] float OpenCV world-to-camera matrices.
        Ks: [C, 3, 3] float pinhole intrinsics.
        width: image width W, pixels.
        height: image height H, pixels.

    Returns:
        rgb [C, H, W, 3] over a black background, expected z-depth [C, H, W] in metres (0 where
        nothing was rendered) and alpha [C, H, W], the accumulated opacity O^; float32 in both backends.
    """

    def __call__(self, gaussians: Gaussians, viewmats: Tensor, Ks: Tensor, width: int, height: int) -> RenderOutput: ...


def check_cameras(viewmats: Tensor, Ks: Tensor, width: int, height: int) -> None:
    """Raise ValueError for camera inputs of the wrong shape or size.

    Args:
        viewmats: [C, 4, 4] world-to-camera matrices, finite.
        Ks: [C, 3, 3] intrinsics, finite.
        width: image width, pixels (> 0).
        height: image height, pixels (> 0).
    """
    if viewmats.ndim != 3 or viewmats.shape[1:] != (4, 4):
        raise ValueError(f"viewmats must be [C, 4, 4] world-to-camera matrices, got {tuple(viewmats.shape)}")
    if Ks.shape != (viewmats.shape[0], 3, 3):
        raise ValueError(f"Ks must be [C, 3, 3] with C = {viewmats.shape[0]}, got {tuple(Ks.shape)}")
    if int(width) <= 0 or int(height) <= 0:
        raise ValueError(f"image size must be positive, got width={width}, height={height}")
    if not (torch.isfinite(viewmats).all() and torch.isfinite(Ks).all()):
        raise ValueError("viewmats and Ks must be finite")


def expected_depth(acc_depth: Tensor, alpha: Tensor) -> Tensor:
    """Alpha-weighted depth -> expected depth (0 where alpha is 0).

    Args:
        acc_depth: [...] alpha-weighted camera z, metres.
        alpha: [...] accumulated opacity, the shape of ``acc_depth``.

    Returns:
        [...] expected z-depth, metres.
    """
    return acc_depth / alpha.clamp_min(1e-10)


class _Composite(torch.autograd.Function):
    """Numba compositing of P binned screen-space (camera, Gaussian) pairs."""

    @staticmethod
    def forward(ctx, means2d, conics, colors, opacities, depths, radii, bins, n_cams, width, height):
        np_in = [t.detach().contiguous().numpy() for t in (means2d, conics, colors, opacities, depths, radii)]
        gids, offsets = bins.pair_ids.numpy(), bins.tile_offsets.numpy()
        rgb = np.empty((n_cams, height, width, 3), np.float32)
        acc_depth = np.empty((n_cams, height, width), np.float32)
        final_T = np.empty((n_cams, height, width), np.float32)
        last = np.empty((n_cams, height, width), np.int64)
        _kernels.rasterize_forward(*np_in, gids, offsets, n_cams, height, width, bins.tiles_x, bins.tiles_y, TILE,
                                   rgb, acc_depth, final_T, last)
        ctx.np_in, ctx.bins, ctx.dims = np_in, bins, (n_cams, width, height)
        ctx.final_T, ctx.last = final_T, last
        return torch.from_numpy(rgb), torch.from_numpy(acc_depth), torch.from_numpy(1.0 - final_T)

    @staticmethod
    def backward(ctx, v_rgb, v_depth, v_alpha):
        n_cams, width, height = ctx.dims
        bins = ctx.bins
        gids = bins.pair_ids.numpy()
        grads = np.zeros((gids.shape[0], _kernels.N_GRAD), np.float32)
        _kernels.rasterize_backward(*ctx.np_in, gids, bins.tile_offsets.numpy(), n_cams, height, width,
                                    bins.tiles_x, bins.tiles_y, TILE, ctx.final_T, ctx.last,
                                    v_rgb.contiguous().numpy(), v_depth.contiguous().numpy(),
                                    v_alpha.contiguous().numpy(), grads)
        n_pairs = ctx.np_in[0].shape[0]
        per_pair = torch.zeros(n_pairs, _kernels.N_GRAD).index_add_(0, bins.pair_ids.long(), torch.from_numpy(grads))
        return (per_pair[:, 0:2], per_pair[:, 2:5], per_pair[:, 6:9], per_pair[:, 5], per_pair[:, 9],
                None, None, None, None, None)


class CPURasterizer:
    """EWA projection + 16x16 tile binning in torch, numba compositing and hand-written backward.

    float32 only, on CPU tensors. See the module docstring for the constants.
    """

    def __call__(self, gaussians: Gaussians, viewmats: Tensor, Ks: Tensor, width: int, height: int) -> RenderOutput:
        """Render as :class:`Rasterizer` says (Args and Returns there); float32 CPU tensors."""
        check_cameras(viewmats, Ks, width, height)
        C, W, H = viewmats.shape[0], int(width), int(height)
        viewmats, Ks = viewmats.float(), Ks.float()
        opac = gaussians.opacities
        extent = opacity_extent(opac.detach())
        with torch.no_grad():  # cull first, so that autograd only sees the visible (camera, Gaussian) pairs
            cams, ids = torch.nonzero(may_be_visible(gaussians.means, gaussians.scales, viewmats, Ks, W, H, extent),
                                      as_tuple=True)  # a cheap superset, then the exact test of project()
            full = project(gaussians.means[ids], gaussians.quats[ids], gaussians.scales[ids], viewmats[cams],
                           Ks[cams], W, H, extent=extent[ids])  # [P', ...]
            keep = (full.radii > 0).all(-1)
            cams, ids = cams[keep], ids[keep]  # [P] each
        if torch.is_grad_enabled() and any(t.requires_grad for t in gaussians.tensors().values()):
            proj = project(gaussians.means[ids], gaussians.quats[ids], gaussians.scales[ids], viewmats[cams],
                           Ks[cams], W, H, extent=extent[ids])  # [P, ...]
        else:
            proj = Projected(*(t[keep] for t in full))
        radii = full.radii[keep]  # [P, 2]
        bins = bin_gaussians(proj.means2d, radii, proj.depths, cams, C, W, H)
        rgb, acc_depth, alpha = _Composite.apply(proj.means2d, proj.conics, gaussians.colors[ids], opac[ids],
                                                 proj.depths, radii, bins, C, W, H)
        return rgb, expected_depth(acc_depth, alpha), alpha


class CUDARasterizer:
    """``gsplat.rasterization`` ("classic" mode, RGB+ED) behind the same interface (CUDA tensors)."""

    def __init__(self) -> None:
        import gsplat  # lazy: only CUDA machines need it

        self._rasterization = gsplat.rasterization

    def __call__(self, gaussians: Gaussians, viewmats: Tensor, Ks: Tensor, width: int, height: int) -> RenderOutput:
        """Render as :class:`Rasterizer` says (Args and Returns there); CUDA tensors."""
        check_cameras(viewmats, Ks, width, height)
        colors, alphas, _ = self._rasterization(
            gaussians.means, gaussians.quats, gaussians.scales, gaussians.opacities, gaussians.colors,
            viewmats.float(), Ks.float(), int(width), int(height), near_plane=NEAR_PLANE, eps2d=EPS2D,
            render_mode="RGB+ED", rasterize_mode="classic", packed=False)
        return colors[..., :3], colors[..., 3], alphas[..., 0]


def default_rasterizer() -> Rasterizer:
    """:class:`CUDARasterizer` when ``torch.cuda.is_available()``, else :class:`CPURasterizer`."""
    return CUDARasterizer() if torch.cuda.is_available() else CPURasterizer()
