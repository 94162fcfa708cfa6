"""Top-down occupancy from depth and pose: explored / free / occupied cells (MGM, IV.A.2).

Depth pixels are back-projected (``geometry.backproject``); points within the obstacle height band
mark occupied cells; the field of view swept up to each image column's nearest hit (or the range
cap) is explored. Free = explored and not occupied.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .. import geometry
from .grid import MapGrid


@dataclass
class OccupancyConfig:
    extent_m: float = 30.0  # map side, centred on the start (homes here are <= 12 m; HM3D needs ~48 m)
    resolution: float = 0.05  # metres per cell (SemExp, Mod-IIN)
    obstacle_min_height: float = 0.1  # metres above the floor: lower points are floor
    obstacle_max_height: float = 0.88  # the robot's height: higher points do not block it
    max_range: float = 5.0  # metres of depth used for mapping (habitat's depth sensor: 5 m)
    pixel_stride: int = 2  # subsample depth pixels


class OccupancyMap:
    def __init__(self, cfg: OccupancyConfig, start_xz):
        self.cfg = cfg
        self.grid = MapGrid.centred(start_xz, cfg.extent_m, cfg.resolution)
        n = self.grid.size
        self.explored = np.zeros((n, n), bool)
        self.occupied = np.zeros((n, n), bool)
        self.last_fov = np.zeros((n, n), bool)  # cells seen in the latest frame (value map input)

    @property
    def free(self) -> np.ndarray:
        return self.explored & ~self.occupied

    def update(self, depth: np.ndarray, K: np.ndarray, pose_c2w: np.ndarray, floor_y: float = 0.0) -> None:
        """Integrate one depth frame (metres, 0 = invalid) seen from ``pose_c2w``; obstacle heights are
        measured from ``floor_y`` (the agent's: its camera's height minus ``camera_height_m``)."""
        if depth.ndim != 2:
            raise ValueError(f"depth must be (H, W), got {depth.shape}")
        s = self.cfg.pixel_stride
        d = np.nan_to_num(depth[::s, ::s].astype(np.float64), nan=0.0, posinf=0.0)
        Ks = K.copy()
        Ks[:2] /= s
        valid = (d > 0) & (d <= self.cfg.max_range)
        pts = geometry.backproject(np.where(valid, d, 0.0), Ks, pose_c2w)  # (h, w, 3)
        height = pts[..., 1] - floor_y
        obstacle = valid & (height > self.cfg.obstacle_min_height) & (height < self.cfg.obstacle_max_height)
        rc = self.grid.to_cells(pts[obstacle][:, [0, 2]])
        rc = rc[self.grid.inside(rc)]
        self.occupied[rc[:, 0], rc[:, 1]] = True
        self.last_fov = self._fov_polygon(d, valid, obstacle, Ks, pose_c2w)
        self.explored |= self.last_fov

    def _fov_polygon(self, d, valid, obstacle, Ks, pose_c2w) -> np.ndarray:
        """Cells swept by the camera's rays: per column, up to the nearest obstacle or the range cap."""
        h, w = d.shape
        col_reach = np.where(obstacle.any(axis=0), np.where(obstacle, d, np.inf).min(axis=0),
                             np.where(valid, d, 0.0).max(axis=0))
        col_reach = np.minimum(np.where(col_reach > 0, col_reach, 0.0), self.cfg.max_range)
        u = np.arange(w) + 0.5
        x_c = (u - Ks[0, 2]) / Ks[0, 0] * col_reach
        pc = np.stack([x_c, np.zeros(w), col_reach], axis=1)
        # rays are horizontal in the camera's yaw frame: drop pitch by using the yaw-only rotation
        fwd = pose_c2w[:3, 2].copy()
        fwd[1] = 0.0
        fwd /= max(np.linalg.norm(fwd), 1e-9)
        right = np.cross(fwd, [0.0, 1.0, 0.0])
        world = pose_c2w[:3, 3][None, :] + pc[:, :1] * right[None, :] + pc[:, 2:3] * fwd[None, :]
        poly = np.concatenate([pose_c2w[:3, 3][None, [0, 2]], world[:, [0, 2]]], axis=0)
        rc = self.grid.to_cells(poly)
        mask = np.zeros((self.grid.size, self.grid.size), np.uint8)
        cv2.fillPoly(mask, [rc[:, ::-1].astype(np.int32).reshape(-1, 1, 2)], 1)
        return mask.astype(bool)
