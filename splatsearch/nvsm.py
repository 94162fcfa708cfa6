"""Novel Viewpoint Synthesis Module (paper IV.C): N_R views of an object from the 3DGS map.

Cameras sit on the upper hemisphere of radius r_v around the centroid mu^(i), at fixed azimuth steps
of 360 / N_R degrees from the robot's own viewing direction and a fixed elevation (raised if needed
to stay above the floor), each looking at the centroid (:func:`splatsearch.geometry.look_at`). r_v is
fixed, or (ours) scaled to the object's size (``nvsm.radius_mode``). The occlusion check: a view with
fewer than ``min_correspondences`` FEM correspondences to the previous kept view is discarded and
replaced by the next angle. View 0 is the robot's observation of the object (a square crop of the
frame, resized), mask all zeros (IV.D); views 1.. are renders of the view source (the map, or ours:
reprojected keyframes) whose masks mark opacity < threshold (1 = missing, to inpaint).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from . import geometry
from .gaussians.online_map import MapRender
from .perception.base import Matcher, box_of_mask, dilate_mask
from .soim import ObjectEntry, ReferenceView


@dataclass
class NVSMConfig:
    """Novel viewpoint synthesis (IV.C). The paper gives N_R = 8; r_v and the rest are ours."""

    n_views: int = 8  # N_R (paper), view 0 included
    radius_m: float = 1.5  # r_v (not given in the paper)
    radius_mode: str = "fixed"  # "fixed": r_v = radius_m; "object": r_v = radius_per_extent x the object's size
    radius_per_extent: float = 1.2  # "object" mode: the object then spans about 0.7 of a 60 deg view
    min_radius_m: float = 0.8  # "object" mode bounds; also the closest a backed-off camera comes
    max_radius_m: float = 2.5  # "object" mode's largest r_v
    backoff_factor: float = 0.7  # a camera in a wall or without line of sight first moves this much closer ...
    backoff_steps: int = 1  # ... this many times, before the next angle is tried
    wall_clearance_m: float = 0.25  # ours: a camera this close to an occupied cell stands in a wall
    object_margin_m: float = 0.15  # ours: occupied cells this close to the object's points are the object
    elevation_deg: float = 20.0  # above the centroid's horizontal plane: the upper hemisphere
    # ours: rings of the upper hemisphere for views 1..N_R-1, which take these elevations in turn (e.g. [20, 50]:
    # 20, 50, 20, ... degrees, each raised as elevation_deg is to stay above the floor); empty: every view at
    # elevation_deg, the preset's single ring
    elevation_rings_deg: list[float] = field(default_factory=list)
    min_camera_height_m: float = 0.2  # cameras stay this far above the floor
    image_size: int = 256  # MVInpainter-O's 256x256
    hfov_deg: float = 60.0  # ours: the views' field of view, degrees
    # VCICN's mask M_i: rendered opacity below this is missing (1 = to inpaint). The same 0.5 as the map's
    # tau_o, but another decision, kept apart: tau_o (Eq. 5) says where the map densifies as it is built,
    # this says which pixels of a finished view VCICN completes; either may be tuned without the other.
    opacity_threshold: float = 0.5
    occlusion_check: bool = True  # the paper's check with the FEM matcher
    min_correspondences: int = 1  # fewer correspondences with the previous view -> occluded
    replacement_step_deg: float = 15.0  # a discarded view is replaced by the next angle, this far on
    max_replacements: int = 2  # tries per view before the last try is kept and flagged occluded
    crop_margin: float = 1.5  # view 0: square crop of the robot frame, this x the mask's bounding box
    object_mask_dilate_px: int = 3  # the object's projected points, dilated, are its mask in each view


@dataclass
class NovelViews:
    """What VCICN consumes (``images``, ``masks``), and the cameras the views were taken from."""

    images: np.ndarray  # (N_R, H, W, 3) uint8
    masks: np.ndarray  # (N_R, H, W) bool, True = missing; masks[0] is all False
    poses_c2w: np.ndarray  # (N_R, 4, 4) OpenCV camera-to-world; [0] is the robot's camera
    Ks: np.ndarray  # (N_R, 3, 3); [0] is the robot's K cropped and scaled, [1:] share one K
    opacity: np.ndarray  # (N_R, H, W) float32 rendered opacity; [0] is all ones
    azimuths_deg: np.ndarray  # (N_R,) azimuth of each camera around the centroid (0 = +Z)
    occluded: np.ndarray  # (N_R,) bool, kept although the occlusion check failed every try
    centroid: np.ndarray  # (3,)
    radius_m: float
    elevation_deg: float  # of the first ring, after the floor constraint
    renders: int  # map renders made, the occlusion check's replacements included
    object_masks: np.ndarray  # (N_R, H, W) bool, where each view shows the object (FEM's fem.on_object)
    reference: ReferenceView  # the whole robot frame that view 0 crops (FEM's fem.view0="frame")
    elevations_deg: np.ndarray | None = None  # (N_R,) each camera's elevation; [0] the robot's, seen from the object


def hemisphere_poses(centroid: np.ndarray, azimuths_deg: np.ndarray, radius_m: float,
                     elevation_deg) -> np.ndarray:
    """(M, 4, 4) c2w poses at ``radius_m`` from the centroid, at the given azimuths (degrees, 0 = +Z,
    counter-clockwise seen from above) and elevations, each looking at the centroid.

    Args:
        centroid: [3] float target point, world metres (y up).
        azimuths_deg: [M] float azimuths, degrees.
        radius_m: distance of the cameras from the centroid, metres.
        elevation_deg: elevation above the centroid's horizontal plane, degrees: one for all, or [M].

    Returns:
        [M, 4, 4] float64 OpenCV camera-to-world poses.
    """
    c = np.asarray(centroid, np.float64)
    azimuths = np.radians(np.asarray(azimuths_deg, np.float64))
    elevations = np.broadcast_to(np.asarray(elevation_deg, np.float64), azimuths.shape)
    poses = []
    for az, el_deg in zip(azimuths, elevations):
        el = math.radians(float(el_deg))
        offset = radius_m * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        poses.append(geometry.look_at(c + offset, c))
    return np.stack(poses)


def view_radius(entry: ObjectEntry, cfg: NVSMConfig) -> float:
    """r_v: ``cfg.radius_m``, or (``radius_mode="object"``, ours) ``radius_per_extent`` x the object's size
    (the largest 5-95 percentile span of its points along x, y, z) within [min_radius_m, max_radius_m].

    Args:
        entry: the object; ``entry.points`` [P, 3] world metres.
        cfg: the NVSM config (``radius_mode``, ``radius_m``, ``radius_per_extent``, the radius bounds).

    Returns:
        r_v, metres.

    Raises:
        ValueError: an unknown ``radius_mode``.
    """
    if cfg.radius_mode == "fixed":
        return float(cfg.radius_m)
    if cfg.radius_mode != "object":
        raise ValueError(f"nvsm.radius_mode must be 'fixed' or 'object', got {cfg.radius_mode!r}")
    lo, hi = np.percentile(np.asarray(entry.points, np.float64).reshape(-1, 3), [5, 95], axis=0)
    return float(np.clip(cfg.radius_per_extent * float((hi - lo).max()), cfg.min_radius_m, cfg.max_radius_m))


def view_elevation(centroid: np.ndarray, cfg: NVSMConfig, radius_m: float | None = None,
                   floor_y: float = 0.0, elevation_deg: float | None = None) -> float:
    """``elevation_deg`` (default ``cfg.elevation_deg``), raised so that every camera at ``radius_m`` (default
    ``cfg.radius_m``) is ``min_camera_height_m`` above the floor.

    Args:
        centroid: [3] float object centroid, world metres (y up).
        cfg: the NVSM config (``elevation_deg``, ``min_camera_height_m``).
        radius_m: camera distance from the centroid, metres (default ``cfg.radius_m``).
        floor_y: world height of the floor, metres (the agent's: its camera's height minus camera_height_m).

    Returns:
        The elevation, degrees.

    Raises:
        ValueError: no camera at ``radius_m`` can stay that high above the floor.
    """
    r = cfg.radius_m if radius_m is None else radius_m
    lowest = floor_y + cfg.min_camera_height_m - float(centroid[1])
    if lowest > r:
        raise ValueError(f"centroid at height {centroid[1]:.2f} m: no camera at r_v={r:.2f} m stays "
                         f"{cfg.min_camera_height_m} m above the floor (y={floor_y}); raise nvsm.radius_m")
    wanted = cfg.elevation_deg if elevation_deg is None else elevation_deg
    return max(wanted, math.degrees(math.asin(max(lowest / r, -1.0))))


def reference_crop(ref: ReferenceView, size: int, margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """View 0: a square crop of the robot frame around the object's mask (``margin`` x its box, inside
    the frame), resized to ``size``; returns the image (size, size, 3), the crop's K (3, 3) and the
    object's mask in it (size, size) bool.

    Args:
        ref: the robot frame: rgb [H, W, 3] uint8, mask [H, W] bool (non-empty), K [3, 3].
        size: side of the output, pixels.
        margin: crop side / the larger side of the mask's box (clipped to the frame).

    Returns:
        image [size, size, 3] uint8, K [3, 3] (the dtype of ``ref.K``), mask [size, size] bool.

    Raises:
        ValueError: the reference mask is empty.
    """
    if not ref.mask.any():
        raise ValueError("the reference view has an empty mask")
    h, w = ref.mask.shape
    x0, y0, x1, y1 = box_of_mask(ref.mask)
    side = int(min(max(x1 - x0, y1 - y0) * margin, h, w))
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    left = int(np.clip(cx - side // 2, 0, w - side))
    top = int(np.clip(cy - side // 2, 0, h - side))
    image = cv2.resize(ref.rgb[top:top + side, left:left + side], (size, size), interpolation=cv2.INTER_AREA)
    mask = cv2.resize(ref.mask[top:top + side, left:left + side].astype(np.uint8), (size, size),
                      interpolation=cv2.INTER_NEAREST).astype(bool)
    s = size / side
    K = ref.K.copy()
    K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * s
    K[0, 2], K[1, 2] = (K[0, 2] - left) * s, (K[1, 2] - top) * s
    return image, K, mask


def object_masks(points: np.ndarray, poses_c2w: np.ndarray, K: np.ndarray, size: int, depth: np.ndarray,
                 dilate_px: int) -> np.ndarray:
    """(M, size, size) bool: where each render (depth (M, size, size), 0 = nothing) shows the object, from
    its points (P, 3) projected into the cameras and kept where they are not behind the rendered
    surface, dilated by ``dilate_px``.

    Args:
        points: [P, 3] float object points, world metres.
        poses_c2w: [M, 4, 4] float OpenCV camera-to-world poses of the renders.
        K: [3, 3] float intrinsics shared by the renders.
        size: side of the square renders, pixels.
        depth: [M, size, size] float rendered depth, metres; 0 = nothing rendered.
        dilate_px: dilation of each mask, pixels (0: none).

    Returns:
        [M, size, size] bool object masks.
    """
    out = np.zeros((len(poses_c2w), size, size), bool)
    for k, pose in enumerate(poses_c2w):
        uv, z = geometry.project(np.asarray(points, np.float64), pose, K)
        u, v = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
        ok = (z > 0) & (u >= 0) & (u < size) & (v >= 0) & (v < size)
        u, v, z = u[ok], v[ok], z[ok]
        d = depth[k][v, u]
        front = (d <= 0) | (z <= 1.05 * d + 0.05)
        out[k][v[front], u[front]] = True
        out[k] = dilate_mask(out[k], dilate_px)
    return out


def synthesize_views(entry: ObjectEntry, source, matcher: Matcher, config: NVSMConfig | None = None,
                     camera_free: Callable[[np.ndarray], bool] | None = None, floor_y: float = 0.0) -> NovelViews:
    """Render N_R views of ``entry`` from ``source`` as IV.C describes. ``source`` has the map's
    ``render_views`` / ``render``: the 3DGS map (the paper), :mod:`splatsearch.reprojection`'s keyframe
    sources (ours), or the simulator (the ``oracle_nvsm`` diagnostic).

    ``camera_free(pose_c2w)``, if given, also counts a camera as occluded when it is False (the agent
    passes a test against its occupancy map: inside or behind a wall; ours, beside the paper's check).
    Such a camera first moves closer along its ray (``backoff_steps`` x ``backoff_factor``, ours), then
    the next angle is tried, as for the paper's check.

    Args:
        entry: the object (centroid [3], points [P, 3] world metres, and its reference view).
        source: the view source; ``render_views(poses [M, 4, 4], K, size, size)`` and
            ``render(pose [4, 4], K, size, size)`` return :class:`~splatsearch.gaussians.online_map.MapRender`.
        matcher: E of the occlusion check (correspondences to the previous kept view).
        config: the NVSM config (default :class:`~splatsearch.perception.config.NVSMConfig`; ``n_views`` >= 2).
        camera_free: optional test of a [4, 4] OpenCV camera-to-world pose, e.g. :func:`camera_in_free_space`.
        floor_y: world height of the floor, metres (see :func:`view_elevation`).

    Returns:
        :class:`NovelViews` of N_R = ``n_views`` views of ``image_size`` x ``image_size`` pixels.

    Raises:
        ValueError: ``n_views`` < 2, an invalid radius / elevation setting or an empty reference mask.
    """
    cfg = config or NVSMConfig()
    if cfg.n_views < 2:
        raise ValueError(f"nvsm.n_views must be >= 2 (view 0 + renders), got {cfg.n_views}")
    c, size = np.asarray(entry.centroid, np.float64), cfg.image_size
    radius = view_radius(entry, cfg)
    rings = list(cfg.elevation_rings_deg) or [cfg.elevation_deg]
    ring_of = [rings[k % len(rings)] for k in range(cfg.n_views - 1)]  # view k + 1's wanted elevation
    elevations = [view_elevation(c, cfg, radius, floor_y, e) for e in ring_of]
    K = geometry.intrinsics_from_hfov(size, size, cfg.hfov_deg)
    image0, K0, mask0 = reference_crop(entry.reference, size, cfg.crop_margin)
    robot = entry.reference.pose_c2w[:3, 3] - c
    az0 = math.degrees(math.atan2(robot[0], robot[2]))
    radii = [max(cfg.min_radius_m, radius * cfg.backoff_factor ** j) for j in range(cfg.backoff_steps + 1)]
    radii = [r for i, r in enumerate(radii) if i == 0 or r < radii[i - 1]]

    step = 360.0 / cfg.n_views
    azimuths = az0 + step * np.arange(1, cfg.n_views)
    poses = hemisphere_poses(c, azimuths, radius, elevations)
    first = source.render_views(poses, K, size, size)  # 1. the fixed angular steps, in one call
    images, opac, depths = [image0], [np.ones((size, size), np.float32)], [np.zeros((size, size), np.float32)]
    kept_az, occluded, kept_poses, renders = [az0], [False], [entry.reference.pose_c2w], len(poses)
    for k in range(len(azimuths)):  # 2. the occlusion checks, replacing a view by a closer camera or the next angle
        az, pose, r = azimuths[k], poses[k], MapRender(first.rgb[k], first.depth[k], first.opacity[k])
        ok = _free(camera_free, pose) and _visible_from(images[-1], r.rgb, matcher, cfg)
        tries = [(azimuths[k] + j * cfg.replacement_step_deg, rad)
                 for j in range(cfg.max_replacements + 1) for rad in radii][1:]
        for t_az, t_rad in tries:
            if ok:
                break
            t_pose = hemisphere_poses(c, [t_az], t_rad, view_elevation(c, cfg, t_rad, floor_y, ring_of[k]))[0]
            if not _free(camera_free, t_pose):
                continue
            az, pose, r = t_az, t_pose, source.render(t_pose, K, size, size)
            renders += 1
            ok = _visible_from(images[-1], r.rgb, matcher, cfg)
        images.append(r.rgb)
        opac.append(r.opacity.astype(np.float32))
        depths.append(r.depth.astype(np.float32))
        kept_az.append(az)
        kept_poses.append(pose)
        occluded.append(not ok)
    opacity = np.stack(opac)
    masks = opacity < cfg.opacity_threshold
    masks[0] = False
    kept_poses = np.stack(kept_poses)
    on_object = object_masks(entry.points, kept_poses[1:], K, size, np.stack(depths[1:]), cfg.object_mask_dilate_px)
    seen_from = kept_poses[:, :3, 3] - c
    kept_el = np.degrees(np.arctan2(seen_from[:, 1], np.linalg.norm(seen_from[:, [0, 2]], axis=1)))
    return NovelViews(np.stack(images), masks, kept_poses, np.stack([K0] + [K] * (cfg.n_views - 1)),
                      opacity, (np.asarray(kept_az) + 180.0) % 360.0 - 180.0, np.asarray(occluded), c,
                      radius, elevations[0], renders, np.concatenate([mask0[None], on_object]), entry.reference,
                      kept_el)


def camera_in_free_space(occupancy, pose: np.ndarray, object_points: np.ndarray, wall_clearance_m: float = 0.0,
                         object_margin_m: float = 0.15) -> bool:
    """An NVSM camera is usable if it stands in explored free space, no occupied cell lies within
    ``wall_clearance_m`` of it (a square window), and no occupied cell lies on the line from it to the
    object's centroid other than the object's own (cells within ``object_margin_m`` of its points, so a
    wall right behind the object still blocks). ``occupancy``: a :class:`~splatsearch.mapping.OccupancyMap`;
    ``object_points`` (P, 3) world.

    Args:
        occupancy: the agent's occupancy map (its ``grid`` over world x, z; ``free`` and ``occupied`` cells).
        pose: [4, 4] float OpenCV camera-to-world pose of the camera, metres.
        object_points: [P, 3] float object points, world metres.
        wall_clearance_m: half-side of the square window that must hold no occupied cell, metres.
        object_margin_m: cells within this distance of an object point do not block the line, metres.

    Returns:
        True if the camera is usable.
    """
    occ, g = occupancy, occupancy.grid
    obj = np.asarray(object_points, np.float64).reshape(-1, 3)[:, [0, 2]]
    eye, c = pose[:3, 3][[0, 2]], obj.mean(axis=0)
    rc = g.to_cells(eye)
    if not g.inside(rc) or not occ.free[rc[0], rc[1]]:
        return False
    r = int(math.ceil(wall_clearance_m / g.resolution))
    if r > 0 and occ.occupied[max(rc[0] - r, 0):rc[0] + r + 1, max(rc[1] - r, 0):rc[1] + r + 1].any():
        return False
    n = max(2, int(np.linalg.norm(c - eye) / (0.5 * g.resolution)))
    pts = eye[None] + np.linspace(0.0, 1.0, n)[:, None] * (c - eye)[None]
    pts = pts[cKDTree(obj).query(pts)[0] > object_margin_m]
    cells = g.to_cells(pts)
    cells = cells[g.inside(cells)]
    return not occ.occupied[cells[:, 0], cells[:, 1]].any()


def _free(camera_free, pose: np.ndarray) -> bool:
    return camera_free is None or bool(camera_free(pose))


def _visible_from(previous: np.ndarray, current: np.ndarray, matcher: Matcher, cfg: NVSMConfig) -> bool:
    return not cfg.occlusion_check or matcher.correspondences(previous, current) >= cfg.min_correspondences
