"""Frontiers: free cells bordering unknown ones, clustered, small clusters dropped (MGM, IV.A.2)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Frontier:
    cell: tuple[int, int]  # (row, col): the cluster's cell nearest its centroid
    size: int  # cells in the cluster


def detect_frontiers(free: np.ndarray, explored: np.ndarray, min_size: int = 5,
                     navigable: np.ndarray | None = None) -> list[Frontier]:
    """Frontier clusters on a top-down map.

    A frontier cell is free (and, if given, navigable) with an unexplored 4-neighbour; clusters are
    8-connected components of at least ``min_size`` cells.
    """
    if free.shape != explored.shape:
        raise ValueError(f"free {free.shape} and explored {explored.shape} differ")
    unknown = ~explored
    near_unknown = cv2.dilate(unknown.astype(np.uint8), np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)) > 0
    cells = free & near_unknown
    if navigable is not None:
        cells &= navigable
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(cells.astype(np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        size = int(stats[k, cv2.CC_STAT_AREA])
        if size < min_size:
            continue
        rc = np.argwhere(labels == k)
        cx, cy = centroids[k]  # (col, row)
        j = int(np.argmin((rc[:, 0] - cy) ** 2 + (rc[:, 1] - cx) ** 2))
        out.append(Frontier((int(rc[j, 0]), int(rc[j, 1])), size))
    return out
