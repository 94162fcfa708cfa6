"""Semantic Object Identification Module (paper IV.B): the object database D_O.

For each segmented detection: mask pixels -> 3D points through depth and pose (the mapping P,
:func:`splatsearch.geometry.backproject`) -> the 3DGS map's Gaussians G^(i) near those points ->
centroid mu^(i) = mean of their means. A detection merges into the entry of its class whose centroid
is closest (within ``merge_distance_m``), else it is appended. Each entry keeps the set X^(i) of
distinct camera positions it was seen from; NVSM is due when |X^(i)| mod f_O == 0.

The database only sees RGB-D, pose, K, masks and the map: never simulator ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from . import geometry
from .perception.base import Detection


@dataclass
class SOIMConfig:
    """Object database D_O (IV.B). None of these values is given in the paper."""

    mask_erode_px: int = 1  # drop mask border pixels, where depth mixes object and background
    # points lower than this above the floor are floor, not object (the occupancy map's obstacle_min_height): a
    # learned mask that bleeds onto the floor otherwise stretches the object toward the robot, and EP stops short
    # of the goal (docs/perception.md measures it; the value is the occupancy map's, not tuned). Needs the floor's
    # height (the agent passes it); 0 = keep all
    floor_clearance_m: float = 0.1
    voxel_m: float = 0.02  # the points kept per object are thinned to one per voxel of this side
    max_points: int = 4000  # at most this many points per object (random subset beyond)
    gaussian_radius_m: float = 0.05  # a Gaussian belongs to the object if its mean is this close to a point
    merge_distance_m: float = 0.5  # same class and centroids closer than this -> the same object
    f_O: int = 3  # NVSM runs when |X| mod f_O == 0 (the paper does not give f_O)
    min_view_distance_m: float = 0.5  # a position is new if this far from every previous one ...
    min_view_angle_deg: float = 20.0  # ... or seen from a direction this different around the centroid


@dataclass
class ReferenceView:
    """The robot frame in which an object was seen largest: NVSM's view 0 (IV.C, IV.D)."""

    rgb: np.ndarray  # (H, W, 3) uint8, the whole frame
    mask: np.ndarray  # (H, W) bool, the object's mask in it
    pose_c2w: np.ndarray  # (4, 4)
    K: np.ndarray  # (3, 3)

    @property
    def pixels(self) -> int:
        return int(self.mask.sum())


@dataclass
class ObjectEntry:
    """O^(i) = {G^(i), mu^(i), X^(i)} plus what the agent needs around it."""

    index: int  # i, position in D_O
    category: str
    points: np.ndarray  # (P, 3) world points of all sightings, one per voxel
    gaussian_ids: np.ndarray  # (G,) int64 indices of G^(i) into the map as of the last sighting
    centroid: np.ndarray  # (3,) mu^(i), world metres
    centroid_from_gaussians: bool  # False: no Gaussian was near, mu is the points' mean
    positions: list[np.ndarray]  # X^(i): distinct camera positions (world) it was seen from
    reference: ReferenceView
    sightings: int = 1


@dataclass
class Sighting:
    """What :meth:`ObjectDatabase.observe` did with one detection."""

    detection: int  # index into the detections passed in
    entry: ObjectEntry | None  # None when skipped
    merged: bool = False  # True: merged into an existing entry; False: appended (or skipped)
    new_viewpoint: bool = False  # the camera position was added to X^(i)
    nvsm_due: bool = False  # |X^(i)| mod f_O == 0 after this sighting
    skipped: str | None = None  # why the detection was not used


