"""Image metrics of the offline inpainting evaluation: PSNR and SSIM, on the whole image or only on
the masked (inpainted) pixels, against the simulator's complete target."""

from __future__ import annotations

import math

import numpy as np
import torch

from splatsearch.gaussians.ssim import ssim_map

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
    """SSIM of uint8 images (H, W, 3): the mean of the SSIM map over pixels whose window lies inside
    the image, or over those of them inside ``mask``; nan if no such pixel."""
    t = lambda x: torch.from_numpy(x.astype(np.float64) / 255.0)  # noqa: E731
    smap = ssim_map(t(a), t(b), WINDOW).numpy()  # (H - 10, W - 10), channel mean
    if mask is None:
        return float(smap.mean())
    h = WINDOW // 2
    m = mask.astype(bool)[h:h + smap.shape[0], h:h + smap.shape[1]]
    return float(smap[m].mean()) if m.any() else math.nan
