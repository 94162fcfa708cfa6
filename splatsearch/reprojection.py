"""Keyframe reprojection: NVSM view sources beside the 3DGS map (ours; the paper renders the map).

The RGB-D frames in which SOIM saw an object are kept as keyframes of that object. For an NVSM
camera, the ``frames_per_view`` keyframes that saw the object from the nearest directions are
forward-warped into it: every valid pixel is back-projected (the mapping P,
:func:`splatsearch.geometry.backproject`) and projected into the camera, and a z-buffer keeps the
nearest point per pixel; each point is splatted as a square of its source pixel's size in the view. A
3x3 depth test then replaces see-through pixels (a far point showing through the cracks of a near
surface) by their nearest neighbour. Pixels that no keyframe reaches stay holes (opacity 0): what VCICN
exists to complete.

:class:`HybridViews` combines two sources: reprojection where frames reach, the 3DGS map only to
fill its holes, and the mask where neither has data. Both expose the map's ``render_views`` /
``render``, so :func:`splatsearch.nvsm.synthesize_views` takes any of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import geometry
from .gaussians.online_map import MapRender


@dataclass
class ReprojectionConfig:
    """Which frames are kept and how they are warped. None of these values is the paper's."""

    keyframe_every: int = 2  # keep every N-th frame in which SOIM saw an object
    frames_per_object: int = 24  # at most this many keyframes per object (the farthest are dropped)
    frames_per_view: int = 12  # keyframes warped into one NVSM camera, nearest viewing direction first
    min_depth_m: float = 0.05  # points nearer the NVSM camera than this are dropped
    see_through_ratio: float = 1.05  # a pixel this much deeper than a 3x3 neighbour is a see-through
    max_splat_px: int = 4  # a point covers its source pixel's size in the view, up to this many pixels


@dataclass
class Keyframe:
    """One RGB-D frame as world points: ``points`` (P, 3) float32 and ``colors`` (P, 3) uint8 of its
    valid pixels, ``footprint`` (P,) float32 the metric side of each pixel at its depth (depth / focal),
    and the camera position (3,)."""

    points: np.ndarray
    colors: np.ndarray
    footprint: np.ndarray
    position: np.ndarray


class KeyframeStore:
    """The keyframes of every object of D_O: ``add`` one frame with the entries seen in it."""

    def __init__(self, config: ReprojectionConfig | None = None):
        self.config = config or ReprojectionConfig()
        self.frames: dict[int, Keyframe] = {}
        self.by_entry: dict[int, list[int]] = {}
        self._seen = 0

    def add(self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, pose_c2w: np.ndarray,
            entries: list[tuple[int, np.ndarray]]) -> bool:
        """Keep this frame for ``entries`` ([(entry index, centroid)]) if it is the N-th frame with a
        sighting or the first of one of them; returns whether it was kept."""
        if not entries:
            return False
        self._seen += 1
        first = any(index not in self.by_entry for index, _ in entries)
        if (self._seen - 1) % self.config.keyframe_every and not first:
            return False
        valid = np.isfinite(depth) & (depth > 0)
        pts = geometry.backproject(depth, K, np.asarray(pose_c2w, np.float64))[valid].astype(np.float32)
        fid = self._seen
        self.frames[fid] = Keyframe(pts, np.ascontiguousarray(rgb[valid]), (depth[valid] / K[0, 0]).astype(np.float32),
                                    np.asarray(pose_c2w)[:3, 3].copy())
        for index, centroid in entries:
            ids = self.by_entry.setdefault(index, [])
            ids.append(fid)
            if len(ids) > self.config.frames_per_object:  # drop the frame farthest from the object
                far = max(ids, key=lambda i: float(np.linalg.norm(self.frames[i].position - centroid)))
                ids.remove(far)
        live = {i for ids in self.by_entry.values() for i in ids}
        for i in [i for i in self.frames if i not in live]:
            del self.frames[i]
        return True

    def views(self, entry_index: int, centroid: np.ndarray) -> ReprojectionViews:
        """The view source of one object (a ValueError if it has no keyframe)."""
        ids = self.by_entry.get(entry_index, [])
        if not ids:
            raise ValueError(f"object {entry_index} has no keyframe to reproject")
        return ReprojectionViews([self.frames[i] for i in ids], centroid, self.config)


