"""EWA splatting: project 3D Gaussians to 2D screen-space Gaussians (Zwicker et al. 2002; Kerbl et al. 2023).

Pure PyTorch (differentiable by autograd), shared by every CPU rasterizer. It follows gsplat's
pinhole projection: Sigma' = J W Sigma W^T J^T with the Jacobian J evaluated at the mean clamped to
1.3x the field of view, then a low-pass ``eps2d`` = 0.3 px^2 added to the diagonal ("classic" mode,
no compensation). Gaussians at or in front of ``near_plane`` (z <= 0.01 m), or whose box falls outside
the image, get radius 0 (culled).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

EPS2D = 0.3  #: px^2 added to the diagonal of each 2D covariance (gsplat/Inria low-pass filter)
NEAR_PLANE = 0.01  #: metres; Gaussians with camera z at or below it are culled
EXTENT = 3.33  #: sigmas of the screen-space box (gsplat); see :func:`opacity_extent`
ALPHA_MIN = 1.0 / 255.0  #: contributions with alpha below this are skipped (gsplat/Inria)


class Projected(NamedTuple):
    means2d: Tensor  # [..., 2] pixels (pixel centres at +0.5)
    conics: Tensor  # [..., 3] (a, b, c) of the inverse 2D covariance [[a, b], [b, c]]
    depths: Tensor  # [...] camera z, metres
    radii: Tensor  # [..., 2] int32 half-widths of the screen box in pixels (x, y); 0 = culled


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """[..., 4] quaternions [w, x, y, z] (normalised here) -> [..., 3, 3] rotation matrices."""
    w, x, y, z = F.normalize(quats, dim=-1).unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )
    return torch.stack(rows, dim=-1).reshape(*quats.shape[:-1], 3, 3)


def covariances(quats: Tensor, scales: Tensor) -> Tensor:
    """Sigma = R S S^T R^T: [..., 4] quaternions and [..., 3] scales (metres) -> [..., 3, 3]."""
    M = quat_to_rotmat(quats) * scales[..., None, :]
    return M @ M.transpose(-1, -2)


def opacity_extent(opacities: Tensor) -> Tensor:
    """Sigmas beyond which alpha = o exp(-d^2/2) < 1/255: min(3.33, sqrt(2 ln(255 o))); 0 if o < 1/255.

    A box of this half-width (in each axis' standard deviation) holds every pixel that can contribute,
    so tile binning with it is exact (gsplat's opacity-aware radius).

    Args:
        opacities: [...] float opacities o in [0, 1].

    Returns:
        [...] extent in standard deviations, the dtype of ``opacities``.
    """
    o = opacities.clamp_min(ALPHA_MIN)
    return torch.where(opacities < ALPHA_MIN, torch.zeros_like(o),
                       torch.sqrt(2.0 * torch.log(o / ALPHA_MIN)).clamp_max(EXTENT))


def may_be_visible(means: Tensor, scales: Tensor, viewmats: Tensor, Ks: Tensor, width: int, height: int,
                   extent: Tensor | float = EXTENT, eps2d: float = EPS2D, near_plane: float = NEAR_PLANE) -> Tensor:
    """bool [C, N]: a superset of the (camera, Gaussian) pairs :func:`project` keeps, from the means
    and the largest scale only (means [N, 3], scales [N, 3], viewmats [C, 4, 4], Ks [C, 3, 3]).

    Cheap culling before the full projection: row i of Sigma' = A A^T with A = J R R_q S has norm at
    most |J_i| max(S), and rotations keep norms, so sqrt(Sigma'_ii) <= sqrt(|J_i|^2 max(S)^2 + eps2d)
    bounds the screen box of :func:`project` from above (J clamped the same way, 1% slack for rounding).

    Args:
        means: [N, 3] float means, world metres.
        scales: [N, 3] float scales, metres (only the largest per Gaussian is used).
        viewmats: [C, 4, 4] float OpenCV world-to-camera matrices.
        Ks: [C, 3, 3] float pinhole intrinsics.
        width: image width, pixels.
        height: image height, pixels.
        extent: screen-box half-width in standard deviations, a scalar or [N] (:func:`opacity_extent`).
        eps2d: low-pass filter added to the 2D covariance, px^2.
        near_plane: metres; pairs with camera z at or below it are not visible.

    Returns:
        [C, N] bool, True where the Gaussian may be visible in the camera.
    """
    means_c = torch.einsum("cij,nj->cni", viewmats[:, :3, :3], means) + viewmats[:, None, :3, 3]
    x, y, z = means_c.unbind(-1)  # [C, N]
    fx, fy, cx, cy = (Ks[:, None, 0, 0], Ks[:, None, 1, 1], Ks[:, None, 0, 2], Ks[:, None, 1, 2])
    zs = z.clamp_min(near_plane)
    tx = torch.clamp(x / zs, min=-(cx / fx + 0.15 * width / fx), max=(width - cx) / fx + 0.15 * width / fx)
    ty = torch.clamp(y / zs, min=-(cy / fy + 0.15 * height / fy), max=(height - cy) / fy + 0.15 * height / fy)
    s2 = scales.max(-1).values.square()[None]  # [1, N]
    ext = torch.as_tensor(extent)
    rx = torch.sqrt((fx / zs).square() * (1 + tx.square()) * s2 + eps2d) * ext * 1.01 + 1
    ry = torch.sqrt((fy / zs).square() * (1 + ty.square()) * s2 + eps2d) * ext * 1.01 + 1
    u, v = fx * x / zs + cx, fy * y / zs + cy
    return (z > near_plane) & (u + rx > 0) & (u - rx < width) & (v + ry > 0) & (v - ry < height)


def project(means: Tensor, quats: Tensor, scales: Tensor, viewmats: Tensor, Ks: Tensor,
            width: int, height: int, extent: Tensor | float = EXTENT,
            eps2d: float = EPS2D, near_plane: float = NEAR_PLANE) -> Projected:
    """Project Gaussians into pinhole cameras; all inputs broadcast over leading dimensions [...].

    means [..., 3] world metres, quats [..., 4] (wxyz), scales [..., 3] metres, viewmats [..., 4, 4]
    world-to-camera (OpenCV), Ks [..., 3, 3]; ``extent`` (sigmas of the screen box) a scalar or [...].
    For N Gaussians in C cameras pass ``means[None]`` and ``viewmats[:, None]`` to get [C, N] outputs;
    for (camera, Gaussian) pairs gather both per pair.

    Args:
        means: [..., 3] float means, world metres.
        quats: [..., 4] float quaternions [w, x, y, z] (normalised here).
        scales: [..., 3] float scales, metres.
        viewmats: [..., 4, 4] float OpenCV world-to-camera matrices.
        Ks: [..., 3, 3] float pinhole intrinsics.
        width: image width, pixels.
        height: image height, pixels.
        extent: screen-box half-width in standard deviations, a scalar or [...] (:func:`opacity_extent`).
        eps2d: low-pass filter added to the diagonal of each 2D covariance, px^2.
        near_plane: metres; Gaussians with camera z at or below it are culled.

    Returns:
        :class:`Projected`: means2d [..., 2] pixels (pixel centres at +0.5), conics [..., 3] (a, b, c) of
        the inverse 2D covariance, depths [...] camera z in metres, radii [..., 2] int32 screen-box
        half-widths in pixels (0 = culled). Differentiable except ``radii``.
    """
    R, t = viewmats[..., :3, :3], viewmats[..., :3, 3]  # [..., 3, 3], [..., 3]
    means_c = (R @ means[..., None])[..., 0] + t  # [..., 3]

    x, y, z = means_c.unbind(-1)  # [...]
    fx, fy, cx, cy = Ks[..., 0, 0], Ks[..., 1, 1], Ks[..., 0, 2], Ks[..., 1, 2]
    # Evaluate J at the mean clamped to 1.3x the field of view (keeps off-screen Gaussians sane).
    margin_x, margin_y = 0.3 * 0.5 * width / fx, 0.3 * 0.5 * height / fy
    xc = z * torch.clamp(x / z, min=-(cx / fx + margin_x), max=(width - cx) / fx + margin_x)
    yc = z * torch.clamp(y / z, min=-(cy / fy + margin_y), max=(height - cy) / fy + margin_y)
    zero = torch.zeros_like(z)
    J = torch.stack([fx / z, zero, -fx * xc / (z * z), zero, fy / z, -fy * yc / (z * z)], -1).reshape(*z.shape, 2, 3)
    # Sigma' = J R Sigma R^T J^T with Sigma = (R_q S)(R_q S)^T, i.e. A A^T for A = J R R_q S: three small
    # products instead of five (batched 3x3 matmuls dominate this function on a CPU).
    A = (J @ R) @ quat_to_rotmat(quats) * scales[..., None, :]  # [..., 2, 3]
    cov2d = A @ A.transpose(-1, -2)  # [..., 2, 2]
    cov2d = cov2d + eps2d * torch.eye(2, dtype=cov2d.dtype, device=cov2d.device)

    means2d = torch.stack([fx * x / z + cx, fy * y / z + cy], -1)  # [..., 2]
    a, b, c = cov2d[..., 0, 0], 0.5 * (cov2d[..., 0, 1] + cov2d[..., 1, 0]), cov2d[..., 1, 1]
    det = (a * c - cov2d[..., 0, 1] * cov2d[..., 1, 0]).clamp_min(1e-10)
    conics = torch.stack([c / det, -b / det, a / det], -1)  # [..., 3]

    with torch.no_grad():
        radii = torch.ceil(torch.stack([torch.sqrt(a), torch.sqrt(c)], -1) * torch.as_tensor(extent)[..., None])
        valid = (det > 0) & (z > near_plane)
        inside = ((means2d[..., 0] + radii[..., 0] > 0) & (means2d[..., 0] - radii[..., 0] < width)
                  & (means2d[..., 1] + radii[..., 1] > 0) & (means2d[..., 1] - radii[..., 1] < height))
        radii = torch.where((valid & inside)[..., None], radii, torch.zeros_like(radii)).to(torch.int32)
    return Projected(means2d, conics, z, radii)
