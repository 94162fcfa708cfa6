"""The semantic value map with confidence (paper IV.A.2, following VLFM [11]).

Each frame's semantic score v_t = cos(e_t, e_g) is written into the free cells of the current field
of view, weighted by a confidence that falls off with the angle theta from the optical axis:
c = 0.25 + 0.75 cos^2(theta / (fov / 2) * pi / 2). Fusion per cell: new values whose confidence is
below ``min_confidence`` and below the stored one are dropped; otherwise
v = (c_old v_old + c_new v_new) / (c_old + c_new), c = (c_old^2 + c_new^2) / (c_old + c_new).
V(f) is the mean value within ``r_val`` of a frontier (the paper's normalised average).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .grid import MapGrid, disk_mask


@dataclass
class ValueMapConfig:
    r_val: float = 0.5  # metres around a frontier (VLFM: 0.5 m); the paper gives no number
    min_confidence: float = 0.35  # VLFM's fusion threshold


def fov_confidence(angles: np.ndarray, hfov_rad: float) -> np.ndarray:
    """VLFM's cos^2 confidence remapped from [0, 1] to [0.25, 1]; 0 outside the field of view."""
    x = np.clip(np.abs(angles) / (hfov_rad / 2.0), 0.0, None)
    c = np.cos(np.clip(x, 0, 1) * math.pi / 2.0) ** 2
    return np.where(x <= 1.0, 0.25 + 0.75 * c, 0.0)


def fuse(v_old, c_old, v_new, c_new, min_confidence: float):
    """The confidence-weighted fusion of VLFM (returns new value and confidence arrays)."""
    keep_old = (c_new < min_confidence) & (c_new < c_old)
    denom = np.maximum(c_old + c_new, 1e-12)
    v = np.where(keep_old, v_old, (c_old * v_old + c_new * v_new) / denom)
    c = np.where(keep_old, c_old, (c_old ** 2 + c_new ** 2) / denom)
    return v, c


class ValueMap:
    def __init__(self, grid: MapGrid, cfg: ValueMapConfig):
        self.grid, self.cfg = grid, cfg
        self.value = np.zeros((grid.size, grid.size), np.float64)
        self.confidence = np.zeros((grid.size, grid.size), np.float64)

    def update(self, score: float, fov_cells: np.ndarray, free: np.ndarray, camera_xz, yaw_forward_xz,
               hfov_rad: float) -> None:
        """Write semantic score ``score`` into the free cells of this frame's field of view."""
        cells = fov_cells & free
        rc = np.argwhere(cells)
        if len(rc) == 0:
            return
        xz = self.grid.to_world(rc) - np.asarray(camera_xz)[None, :]
        f = np.asarray(yaw_forward_xz, dtype=np.float64)
        f = f / max(np.linalg.norm(f), 1e-12)
        ang = np.arctan2(f[0] * xz[:, 1] - f[1] * xz[:, 0], xz @ f)
        c_new = fov_confidence(ang, hfov_rad)
        r, c = rc[:, 0], rc[:, 1]
        v, conf = fuse(self.value[r, c], self.confidence[r, c], np.full(len(rc), float(score)), c_new,
                       self.cfg.min_confidence)
        self.value[r, c], self.confidence[r, c] = v, conf

    def frontier_value(self, cell: tuple[int, int]) -> float:
        """V(f): mean value of the mapped cells within r_val of the frontier cell (0 if none)."""
        rad = int(math.ceil(self.cfg.r_val / self.grid.resolution))
        r0, c0 = cell
        disk = disk_mask(rad)
        sl = (slice(max(r0 - rad, 0), r0 + rad + 1), slice(max(c0 - rad, 0), c0 + rad + 1))
        d = disk[(sl[0].start - (r0 - rad)):(sl[0].start - (r0 - rad)) + self.value[sl].shape[0],
                 (sl[1].start - (c0 - rad)):(sl[1].start - (c0 - rad)) + self.value[sl].shape[1]]
        mapped = d & (self.confidence[sl] > 0)
        return float(self.value[sl][mapped].mean()) if mapped.any() else 0.0
