"""Image metrics of the offline inpainting evaluation: PSNR and SSIM, on the whole image or only on
the masked (inpainted) pixels, against the simulator's complete target."""

from __future__ import annotations

import math

import numpy as np
import torch

from splatsearch.gaussians.ssim import ssim_map, weighted_ssim_map

WINDOW = 11  # SSIM's Gaussian window (sigma 1.5), as skimage with gaussian_weights=True


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, data_range: float = 255.0) -> float:
    """PSNR (dB) of uint8 images (H, W, 3) over all pixels, or over ``mask`` (H, W) only; inf if equal,
    nan if the mask is empty."""
    if a.shape != b.shape:
        raise ValueError(f"psnr: shapes differ {a.shape} vs {b.shape}")
    d = (a.astype(np.float64) - b.astype(np.float64)) ** 2
    if mask is not None:
        if not mask.any():
            return math.nan
        d = d[mask.astype(bool)]
    mse = float(d.mean())
    return math.inf if mse == 0 else 10.0 * math.log10(data_range ** 2 / mse)


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """SSIM of uint8 images (H, W, 3). Without ``mask``: the mean of the SSIM map over pixels whose
    window lies inside the image (skimage's). With ``mask`` (H, W): the mean over the masked pixels of an
    SSIM map whose window statistics use masked pixels only (:func:`weighted_ssim_map`), so the known
    pixels around a hole cannot move it; nan if the mask is empty."""
    t = lambda x: torch.from_numpy(x.astype(np.float64) / 255.0)  # noqa: E731
    if mask is None:
        return float(ssim_map(t(a), t(b), WINDOW).mean())
    m = mask.astype(bool)
    if not m.any():
        return math.nan
    smap = weighted_ssim_map(t(a), t(b), torch.from_numpy(m.astype(np.float64)), WINDOW)  # (H, W)
    return float(smap[torch.from_numpy(m)].mean())


def mean_psnr_ssim(pairs) -> tuple[float, float]:
    """Mean PSNR (dB) and SSIM over (image, reference) pairs of uint8 (H, W, 3) images, whole images."""
    pairs = list(pairs)
    return float(np.mean([psnr(a, b) for a, b in pairs])), float(np.mean([ssim(a, b) for a, b in pairs]))


def correspondences(pixels: np.ndarray, depth_i: np.ndarray, pose_i: np.ndarray, depth_j: np.ndarray,
                    pose_j: np.ndarray, K: np.ndarray, depth_tolerance: float = 0.03):
    """The pixels q of view j that see the surface points of ``pixels`` (H, W) bool of view i:
    q = pi(K, T_j^-1 T_i P(p, z_i(p))) with poses T (4, 4, c2w) and true z-depths (H, W) (0 = none), kept
    where z_j(q) is within ``depth_tolerance`` of the projected depth (visible). Returns (v, u, qv, qu)."""
    from splatsearch.geometry import backproject, project

    h, w = depth_i.shape
    v, u = np.nonzero(pixels & (depth_i > 0))
    uv, z = project(backproject(depth_i, K, pose_i, np.stack([u, v], 1)), pose_j, K)
    with np.errstate(invalid="ignore"):
        qu, qv = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
    ok = (z > 0) & (qu >= 0) & (qu < w) & (qv >= 0) & (qv < h)
    qu, qv, z, u, v = qu[ok], qv[ok], z[ok], u[ok], v[ok]
    seen = np.abs(depth_j[qv, qu] - z) <= depth_tolerance * z
    return v[seen], u[seen], qv[seen], qu[seen]


def view_consistency(views: np.ndarray, masks: np.ndarray, depths: np.ndarray, poses: np.ndarray, K: np.ndarray,
                     depth_tolerance: float = 0.03, data_range: float = 255.0) -> float:
    """Multi-view consistency (dB) of completed views (N, H, W, 3) uint8: PSNR between every completed
    pixel p of view i (``masks`` (N, H, W), True = completed) and the pixel q of view i +- 1 that sees the
    same surface point (:func:`correspondences`, known poses (N, 4, 4) and true z-depths (N, H, W)). A
    warping error (Lai et al. 2018) over completed pixels only: a hole left empty disagrees with whatever
    the neighbour shows there; inf if they agree exactly, nan if no pair."""
    sq_err, count = 0.0, 0
    for i in range(len(views)):
        for j in (i - 1, i + 1):
            if not 0 <= j < len(views):
                continue
            v, u, qv, qu = correspondences(masks[i], depths[i], poses[i], depths[j], poses[j], K, depth_tolerance)
            d = views[i][v, u].astype(np.float64) - views[j][qv, qu].astype(np.float64)
            sq_err, count = sq_err + float((d ** 2).sum()), count + d.size
    if count == 0:
        return math.nan
    return math.inf if sq_err == 0 else 10.0 * math.log10(data_range ** 2 / (sq_err / count))


def iou_per_class(cm: np.ndarray) -> np.ndarray:
    """IoU of each class from a confusion matrix; NaN for a class neither present nor predicted."""
    tp = np.diag(cm).astype(np.float64)
    union = cm.sum(0) + cm.sum(1) - tp
    return np.where(union > 0, tp / np.maximum(union, 1), np.nan)
