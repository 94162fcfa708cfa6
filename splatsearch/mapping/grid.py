"""A square top-down grid in the world frame: cells (row, col) = (z, x), ``resolution`` metres each."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def disk_mask(radius: int) -> np.ndarray:
    """bool (2 r + 1, 2 r + 1): the cells within ``radius`` cells of the centre (row, col offsets + r)."""
    rr, cc = np.ogrid[-radius:radius + 1, -radius:radius + 1]
    return rr ** 2 + cc ** 2 <= radius ** 2


@dataclass(frozen=True)
class MapGrid:
    origin: tuple[float, float]  # world (x, z) of cell (0, 0)'s corner
    resolution: float  # metres per cell
    size: int  # cells per side

    @classmethod
    def centred(cls, centre_xz, extent_m: float, resolution: float) -> MapGrid:
        """A grid of ``extent_m`` metres per side centred on ``centre_xz`` (the robot's start)."""
        n = int(np.ceil(extent_m / resolution))
        c = np.asarray(centre_xz, dtype=np.float64)
        return cls((float(c[0] - n * resolution / 2), float(c[1] - n * resolution / 2)), resolution, n)

    def to_cells(self, xz: np.ndarray) -> np.ndarray:
        """World (..., 2) x/z -> integer (..., 2) row/col (may lie outside the grid)."""
        xz = np.asarray(xz, dtype=np.float64)
        c = np.floor((xz[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        r = np.floor((xz[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([r, c], axis=-1)

    def to_world(self, rc: np.ndarray) -> np.ndarray:
        """Cell centres (..., 2) row/col -> world (..., 2) x/z."""
        rc = np.asarray(rc, dtype=np.float64)
        return np.stack([self.origin[0] + (rc[..., 1] + 0.5) * self.resolution,
                         self.origin[1] + (rc[..., 0] + 0.5) * self.resolution], axis=-1)

    def inside(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.size) & (rc[..., 1] >= 0) & (rc[..., 1] < self.size)
