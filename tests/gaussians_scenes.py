"""Synthetic scenes and RGB-D frames shared by the tests of ``splatsearch.gaussians``."""

from __future__ import annotations

import numpy as np
import torch

from splatsearch import geometry
from splatsearch.gaussians import Gaussians


def random_gaussians(n: int, seed: int, dtype=torch.float32, centre=(0.0, 0.0, 3.0)) -> Gaussians:
    """``n`` random anisotropic Gaussians in a ~1 m cloud around ``centre`` (world)."""
    g = torch.Generator().manual_seed(seed)
    means = torch.randn(n, 3, generator=g) * 0.6 + torch.tensor(centre)
    quats = torch.randn(n, 4, generator=g)
    log_scales = torch.log(torch.rand(n, 3, generator=g) * 0.15 + 0.02)
    logits = torch.randn(n, generator=g) * 1.5
    colors = torch.rand(n, 3, generator=g)
    return Gaussians(*(t.to(dtype) for t in (means, quats, log_scales, logits, colors)))


def cameras(width: int, height: int, poses_c2w, hfov_deg: float = 70.0, dtype=torch.float32):
    """viewmats [C, 4, 4] and Ks [C, 3, 3] for OpenCV c2w poses."""
    K = geometry.intrinsics_from_hfov(width, height, hfov_deg)
    viewmats = torch.tensor(np.stack([geometry.invert_pose(p) for p in poses_c2w]), dtype=dtype)
    Ks = torch.tensor(np.stack([K] * len(poses_c2w)), dtype=dtype)
    return viewmats, Ks


def box_room_frame(pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int, hole=None):
    """Analytic RGB-D of a camera inside a textured box room [-2, 2] x [0, 2.5] x [-2, 2] (world, metres).

    Colour is a smooth function of the hit point; ``hole`` = (u0, v0, u1, v1) marks pixels whose depth is
    invalid (0). Returns rgb uint8 (H, W, 3) and depth float32 (H, W).
    """
    lo, hi = np.array([-2.0, 0.0, -2.0]), np.array([2.0, 2.5, 2.0])
    v, u = np.mgrid[0:height, 0:width]
    rays_c = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    rays_w = rays_c @ pose_c2w[:3, :3].T
    o = pose_c2w[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = np.where(rays_w > 0, (hi - o) / rays_w, np.inf)
        t_lo = np.where(rays_w < 0, (lo - o) / rays_w, np.inf)
    t = np.minimum(t_hi, t_lo).min(-1)  # distance along the ray (z-depth since rays_c.z = 1)
    p = o + t[..., None] * rays_w
    rgb = 0.5 + 0.35 * np.sin(np.stack([2.1 * p[..., 0] + p[..., 1], 1.7 * p[..., 2] - p[..., 1],
                                        1.3 * (p[..., 0] + p[..., 2])], -1))
    depth = t.astype(np.float32)
    if hole is not None:
        u0, v0, u1, v1 = hole
        depth[v0:v1, u0:u1] = 0.0
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8), depth