class ObjectDatabase:
    """D_O. Explicit state: :attr:`entries`."""

    def __init__(self, config: SOIMConfig | None = None, seed: int = 0):
        """An empty database.

        Args:
            config: the SOIM config (default :class:`~splatsearch.perception.config.SOIMConfig`).
            seed: seed of the random subsampling of an entry's points beyond ``max_points``.
        """
        self.config = config or SOIMConfig()
        self.entries: list[ObjectEntry] = []
        self._rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.entries)

    def observe(self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, pose_c2w: np.ndarray,
                detections: list[Detection], gmap, floor_y: float | None = None) -> list[Sighting]:
        """Add one frame's segmented detections (rgb (H, W, 3) uint8, z-depth (H, W) metres, 0 = invalid)
        using ``gmap`` (an :class:`~splatsearch.gaussians.online_map.OnlineGaussianMap`, already
        updated with this frame; None without a map: centroids are then the points' means).

        Args:
            rgb: [H, W, 3] uint8 frame.
            depth: [H, W] float z-depth, metres; <= 0 or non-finite = invalid.
            K: [3, 3] float pinhole intrinsics.
            pose_c2w: [4, 4] float OpenCV camera-to-world pose, metres.
            detections: the frame's segmented detections, each with a mask [H, W] bool.
            gmap: the 3DGS map (its ``means`` [N, 3] world metres), or None.
            floor_y: the floor's world height (y up); points below ``floor_clearance_m`` above it are
                dropped as floor. None: keep every point.

        Returns:
            One :class:`Sighting` per detection, in order (``skipped`` says why one was not used).

        Raises:
            ValueError: ``depth`` and ``rgb`` differ in size.
        """
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"depth {depth.shape} and rgb {rgb.shape} differ in size")
        out, index = [], _MapIndex(gmap)
        for n, det in enumerate(detections):
            points, why = self._points(det, depth, K, pose_c2w, floor_y)
            if points is None:
                out.append(Sighting(n, None, skipped=why))
                continue
            ref = ReferenceView(rgb, det.mask, np.asarray(pose_c2w, np.float64), np.asarray(K, np.float64))
            out.append(self._add(n, det.category, points, ref, index))
        return out

    # ---- the steps of IV.B -------------------------------------------------------------------
    def _points(self, det: Detection, depth, K, pose_c2w, floor_y: float | None = None
                ) -> tuple[np.ndarray | None, str | None]:
        """Mask -> valid pixels -> world points (P) above the floor, thinned to one per voxel; or None and
        the reason."""
        if det.mask is None or det.mask.shape != depth.shape:
            return None, f"mask missing or of the wrong shape ({None if det.mask is None else det.mask.shape})"
        mask = det.mask.astype(bool)
        if self.config.mask_erode_px > 0 and mask.any():
            k = 2 * self.config.mask_erode_px + 1
            mask = cv2.erode(mask.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
        if not mask.any():
            return None, "empty mask"
        valid = mask & np.isfinite(depth) & (depth > 0)
        if not valid.any():
            return None, "no valid depth in the mask (object behind the camera or out of range)"
        v, u = np.nonzero(valid)
        points = geometry.backproject(depth, K, np.asarray(pose_c2w, np.float64), np.stack([u, v], axis=1))
        if floor_y is not None and self.config.floor_clearance_m > 0:
            points = points[points[:, 1] - floor_y >= self.config.floor_clearance_m]
            if not len(points):
                return None, "only floor in the mask"
        return self._thin(points), None

    def _thin(self, points: np.ndarray) -> np.ndarray:
        cells = np.floor(points / self.config.voxel_m).astype(np.int64)
        cells -= cells.min(axis=0)
        span = cells.max(axis=0) + 1
        _, keep = np.unique((cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2], return_index=True)
        points = points[np.sort(keep)]
        if len(points) > self.config.max_points:
            points = points[np.sort(self._rng.choice(len(points), self.config.max_points, replace=False))]
        return points

    def _centroid(self, points: np.ndarray, index: _MapIndex) -> tuple[np.ndarray, np.ndarray, bool]:
        """Each point -> its nearest Gaussian within ``gaussian_radius_m`` (the pixel's Gaussian under P);
        G^(i) = those Gaussians; mu = the mean of the points' Gaussians' means, so every surface patch
        counts once whatever the map's density there. With no Gaussian near, mu = the points' mean."""
        idx = index.nearest(points, self.config.gaussian_radius_m)
        hit = idx >= 0
        if hit.any():
            return np.unique(idx[hit]), index.means[idx[hit]].mean(axis=0), True
        return np.zeros(0, np.int64), points.mean(axis=0), False

    def _add(self, n: int, category: str, points: np.ndarray, ref: ReferenceView, index: _MapIndex) -> Sighting:
        ids, centroid, from_g = self._centroid(points, index)
        entry = self._match(category, centroid)
        position = ref.pose_c2w[:3, 3].copy()
        if entry is None:
            entry = ObjectEntry(len(self.entries), category, points, ids, centroid, from_g, [position], ref)
            self.entries.append(entry)
            return Sighting(n, entry, merged=False, new_viewpoint=True, nvsm_due=self._due(entry))
        entry.points = self._thin(np.concatenate([entry.points, points]))
        entry.gaussian_ids, entry.centroid, entry.centroid_from_gaussians = self._centroid(entry.points, index)
        entry.sightings += 1
        if ref.pixels > entry.reference.pixels:
            entry.reference = ref
        new = self._is_new_viewpoint(entry, position)
        if new:
            entry.positions.append(position)
        return Sighting(n, entry, merged=True, new_viewpoint=new, nvsm_due=new and self._due(entry))

    def _match(self, category: str, centroid: np.ndarray) -> ObjectEntry | None:
        """The entry of the same class with the nearest centroid within ``merge_distance_m``."""
        best, best_d = None, self.config.merge_distance_m
        for e in self.entries:
            d = float(np.linalg.norm(e.centroid - centroid))
            if e.category == category and d < best_d:
                best, best_d = e, d
        return best

    def _is_new_viewpoint(self, entry: ObjectEntry, position: np.ndarray) -> bool:
        """New if, against every position in X, it is farther than ``min_view_distance_m`` or sees the
        centroid from a direction more than ``min_view_angle_deg`` apart."""
        cos_min = math.cos(math.radians(self.config.min_view_angle_deg))
        d_new = position - entry.centroid
        for x in entry.positions:
            if np.linalg.norm(position - x) >= self.config.min_view_distance_m:
                continue
            d_old = x - entry.centroid
            cos = float(d_new @ d_old) / max(np.linalg.norm(d_new) * np.linalg.norm(d_old), 1e-12)
            if cos > cos_min:
                return False
        return True

    def _due(self, entry: ObjectEntry) -> bool:
        return len(entry.positions) % self.config.f_O == 0


class _MapIndex:
    """A k-d tree over the map's Gaussian means, built on first use and shared by one frame's detections."""

    def __init__(self, gmap):
        self._gmap, self._tree, self.means = gmap, None, None

    def nearest(self, points: np.ndarray, radius: float) -> np.ndarray:
        """(P,) int64 index of each point's nearest Gaussian within ``radius`` metres, -1 where none."""
        if self._tree is None:
            # no 3DGS map at all (the frontier_greedy baseline): every centroid comes from the points
            self.means = np.zeros((0, 3)) if self._gmap is None else self._gmap.means.numpy().astype(np.float64)
            if len(self.means) == 0:
                return np.full(len(points), -1, np.int64)
            self._tree = cKDTree(self.means)
        dist, idx = self._tree.query(points, distance_upper_bound=radius)
        return np.where(np.isfinite(dist), idx, -1).astype(np.int64)
