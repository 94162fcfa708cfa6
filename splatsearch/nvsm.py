"""Novel Viewpoint Synthesis Module (paper IV.C): N_R views of an object from the 3DGS map.

Cameras sit on the upper hemisphere of radius r_v around the centroid mu^(i), at fixed azimuth steps
of 360 / N_R degrees from the robot's own viewing direction and a fixed elevation (raised if needed
to stay above the floor), each looking at the centroid (:func:`splatsearch.geometry.look_at`). The
occlusion check: a view with fewer than ``min_correspondences`` FEM correspondences to the previous
kept view is discarded and replaced by the next angle. View 0 is the robot's observation of the
object (a square crop of the frame, resized), mask all zeros (IV.D); views 1.. are map renders whose
masks mark opacity < threshold (1 = missing, to inpaint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from . import geometry
from .perception.base import Matcher, box_of_mask
from .perception.config import NVSMConfig
from .soim import ObjectEntry, ReferenceView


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
    elevation_deg: float  # after the floor constraint
    renders: int  # map renders made, the occlusion check's replacements included


def hemisphere_poses(centroid: np.ndarray, azimuths_deg: np.ndarray, radius_m: float, elevation_deg: float) -> np.ndarray:
    """(M, 4, 4) c2w poses at ``radius_m`` from the centroid, at the given azimuths (degrees, 0 = +Z,
    counter-clockwise seen from above) and elevation, each looking at the centroid."""
    c = np.asarray(centroid, np.float64)
    el = math.radians(elevation_deg)
    poses = []
    for az in np.radians(np.asarray(azimuths_deg, np.float64)):
        offset = radius_m * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        poses.append(geometry.look_at(c + offset, c))
    return np.stack(poses)


def view_elevation(centroid: np.ndarray, cfg: NVSMConfig) -> float:
    """``cfg.elevation_deg``, raised so that every camera is ``min_camera_height_m`` above the floor."""
    lowest = cfg.floor_y + cfg.min_camera_height_m - float(centroid[1])
    if lowest > cfg.radius_m:
        raise ValueError(f"centroid at height {centroid[1]:.2f} m: no camera at r_v={cfg.radius_m} m stays "
                         f"{cfg.min_camera_height_m} m above the floor (y={cfg.floor_y}); raise nvsm.radius_m")
    return max(cfg.elevation_deg, math.degrees(math.asin(max(lowest / cfg.radius_m, -1.0))))


def reference_crop(ref: ReferenceView, size: int, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """View 0: a square crop of the robot frame around the object's mask (``margin`` x its box, inside
    the frame), resized to ``size``; returns the image (size, size, 3) and the crop's K (3, 3)."""
    if not ref.mask.any():
        raise ValueError("the reference view has an empty mask")
    h, w = ref.mask.shape
    x0, y0, x1, y1 = box_of_mask(ref.mask)
    side = int(min(max(x1 - x0, y1 - y0) * margin, h, w))
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    left = int(np.clip(cx - side // 2, 0, w - side))
    top = int(np.clip(cy - side // 2, 0, h - side))
    image = cv2.resize(ref.rgb[top:top + side, left:left + side], (size, size), interpolation=cv2.INTER_AREA)
    s = size / side
    K = ref.K.copy()
    K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * s
    K[0, 2], K[1, 2] = (K[0, 2] - left) * s, (K[1, 2] - top) * s
    return image, K


def synthesize_views(entry: ObjectEntry, gmap, matcher: Matcher, config: NVSMConfig | None = None,
                     camera_free: Callable[[np.ndarray], bool] | None = None) -> NovelViews:
    """Render N_R views of ``entry`` from ``gmap`` (an ``OnlineGaussianMap``) as IV.C describes.

    ``camera_free(pose_c2w)``, if given, also counts a camera as occluded when it is False (the agent
    passes a test against its occupancy map: inside or behind a wall; ours, beside the paper's check).
    """
    cfg = config or NVSMConfig()
    if cfg.n_views < 2:
        raise ValueError(f"nvsm.n_views must be >= 2 (view 0 + renders), got {cfg.n_views}")
    c, size = np.asarray(entry.centroid, np.float64), cfg.image_size
    elevation = view_elevation(c, cfg)
    K = geometry.intrinsics_from_hfov(size, size, cfg.hfov_deg)
    image0, K0 = reference_crop(entry.reference, size, cfg.crop_margin)
    robot = entry.reference.pose_c2w[:3, 3] - c
    az0 = math.degrees(math.atan2(robot[0], robot[2]))

    step = 360.0 / cfg.n_views
    azimuths = az0 + step * np.arange(1, cfg.n_views)
    poses = hemisphere_poses(c, azimuths, cfg.radius_m, elevation)
    first = gmap.render_views(poses, K, size, size)  # 1. the fixed angular steps, in one call
    images, opac, kept_az, occluded = [image0], [np.ones((size, size), np.float32)], [az0], [False]
    kept_poses, renders = [entry.reference.pose_c2w], len(poses)
    for k in range(len(azimuths)):  # 2. the occlusion check, replacing a view by the next angle
        az, pose, rgb, alpha = azimuths[k], poses[k], first.rgb[k], first.opacity[k]
        ok = _free(camera_free, pose) and _visible_from(images[-1], rgb, matcher, cfg)
        for j in range(1, cfg.max_replacements + 1):
            if ok:
                break
            az = azimuths[k] + j * cfg.replacement_step_deg
            pose = hemisphere_poses(c, [az], cfg.radius_m, elevation)[0]
            r = gmap.render(pose, K, size, size)
            renders += 1
            rgb, alpha = r.rgb, r.opacity
            ok = _free(camera_free, pose) and _visible_from(images[-1], rgb, matcher, cfg)
        images.append(rgb)
        opac.append(alpha.astype(np.float32))
        kept_az.append(az)
        kept_poses.append(pose)
        occluded.append(not ok)
    opacity = np.stack(opac)
    masks = opacity < cfg.opacity_threshold
    masks[0] = False
    return NovelViews(np.stack(images), masks, np.stack(kept_poses), np.stack([K0] + [K] * (cfg.n_views - 1)),
                      opacity, (np.asarray(kept_az) + 180.0) % 360.0 - 180.0, np.asarray(occluded), c,
                      cfg.radius_m, elevation, renders)


def _free(camera_free, pose: np.ndarray) -> bool:
    return camera_free is None or bool(camera_free(pose))


def _visible_from(previous: np.ndarray, current: np.ndarray, matcher: Matcher, cfg: NVSMConfig) -> bool:
    return not cfg.occlusion_check or matcher.correspondences(previous, current) >= cfg.min_correspondences
