"""The online sparse 3DGS map of the MGM (paper section IV.A.1, following ActiveSplat [35]).

Per RGB-D frame with its pose (:meth:`OnlineGaussianMap.update`):
1. render the map at the pose: I^, D^, O^ (Eq. 2, alpha compositing);
2. densify where Eq. 5 holds, M = (O^ < tau_o) | ((D < D^) & (|D - D^| > tau_M)), tau_M the median
   depth error: Gaussians are back-projected (``geometry.backproject``, the paper's P) from a
   subsampled grid of those pixels, with scale = depth / focal x stride and the pixel's colour;
3. optimise a few Adam iterations on the current frame and a window of keyframes with
   L = L_p + L_g, L_p = |I - I^| + (1 - SSIM(I, I^)) (Eq. 3), L_g = |D - D^| on valid depth (Eq. 4);
4. prune transparent Gaussians.
The map renders any camera (:meth:`render`, :meth:`render_views`) with its opacity; NVSM calls the
pixels under ``nvsm.opacity_threshold`` unobserved, the ones VCICN completes.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .. import geometry
from ..config import from_dict, to_dict
from .io import load_safetensors, save_safetensors
from .params import Gaussians
from .projection import may_be_visible, opacity_extent
from .rasterizer import Rasterizer, default_rasterizer
from .ssim import ssim


@dataclass
class MapConfig:
    """Hyperparameters of the online map (``configs/gaussians/default.yaml`` says which are whose)."""

    tau_o: float = 0.5  # Eq. 5 opacity threshold O^ < tau_o
    depth_error_factor: float = 10.0  # tau_M = factor x median |D - D^| over mapped pixels
    downsample: int = 2  # the map renders (Eq. 5), densifies and optimises on frames downsampled by this
    # a downsampled depth block straddling an edge (spread > this x depth) is invalid
    depth_edge_tolerance: float = 0.05
    densify_stride: int = 4  # full-resolution pixels: densify on a stride x stride grid of the Eq. 5 mask
    init_scale_factor: float = 0.5  # initial scale = factor x stride x depth / focal (metres)
    init_opacity: float = 0.95  # a new Gaussian's opacity
    min_depth: float = 0.1  # metres; observed depth outside [min, max] is invalid
    max_depth: float = 10.0  # metres
    iterations: int = 1  # Adam iterations per frame
    keyframe_every: int = 4  # frames between keyframes
    keyframe_window: int = 1  # keyframes optimised with the current frame each iteration
    keyframes_kept: int = 8  # most recent keyframes the window is drawn from
    depth_weight: float = 1.0  # weight of L_g against L_p
    lr_means: float = 2.0e-4  # Adam learning rate of the means (SplaTAM's)
    lr_quats: float = 1.0e-3  # ... of the rotations
    lr_log_scales: float = 1.0e-3  # ... of the log scales
    lr_logit_opacities: float = 5.0e-2  # ... of the opacity logits
    lr_colors: float = 2.5e-3  # ... of the colours
    prune_opacity: float = 0.005  # Gaussians below this opacity are removed
    seed: int = 0  # the seed of the map's random choices


class MapRender(NamedTuple):
    """A render of the map: rgb uint8 [..., H, W, 3], depth float32 metres [..., H, W] (0 = nothing),
    opacity float32 [..., H, W] (the accumulated alpha O^)."""

    rgb: np.ndarray
    depth: np.ndarray
    opacity: np.ndarray


@dataclass
class UpdateStats:
    """What one :meth:`OnlineGaussianMap.update` did."""

    added: int
    pruned: int
    gaussians: int
    depth_error_threshold: float  # tau_M of Eq. 5, metres (not FEM's tau_m); inf when no pixel was mapped yet
    loss: float
    seconds: float


@dataclass
class _Frame:
    """A frame prepared for optimisation (downsampled): rgb [h, w, 3] in [0, 1], depth [h, w] (0 = invalid)."""

    rgb: Tensor
    depth: Tensor
    viewmat: Tensor  # [4, 4] world-to-camera
    K: Tensor  # [3, 3]


def densify_mask(opacity: Tensor, rendered_depth: Tensor, depth: Tensor, valid: Tensor,
                 tau_o: float, depth_error_factor: float) -> tuple[Tensor, float]:
    """Eq. 5: pixels [H, W] to densify, and tau_M (metres).

    M = (O^ < tau_o) | ((D < D^) & (|D - D^| > tau_M)), restricted to ``valid`` observed depth; tau_M is
    ``depth_error_factor`` x the median |D - D^| over valid pixels with O^ >= tau_o (inf if none).

    Args:
        opacity: [H, W] float rendered opacity O^.
        rendered_depth: [H, W] float rendered expected depth D^, metres.
        depth: [H, W] float observed depth D, metres.
        valid: [H, W] bool, where ``depth`` is valid.
        tau_o: opacity threshold of Eq. 5.
        depth_error_factor: tau_M / median depth error.

    Returns:
        The mask M [H, W] bool and tau_M (float, metres).
    """
    error = (depth - rendered_depth).abs()
    mapped = valid & (opacity >= tau_o)
    tau_M = depth_error_factor * float(error[mapped].median()) if bool(mapped.any()) else math.inf
    mask = (opacity < tau_o) | ((depth < rendered_depth) & (error > tau_M))
    return mask & valid, tau_M


def map_loss(rgb: Tensor, depth: Tensor, rgb_hat: Tensor, depth_hat: Tensor, depth_weight: float) -> Tensor:
    """L_p + w L_g (Eq. 3-4) for images [C, H, W, 3] / [C, H, W]; depth 0 = invalid (masked out of L_g).

    Args:
        rgb: [C, H, W, 3] float observed colour in [0, 1] (H, W >= 11 for SSIM).
        depth: [C, H, W] float observed depth, metres; 0 = invalid.
        rgb_hat: [C, H, W, 3] float rendered colour.
        depth_hat: [C, H, W] float rendered expected depth, metres.
        depth_weight: the weight w of L_g.

    Returns:
        [] differentiable scalar loss.
    """
    valid = depth > 0
    l_p = (rgb - rgb_hat).abs().mean() + (1.0 - ssim(rgb, rgb_hat))
    l_g = (depth - depth_hat).abs()[valid].mean() if bool(valid.any()) else depth_hat.sum() * 0.0
    return l_p + depth_weight * l_g


class OnlineGaussianMap:
    """M_t^GS: the online sparse 3DGS map. Explicit state: :attr:`gaussians`, keyframes, frame count."""

    def __init__(self, config: MapConfig | None = None, rasterizer: Rasterizer | None = None,
                 gaussians: Gaussians | None = None, device: torch.device | str | None = None) -> None:
        """``rasterizer`` defaults to :func:`default_rasterizer` and ``device`` to CUDA when available.

        Args:
            config: map hyperparameters (default :class:`MapConfig`).
            rasterizer: the :class:`~splatsearch.gaussians.rasterizer.Rasterizer` backend.
            gaussians: initial Gaussians, moved to ``device`` (default: none).
            device: where the Gaussians live and the map is optimised.
        """
        self.config = config or MapConfig()
        self.rasterizer = rasterizer or default_rasterizer()
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.gaussians = (gaussians if gaussians is not None else Gaussians.empty()).to(self.device)
        self.keyframes: list[_Frame] = []
        self.frames_seen = 0
        self._rng = np.random.default_rng(self.config.seed)

    def __len__(self) -> int:
        return len(self.gaussians)

    # ---- queries used by SOIM and NVSM -------------------------------------------------------
    @property
    def means(self) -> Tensor:
        """[N, 3] Gaussian means, world metres (detached)."""
        return self.gaussians.means.detach()

    @torch.no_grad()
    def render_views(self, poses_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        """Render C cameras (poses [C, 4, 4] OpenCV c2w, one K [3, 3]) in one rasterizer call: [C, ...].

        Args:
            poses_c2w: [C, 4, 4] (or [4, 4] for C = 1) float OpenCV camera-to-world poses, metres.
            K: [3, 3] float pinhole intrinsics shared by the cameras.
            width: image width W, pixels.
            height: image height H, pixels.

        Returns:
            :class:`MapRender`: rgb [C, H, W, 3] uint8, depth [C, H, W] float32 metres (0 = nothing),
            opacity [C, H, W] float32.
        """
        poses_c2w = np.asarray(poses_c2w, dtype=np.float64).reshape(-1, 4, 4)
        viewmats = self._tensor(np.stack([geometry.invert_pose(p) for p in poses_c2w]))
        Ks = self._tensor(K).expand(len(poses_c2w), 3, 3)
        rgb, depth, alpha = self.rasterizer(self.gaussians, viewmats, Ks, width, height)
        rgb_u8 = (rgb.clamp(0, 1) * 255 + 0.5).to(torch.uint8)
        return MapRender(rgb_u8.cpu().numpy(), depth.cpu().numpy(), alpha.cpu().numpy())

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        """Render one camera: rgb [H, W, 3] uint8, depth [H, W] metres, opacity [H, W].

        Args:
            pose_c2w: [4, 4] float OpenCV camera-to-world pose, metres.
            K: [3, 3] float pinhole intrinsics.
            width: image width W, pixels.
            height: image height H, pixels.

        Returns:
            :class:`MapRender` of one view: rgb [H, W, 3] uint8, depth [H, W] float32 metres (0 = nothing),
            opacity [H, W] float32.
        """
        r = self.render_views(np.asarray(pose_c2w)[None], K, width, height)
        return MapRender(r.rgb[0], r.depth[0], r.opacity[0])

    # ---- the update of Eq. 3-5 -----------------------------------------------------------------
    def update(self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, pose_c2w: np.ndarray) -> UpdateStats:
        """Integrate one RGB-D frame: rgb uint8 [H, W, 3], depth float32 metres [H, W] (0, NaN, inf
        and values outside [min_depth, max_depth] are invalid and masked out), K [3, 3], pose [4, 4].

        Args:
            rgb: [H, W, 3] uint8 colour; H and W at least 16 x ``config.downsample``.
            depth: [H, W] float z-depth, metres.
            K: [3, 3] float pinhole intrinsics of the full-resolution frame.
            pose_c2w: [4, 4] float OpenCV camera-to-world pose, metres.

        Returns:
            :class:`UpdateStats` of this update.

        Raises:
            ValueError: inputs of the wrong shape or dtype, or a non-finite K or pose.
        """
        t0 = time.perf_counter()
        cfg = self.config
        rgb_t, depth_t = self._check_frame(rgb, depth, K, pose_c2w)
        pose_c2w = np.asarray(pose_c2w, dtype=np.float64)
        frame = self._prepare(rgb_t, depth_t, self._tensor(geometry.invert_pose(pose_c2w)), self._tensor(K))
        h, w = frame.depth.shape

        # 1. render the map at this pose
        with torch.no_grad():
            _, depth_hat, opacity = self.rasterizer(self.gaussians, frame.viewmat[None], frame.K[None], w, h)
        # 2. densify where Eq. 5 holds
        mask, depth_error_threshold = densify_mask(opacity[0], depth_hat[0], frame.depth, frame.depth > 0, cfg.tau_o,
                                   cfg.depth_error_factor)
        added = self._densify(mask, frame, pose_c2w)
        # 3. optimise on the current frame and a window of earlier keyframes
        loss = self._optimise(frame) if len(self) else 0.0
        if self.frames_seen % cfg.keyframe_every == 0:
            self.keyframes = (self.keyframes + [frame])[-cfg.keyframes_kept:]
        # 4. prune transparent Gaussians
        keep = self.gaussians.opacities.detach() >= cfg.prune_opacity
        pruned = int((~keep).sum())
        if pruned:
            self.gaussians.prune(keep)
        self.frames_seen += 1
        return UpdateStats(added, pruned, len(self), depth_error_threshold, loss, time.perf_counter() - t0)

    def _check_frame(self, rgb, depth, K, pose_c2w) -> tuple[Tensor, Tensor]:
        """Validate one frame; returns rgb [H, W, 3] float in [0, 1] and depth [H, W] (0 = invalid)."""
        rgb, depth = np.asarray(rgb), np.asarray(depth)
        f = self.config.downsample
        if depth.ndim != 2 or min(depth.shape) < 16 * f:
            raise ValueError(f"depth must be an [H, W] array of at least {16 * f}x{16 * f} pixels "
                             f"(config.downsample={f}), got shape {depth.shape}")
        if rgb.shape != depth.shape + (3,):
            raise ValueError(f"rgb shape {rgb.shape} does not match depth shape {depth.shape}: "
                             f"expected {depth.shape + (3,)}")
        if rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 (H, W, 3), got {rgb.dtype}")
        if np.shape(K) != (3, 3) or np.shape(pose_c2w) != (4, 4):
            raise ValueError(f"K must be 3x3 and pose_c2w 4x4, got {np.shape(K)} and {np.shape(pose_c2w)}")
        if not (np.isfinite(K).all() and np.isfinite(pose_c2w).all()):
            raise ValueError("K and pose_c2w must be finite")
        d = self._tensor(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0))
        valid = (d >= self.config.min_depth) & (d <= self.config.max_depth)
        return self._tensor(rgb) / 255.0, torch.where(valid, d, torch.zeros_like(d))

    def _tensor(self, array) -> Tensor:
        """float32 tensor on the map's device."""
        return torch.as_tensor(np.asarray(array, dtype=np.float32), device=self.device)

    def _densify(self, mask: Tensor, frame: _Frame, pose_c2w: np.ndarray) -> int:
        """Add Gaussians on a grid of the Eq. 5 ``mask`` [h, w] (the grid's offset rotates per frame)."""
        s = max(1, self.config.densify_stride // self.config.downsample)  # stride in downsampled pixels
        off = self.frames_seen % (s * s)
        grid = torch.zeros_like(mask)
        grid[off // s::s, off % s::s] = True
        v, u = torch.nonzero(mask & grid, as_tuple=True)
        if len(u) == 0:
            return 0
        K = frame.K.double().cpu().numpy()
        points = geometry.backproject(frame.depth.cpu().numpy(), K, pose_c2w, torch.stack([u, v], 1).cpu().numpy())
        scales = self.config.init_scale_factor * s * frame.depth[v, u] / (0.5 * (K[0, 0] + K[1, 1]))
        new = Gaussians.from_points(self._tensor(points), frame.rgb[v, u], scales, self.config.init_opacity)
        self.gaussians.grow(new)
        return len(u)

    def _prepare(self, rgb: Tensor, depth: Tensor, viewmat: Tensor, K: Tensor) -> _Frame:
        """Downsample a frame by ``config.downsample`` (K scaled to match). A depth block is valid only if
        all its pixels are and it does not straddle a depth edge (no flying points between surfaces)."""
        f = self.config.downsample
        if f == 1:
            return _Frame(rgb, depth, viewmat, K)
        h, w = (depth.shape[0] // f) * f, (depth.shape[1] // f) * f
        blocks = depth[:h, :w].reshape(h // f, f, w // f, f).permute(0, 2, 1, 3).reshape(h // f, w // f, f * f)
        lo, hi, mean = blocks.amin(-1), blocks.amax(-1), blocks.mean(-1)
        valid = (lo > 0) & (hi - lo <= self.config.depth_edge_tolerance * mean)
        rgb_s = F.avg_pool2d(rgb[:h, :w].permute(2, 0, 1)[None], f)[0].permute(1, 2, 0)
        K_s = torch.diag(self._tensor([1.0 / f, 1.0 / f, 1.0])) @ K
        return _Frame(rgb_s.contiguous(), torch.where(valid, mean, torch.zeros_like(mean)), viewmat, K_s)

    def _optimise(self, frame: _Frame) -> float:
        """Adam on L_p + L_g over the current frame and a random window of keyframes; a fresh optimiser
        per frame (as SplaTAM's mapping). Returns the last loss.

        Only the Gaussians that may be visible in these cameras are optimised: the others get zero
        gradients, and a fresh Adam moves a parameter with zero gradients by exactly zero."""
        cfg = self.config
        n_kf = min(cfg.keyframe_window, len(self.keyframes))
        windows = [[frame] + [self.keyframes[i] for i in
                              (self._rng.choice(len(self.keyframes), size=n_kf, replace=False) if n_kf else [])]
                   for _ in range(cfg.iterations)]
        cams = {id(f): f for fs in windows for f in fs}.values()
        h, w = frame.depth.shape
        with torch.no_grad():
            g_all = self.gaussians
            seen = may_be_visible(g_all.means, g_all.scales, torch.stack([f.viewmat for f in cams]),
                                  torch.stack([f.K for f in cams]), w, h, opacity_extent(g_all.opacities)).any(0)
        index = torch.nonzero(seen, as_tuple=True)[0]
        if len(index) == 0:
            return 0.0
        g = g_all.select(index).requires_grad_(True)
        lrs = {"means": cfg.lr_means, "quats": cfg.lr_quats, "log_scales": cfg.lr_log_scales,
               "logit_opacities": cfg.lr_logit_opacities, "colors": cfg.lr_colors}
        opt = torch.optim.Adam([{"params": [t], "lr": lrs[name]} for name, t in g.tensors().items()], eps=1e-15)
        loss = torch.zeros(())
        for frames in windows:
            rgb_hat, depth_hat, _ = self.rasterizer(g, torch.stack([f.viewmat for f in frames]),
                                                    torch.stack([f.K for f in frames]), w, h)
            loss = map_loss(torch.stack([f.rgb for f in frames]), torch.stack([f.depth for f in frames]),
                            rgb_hat, depth_hat, cfg.depth_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        with torch.no_grad():
            g.colors.clamp_(0.0, 1.0)
            for name, t in g.tensors().items():
                getattr(g_all, name)[index] = t.detach()
        return float(loss.detach())

    # ---- persistence -----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the Gaussians and the config to a .safetensors file (keyframes are not saved).

        Args:
            path: the file to write, atomically.

        Returns:
            The path written.
        """
        meta = {"config": json.dumps(to_dict(self.config)), "frames_seen": str(self.frames_seen)}
        return save_safetensors(path, self.gaussians, meta)

    @classmethod
    def load(cls, path: str | os.PathLike, rasterizer: Rasterizer | None = None,
             device: torch.device | str | None = None) -> OnlineGaussianMap:
        """Load a map written by :meth:`save` (no keyframes: the next frames make new ones).

        Args:
            path: a .safetensors file from :meth:`save` (or :func:`~splatsearch.gaussians.io.save_safetensors`).
            rasterizer: the backend, as in :meth:`__init__`.
            device: as in :meth:`__init__`.

        Returns:
            The map, with its saved config (default :class:`MapConfig` if none) and frame count.
        """
        gaussians, meta = load_safetensors(path)
        config = from_dict(MapConfig, json.loads(meta["config"])) if "config" in meta else MapConfig()
        m = cls(config, rasterizer, gaussians, device)
        m.frames_seen = int(meta.get("frames_seen", 0))
        return m