class ReprojectionViews:
    """Forward-warps an object's keyframes into NVSM cameras (the map's ``render_views`` interface)."""

    def __init__(self, frames: list[Keyframe], centroid: np.ndarray, config: ReprojectionConfig | None = None):
        self.frames, self.centroid = frames, np.asarray(centroid, np.float64)
        self.config = config or ReprojectionConfig()
        d = np.stack([f.position for f in frames]) - self.centroid
        self._dirs = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    def _nearest_frames(self, eye: np.ndarray) -> list[Keyframe]:
        d = eye - self.centroid
        cos = self._dirs @ (d / max(np.linalg.norm(d), 1e-9))
        order = np.argsort(-cos, kind="stable")[:self.config.frames_per_view]
        return [self.frames[i] for i in order]

    def render_views(self, poses_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        rs = [self.render(p, K, width, height) for p in np.asarray(poses_c2w, np.float64).reshape(-1, 4, 4)]
        return MapRender(*(np.stack(a) for a in zip(*rs)))

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        frames = self._nearest_frames(np.asarray(pose_c2w)[:3, 3])
        return forward_warp([f.points for f in frames], [f.colors for f in frames], [f.footprint for f in frames],
                            pose_c2w, K, width, height, self.config)


def forward_warp(points: np.ndarray, colors: np.ndarray, footprint: np.ndarray, pose_c2w: np.ndarray, K: np.ndarray,
                 width: int, height: int, config: ReprojectionConfig | None = None) -> MapRender:
    """Z-buffered splatting of coloured world points into one camera, each a square of its source pixel's
    size there (``footprint`` (P,) metres x focal / depth, 1 to ``max_splat_px`` pixels), then the 3x3 depth
    test; opacity 1 where a point landed, 0 in the holes. ``points`` may be a list of (P_i, 3) arrays with
    matching lists of colours and footprints (one per keyframe: nothing is concatenated)."""
    cfg = config or ReprojectionConfig()
    groups = list(zip(points, colors, footprint)) if isinstance(points, list) else [(points, colors, footprint)]
    w2c = geometry.invert_pose(np.asarray(pose_c2w, np.float64))
    K = np.asarray(K, np.float64)
    depth = np.full((height, width), np.inf)
    rgb = np.zeros((height, width, 3), np.uint8)
    for p, c, f in groups:
        _splat(np.ascontiguousarray(p, np.float32), np.ascontiguousarray(c, np.uint8),
               np.ascontiguousarray(f, np.float32), w2c, K, float(cfg.min_depth_m), int(cfg.max_splat_px), depth, rgb)
    depth, rgb = _depth_test(depth, rgb, cfg.see_through_ratio)
    hit = np.isfinite(depth)
    return MapRender(rgb, np.where(hit, depth, 0.0).astype(np.float32), hit.astype(np.float32))


@njit(cache=True)
def _splat(points, colors, footprint, w2c, K, min_depth, max_splat, depth, rgb):  # pragma: no cover (numba)
    """The z-buffer of :func:`forward_warp`, in place on ``depth`` [H, W] (inf = empty) and ``rgb``: point i
    projects to (u, v) (pixel centres at +0.5) at depth z and covers the k x k pixels floor(u + o), o in
    arange(k) - (k - 1) / 2, k = clip(ceil(footprint x fx / z - 1e-3), 1, max_splat); the nearest wins, the
    earlier point on a tie."""
    height, width = depth.shape
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for i in range(points.shape[0]):
        x, y, zw = float(points[i, 0]), float(points[i, 1]), float(points[i, 2])
        z = w2c[2, 0] * x + w2c[2, 1] * y + w2c[2, 2] * zw + w2c[2, 3]
        if not z > min_depth:
            continue
        u = (w2c[0, 0] * x + w2c[0, 1] * y + w2c[0, 2] * zw + w2c[0, 3]) / z * fx + cx
        v = (w2c[1, 0] * x + w2c[1, 1] * y + w2c[1, 2] * zw + w2c[1, 3]) / z * fy + cy
        if not (u >= 0.0 and u < width and v >= 0.0 and v < height):
            continue
        k = min(max(int(math.ceil(footprint[i] * fx / z - 1e-3)), 1), max_splat)
        half = (k - 1) / 2.0
        for a in range(k):
            row = int(math.floor(v + a - half))
            if row < 0 or row >= height:
                continue
            for b in range(k):
                col = int(math.floor(u + b - half))
                if col < 0 or col >= width or not z < depth[row, col]:
                    continue
                depth[row, col] = z
                rgb[row, col, 0], rgb[row, col, 1], rgb[row, col, 2] = colors[i, 0], colors[i, 1], colors[i, 2]


def _depth_test(depth: np.ndarray, rgb: np.ndarray, ratio: float, min_front: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Replace each see-through pixel, one with at least ``min_front`` of its 8 neighbours nearer by
    ``ratio``, by the nearest of them (the first in row-major order on a tie): a far point showing through
    a near surface's cracks is hidden, silhouettes keep their edge, and empty pixels (``depth`` inf) stay
    holes. Every test reads the input depth, not pixels already replaced."""
    out_d, out_c = depth.copy(), rgb.copy()
    _replace_see_through(depth, rgb, float(ratio), int(min_front), out_d, out_c)
    return out_d, out_c


@njit(cache=True)
def _replace_see_through(depth, rgb, ratio, min_front, out_d, out_c):  # pragma: no cover (numba)
    h, w = depth.shape
    for y in range(h):
        for x in range(w):
            d = depth[y, x]
            if not math.isfinite(d):
                continue
            front, best, by, bx = 0, math.inf, -1, -1
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    yy, xx = y + dy, x + dx
                    if (dy == 0 and dx == 0) or yy < 0 or yy >= h or xx < 0 or xx >= w:
                        continue
                    nd = depth[yy, xx]
                    if nd * ratio < d:
                        front += 1
                    if nd < best:
                        best, by, bx = nd, yy, xx
            if front >= min_front:
                out_d[y, x] = best
                out_c[y, x, 0], out_c[y, x, 1], out_c[y, x, 2] = rgb[by, bx, 0], rgb[by, bx, 1], rgb[by, bx, 2]


class HybridViews:
    """``primary`` (reprojection) where it has data, ``fill`` (the 3DGS map) in its holes where the map's
    opacity reaches ``threshold``; the rest is missing."""

    def __init__(self, primary, fill, threshold: float = 0.5):
        self.primary, self.fill, self.threshold = primary, fill, threshold

    def render_views(self, poses_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        a = self.primary.render_views(poses_c2w, K, width, height)
        b = self.fill.render_views(poses_c2w, K, width, height)
        use_a = a.opacity >= self.threshold
        return MapRender(np.where(use_a[..., None], a.rgb, b.rgb), np.where(use_a, a.depth, b.depth),
                         np.where(use_a, a.opacity, b.opacity).astype(np.float32))

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int) -> MapRender:
        r = self.render_views(np.asarray(pose_c2w)[None], K, width, height)
        return MapRender(r.rgb[0], r.depth[0], r.opacity[0])
