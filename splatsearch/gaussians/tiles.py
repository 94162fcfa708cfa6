"""Tile binning: which projected Gaussians touch which 16x16 pixel tile, front to back.

Each (camera, Gaussian, tile) overlap of a Gaussian's screen box with a tile is one *intersection*;
intersections are sorted by the key ``tile * N + depth rank`` so that every tile's list is contiguous
and ordered near to far (the order of Kerbl et al.'s radix sort, done with ``torch.sort``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

TILE = 16  #: tile side in pixels


class Bins(NamedTuple):
    gaussian_ids: Tensor  # [M] int32 flat index c * N + n of each sorted intersection
    tile_offsets: Tensor  # [C * tiles_y * tiles_x + 1] int64: tile t's intersections are [off[t], off[t+1])
    tiles_x: int
    tiles_y: int


def tile_grid(width: int, height: int) -> tuple[int, int]:
    """(tiles_x, tiles_y) covering a width x height image."""
    return (width + TILE - 1) // TILE, (height + TILE - 1) // TILE


@torch.no_grad()
def bin_gaussians(means2d: Tensor, radii: Tensor, depths: Tensor, width: int, height: int) -> Bins:
    """Sort intersections of C x N screen boxes with the tile grid.

    means2d [C, N, 2] pixels, radii [C, N, 2] int (0 = culled), depths [C, N] metres.
    """
    C, N = depths.shape
    tx, ty = tile_grid(width, height)
    visible = (radii > 0).all(-1)  # [C, N]
    m = means2d.detach()
    r = radii.to(m.dtype)
    x0 = ((m[..., 0] - r[..., 0]) / TILE).floor().clamp(0, tx).long()
    x1 = ((m[..., 0] + r[..., 0]) / TILE).floor().add(1).clamp(0, tx).long()
    y0 = ((m[..., 1] - r[..., 1]) / TILE).floor().clamp(0, ty).long()
    y1 = ((m[..., 1] + r[..., 1]) / TILE).floor().add(1).clamp(0, ty).long()
    w, h = (x1 - x0) * visible, (y1 - y0) * visible  # [C, N]
    counts = (w * h).reshape(-1)  # [C * N]
    total = int(counts.sum())

    flat = torch.arange(C * N, device=depths.device)
    gid = torch.repeat_interleave(flat, counts)  # [M] flat Gaussian index
    start = torch.cumsum(counts, 0) - counts
    local = torch.arange(total, device=depths.device) - start[gid]  # position inside the Gaussian's rectangle
    gw = w.reshape(-1)[gid]
    tile_x = x0.reshape(-1)[gid] + local % gw.clamp_min(1)
    tile_y = y0.reshape(-1)[gid] + local // gw.clamp_min(1)
    cam = gid // N
    tile = (cam * ty + tile_y) * tx + tile_x  # [M] global tile index

    rank = torch.empty_like(depths, dtype=torch.long)  # depth rank of each Gaussian within its camera
    rank.scatter_(1, torch.argsort(depths, dim=1), torch.arange(N, device=depths.device).expand(C, N).contiguous())
    key = tile * N + rank.reshape(-1)[gid]
    order = torch.argsort(key)
    tile_sorted = tile[order]
    offsets = torch.searchsorted(tile_sorted, torch.arange(C * tx * ty + 1, device=depths.device))
    return Bins(gid[order].to(torch.int32), offsets, tx, ty)
