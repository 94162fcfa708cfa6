"""SSIM (Wang et al. 2004) with an 11-tap Gaussian window (sigma 1.5), for the photometric loss of Eq. 3.

Matches ``skimage.metrics.structural_similarity(..., gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=1)``: the mean over pixels whose window lies inside the image.
"""

from __future__ import annotations

import torch
from torch import Tensor

C1, C2 = 0.01 ** 2, 0.03 ** 2  #: stabilisers for data range 1


def gaussian_window(size: int = 11, sigma: float = 1.5) -> Tensor:
    """Normalised 1D Gaussian taps [size].

    Args:
        size: number of taps.
        sigma: standard deviation, in taps.

    Returns:
        [size] float64 taps summing to 1.
    """
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    w = torch.exp(-0.5 * (x / sigma) ** 2)
    return w / w.sum()


def _band(n: int, taps: Tensor) -> Tensor:
    """[n - k + 1, n] matrix applying ``taps`` (k of them) in 'valid' mode along one axis."""
    k = taps.numel()
    rows = torch.arange(n - k + 1)[:, None] + torch.arange(k)[None]  # [n - k + 1, k] source index per tap
    band = torch.zeros(n - k + 1, n, dtype=taps.dtype)
    return band.scatter_(1, rows, taps.expand(n - k + 1, k).contiguous())


def _blur(x: Tensor, taps: Tensor) -> Tensor:
    """Separable 'valid' filtering of [B, H, W] as two banded matrix products (much faster on a CPU, and
    in backward, than a one-channel convolution)."""
    return _band(x.shape[-2], taps) @ x @ _band(x.shape[-1], taps).T


def ssim_map(img1: Tensor, img2: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """Per-pixel SSIM of images [..., H, W, C] in [0, 1], averaged over channels:
    [..., H - size + 1, W - size + 1] (the pixels whose window lies inside the image). Differentiable.

    Args:
        img1: [..., H, W, C] float image in [0, 1], H and W at least ``size``.
        img2: [..., H, W, C] float image in [0, 1], the shape of ``img1``.
        size: window side, pixels.
        sigma: standard deviation of the Gaussian window, pixels.

    Returns:
        [..., H - size + 1, W - size + 1] SSIM, the dtype of ``img1``.
    """
    if img1.shape != img2.shape or img1.ndim < 3:
        raise ValueError(f"ssim needs two images [..., H, W, C] of equal shape, got {tuple(img1.shape)} and "
                         f"{tuple(img2.shape)}")
    H, W, C = img1.shape[-3:]
    if H < size or W < size:
        raise ValueError(f"ssim needs images of at least {size}x{size} pixels, got {W}x{H}")
    to_planes = lambda x: x.movedim(-1, -3).reshape(-1, H, W)  # noqa: E731  [..., H, W, C] -> [B*C, H, W]
    x, y = to_planes(img1), to_planes(img2)
    stats = _blur(torch.cat([x, y, x * x, y * y, x * y]), gaussian_window(size, sigma).to(x))  # one pass for all five
    s = _ssim_of_moments(*stats.chunk(5))
    return s.reshape(*img1.shape[:-3], C, H - size + 1, W - size + 1).mean(-3)


def weighted_ssim_map(img1: Tensor, img2: Tensor, weight: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """Per-pixel SSIM of images [H, W, C] in [0, 1] whose window statistics come from the pixels of
    ``weight`` [H, W] only: each Gaussian window is multiplied by ``weight`` and renormalised
    (normalised convolution, Knutsson & Westin 1993), mu_x = G*(w x) / G*w and so on for the second
    moments. [H, W], channel mean; nan where the window holds no weight. Outside the image w = 0.

    Args:
        img1: [H, W, C] float image in [0, 1].
        img2: [H, W, C] float image in [0, 1].
        weight: [H, W] weight of each pixel (bool or float, >= 0).
        size: window side, pixels.
        sigma: standard deviation of the Gaussian window, pixels.

    Returns:
        [H, W] SSIM, the dtype of ``img1``; nan where the window holds no weight.
    """
    if img1.shape != img2.shape or img1.ndim != 3 or weight.shape != img1.shape[:2]:
        raise ValueError(f"weighted ssim needs two images [H, W, C] and a weight [H, W], got {tuple(img1.shape)}, "
                         f"{tuple(img2.shape)} and {tuple(weight.shape)}")
    H, W, C = img1.shape
    pad = lambda t: torch.nn.functional.pad(t, (size // 2,) * 4)  # noqa: E731  zeros: no weight outside
    x, y = img1.movedim(-1, 0), img2.movedim(-1, 0)  # [C, H, W]
    w = weight.to(x).expand(C, H, W)
    taps = gaussian_window(size, sigma).to(x)
    stats = _blur(pad(torch.cat([w, w * x, w * y, w * x * x, w * y * y, w * x * y])), taps)  # [6C, H, W]
    norm, moments = stats[:C], stats[C:]
    s = _ssim_of_moments(*(moments / norm.clamp_min(1e-12).repeat(5, 1, 1)).chunk(5))
    return s.masked_fill(norm <= 1e-12, float("nan")).mean(0)


def _ssim_of_moments(mu_x: Tensor, mu_y: Tensor, xx: Tensor, yy: Tensor, xy: Tensor) -> Tensor:
    """Wang et al. 2004, Eq. 13, from the window means of x, y, x^2, y^2 and xy."""
    var_x, var_y, cov = xx - mu_x ** 2, yy - mu_y ** 2, xy - mu_x * mu_y
    return ((2 * mu_x * mu_y + C1) * (2 * cov + C2)) / ((mu_x ** 2 + mu_y ** 2 + C1) * (var_x + var_y + C2))


def ssim(img1: Tensor, img2: Tensor, size: int = 11, sigma: float = 1.5) -> Tensor:
    """Mean SSIM of images [..., H, W, C] with values in [0, 1] (a differentiable scalar).

    Args: as :func:`ssim_map`.

    Returns:
        [] scalar: the mean of :func:`ssim_map`.
    """
    return ssim_map(img1, img2, size, sigma).mean()
