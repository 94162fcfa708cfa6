"""Tile binning: which projected Gaussians touch which 16x16 pixel tile, front to back.

Input is P visible (camera, Gaussian) pairs. Each overlap of a pair's screen box with a tile of its
camera is one *intersection*; intersections are sorted by the key ``tile * P + depth rank`` so that
every tile's list is contiguous and ordered near to far (the order of Kerbl et al.'s radix sort, done
with ``torch.sort``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

TILE = 16  #: tile side in pixels


class Bins(NamedTuple):
    pair_ids: Tensor  # [M] int32 pair index of each sorted intersection
    tile_offsets: Tensor  # [C * tiles_y * tiles_x + 1] int64: tile t's intersections are [off[t], off[t+1])
    tiles_x: int
    tiles_y: int


def tile_grid(width: int, height: int) -> tuple[int, int]:
    """(tiles_x, tiles_y) covering a width x height image.

    Args:
        width: image width, pixels.
        height: image height, pixels.

    Returns:
        The number of :data:`TILE` x :data:`TILE` tiles per row and per column.
    """
    return (width + TILE - 1) // TILE, (height + TILE - 1) // TILE


@torch.no_grad()
def bin_gaussians(means2d: Tensor, radii: Tensor, depths: Tensor, cams: Tensor, n_cams: int,
                  width: int, height: int) -> Bins:
    """Sort the intersections of P screen boxes with the tile grids of ``n_cams`` cameras.

    Args:
        means2d: [P, 2] float screen-space means of the pairs, pixels (detached here).
        radii: [P, 2] int half-widths (x, y) of the screen boxes, pixels (> 0).
        depths: [P] float camera z of each pair, metres (sets the front-to-back order).
        cams: [P] int camera index of each pair, in [0, n_cams).
        n_cams: number of cameras C.
        width: image width, pixels.
        height: image height, pixels.

    Returns:
        :class:`Bins`: pair_ids [M] int32 pair index of each sorted intersection, tile_offsets
        [C * tiles_y * tiles_x + 1] int64 (tile t's intersections are [off[t], off[t+1])), tiles_x, tiles_y.
    """
    P = depths.shape[0]
    tx, ty = tile_grid(width, height)
    m, r = means2d.detach(), radii.to(means2d.dtype)
    x0 = ((m[:, 0] - r[:, 0]) / TILE).floor().clamp(0, tx).long()
    x1 = ((m[:, 0] + r[:, 0]) / TILE).floor().add(1).clamp(0, tx).long()
    y0 = ((m[:, 1] - r[:, 1]) / TILE).floor().clamp(0, ty).long()
    y1 = ((m[:, 1] + r[:, 1]) / TILE).floor().add(1).clamp(0, ty).long()
    w = x1 - x0
    counts = w * (y1 - y0)  # [P] tiles touched by each pair

    pid = torch.repeat_interleave(torch.arange(P, device=depths.device), counts)  # [M]
    start = torch.cumsum(counts, 0) - counts
    local = torch.arange(pid.shape[0], device=depths.device) - start[pid]  # position inside the pair's rectangle
    w_p = w[pid].clamp_min(1)
    tile = (cams.long()[pid] * ty + y0[pid] + local // w_p) * tx + x0[pid] + local % w_p  # [M] global tile index

    rank = torch.empty(P, dtype=torch.long, device=depths.device)
    rank[torch.argsort(depths.detach())] = torch.arange(P, device=depths.device)
    order = torch.argsort(tile * P + rank[pid])
    offsets = torch.searchsorted(tile[order], torch.arange(n_cams * tx * ty + 1, device=depths.device))
    return Bins(pid[order].to(torch.int32), offsets, tx, ty)
