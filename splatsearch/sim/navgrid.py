"""Navigability of an embedded home on a top-down grid, collisions and geodesic distances (FMM).

Cells are (row, col) = (z, x) at ``resolution`` metres from the footprint's corner. A cell is
navigable when the robot's cylinder (radius ``agent_radius``) centred there touches no box that
overlaps the robot's height band. Geodesic distance is the fast-marching arrival time of
scikit-fmm on the navigable cells (``inf`` when unreachable).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import skfmm

from .objects import Part


class NavGrid:
    """Top-down navigability: cells (row, col) = (z, x) of ``resolution`` metres from ``origin`` (world
    (x, z) of cell (0, 0)'s corner), with FMM geodesics. Built from a scene's parts
    (:meth:`from_parts`, the embedded homes) or from a navigable mask (habitat's ``get_topdown_view``)."""

    def __init__(self, navigable: np.ndarray, origin, resolution: float, occupied: np.ndarray | None = None):
        self.res = float(resolution)
        self.origin = np.asarray(origin, dtype=np.float64)
        self.navigable = np.asarray(navigable, bool)
        self.shape = self.navigable.shape
        self.occupied = ~self.navigable if occupied is None else np.asarray(occupied, bool)
        n, labels = cv2.connectedComponents(self.navigable.astype(np.uint8), connectivity=8)
        counts = np.bincount(labels.ravel())
        counts[0] = 0
        self.reachable = labels == int(np.argmax(counts)) if n > 1 else self.navigable
        self._fields: dict[bytes, np.ndarray] = {}

    @classmethod
    def from_parts(cls, parts: list[Part], bounds_lo, bounds_hi, agent_radius: float, agent_height: float,
                   resolution: float = 0.05) -> NavGrid:
        """Occupied: the cells under any part between the floor and the robot's height; navigable: the
        robot's disk around the cell centre touches no occupied cell centre."""
        res, origin = float(resolution), np.asarray(bounds_lo, dtype=np.float64)
        size = np.asarray(bounds_hi, dtype=np.float64) - origin
        shape = (int(math.ceil(size[1] / res)), int(math.ceil(size[0] / res)))
        occ = np.zeros(shape, np.uint8)
        centres_x = origin[0] + (np.arange(shape[1]) + 0.5) * res
        centres_z = origin[1] + (np.arange(shape[0]) + 0.5) * res
        for p in parts:
            if p.hi[1] <= 0.02 or p.lo[1] >= agent_height:  # floor, ceiling, things above the robot
                continue
            cols = np.nonzero((centres_x >= p.lo[0]) & (centres_x <= p.hi[0]))[0]
            rows = np.nonzero((centres_z >= p.lo[2]) & (centres_z <= p.hi[2]))[0]
            if len(cols) == 0 or len(rows) == 0:  # thinner than a cell: mark the cells it crosses
                cols = np.arange(*np.clip(_span(p.lo[0], p.hi[0], origin[0], res), 0, shape[1]))
                rows = np.arange(*np.clip(_span(p.lo[2], p.hi[2], origin[1], res), 0, shape[0]))
            occ[rows[:, None], cols[None, :]] = 1
        occ[[0, -1], :] = 1
        occ[:, [0, -1]] = 1
        clearance = cv2.distanceTransform((occ == 0).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return cls(clearance * res > agent_radius + 0.5 * res, origin, res, occ.astype(bool))

    # --- coordinates -------------------------------------------------------------------------
    def to_cell(self, xz) -> tuple[int, int]:
        xz = np.asarray(xz, dtype=np.float64)
        c, r = np.floor((xz - self.origin) / self.res).astype(int)
        return int(r), int(c)

    def to_world(self, rc) -> np.ndarray:
        r, c = rc
        return self.origin + (np.array([c, r], dtype=np.float64) + 0.5) * self.res

    def inside(self, r, c) -> bool:
        return 0 <= r < self.shape[0] and 0 <= c < self.shape[1]

    def is_navigable(self, xz) -> bool:
        r, c = self.to_cell(xz)
        return self.inside(r, c) and bool(self.navigable[r, c])

    def segment_free(self, a_xz, b_xz) -> bool:
        """Whether the robot can slide its centre from ``a`` to ``b`` without touching an obstacle."""
        a, b = np.asarray(a_xz, float), np.asarray(b_xz, float)
        n = max(2, int(np.linalg.norm(b - a) / (0.5 * self.res)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            if not self.is_navigable(a + t * (b - a)):
                return False
        return True

    # --- geodesics ---------------------------------------------------------------------------
    def distance_field(self, ends_xz: np.ndarray) -> np.ndarray:
        """FMM arrival distance (m) from the set of end points to every navigable cell (inf elsewhere)."""
        ends = np.atleast_2d(np.asarray(ends_xz, dtype=np.float64))
        key = np.round(ends, 4).tobytes()
        if key in self._fields:
            return self._fields[key]
        phi = np.ones(self.shape)
        hit = False
        for e in ends:
            r, c = self.to_cell(e)
            if self.inside(r, c) and self.navigable[r, c]:
                phi[r, c] = 0.0
                hit = True
        if not hit:
            field = np.full(self.shape, np.inf)
        else:
            masked = np.ma.MaskedArray(phi, mask=~self.navigable)
            d = skfmm.distance(masked, dx=self.res)
            field = np.where(np.ma.getmaskarray(d), np.inf, np.ma.getdata(d))
            field[~self.navigable] = np.inf
        if len(self._fields) > 64:
            self._fields.clear()
        self._fields[key] = field
        return field

    def geodesic_distance(self, a_xz, ends_xz) -> float:
        """Geodesic distance (m) from ``a`` to the nearest end point; ``inf`` if unreachable.

        Within two cells of an end point the straight line is used (the grid cannot resolve less).
        """
        ends = np.atleast_2d(np.asarray(ends_xz, dtype=np.float64))
        a = np.asarray(a_xz, dtype=np.float64)
        if not self.is_navigable(a):
            return math.inf
        near = np.linalg.norm(ends - a, axis=1)
        j = int(np.argmin(near))
        if near[j] < 2 * self.res and self.segment_free(a, ends[j]):
            return float(near[j])
        r, c = self.to_cell(a)
        d = float(self.distance_field(ends)[r, c])
        if not math.isfinite(d):
            return math.inf
        # the field runs between cell centres: add this point's offset in its cell, and never
        # report less than the straight line (a geodesic cannot be shorter)
        return max(d + float(np.linalg.norm(self.to_world((r, c)) - a)), float(near[j]))

    def random_reachable(self, rng: np.random.Generator) -> np.ndarray:
        cells = np.argwhere(self.reachable)
        r, c = cells[rng.integers(0, len(cells))]
        return self.to_world((r, c)) + rng.uniform(-0.5, 0.5, size=2) * self.res * 0.9


def _span(lo: float, hi: float, origin: float, res: float) -> tuple[int, int]:
    a = int(np.floor((lo - origin) / res))
    return a, max(a + 1, int(np.ceil((hi - origin) / res)))
