"""Pictures of samples and completions: every view lands in its own cell, in order, at its place."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from splatsearch.grids import MISSING_COLOR, labelled_grid, sample_grid


def _flat(color, size=32):
    return np.full((size, size, 3), color, np.uint8)


def test_sample_grid_puts_renders_over_targets_with_the_missing_pixels_in_magenta():
    mask = np.zeros((32, 32), bool)
    mask[:4] = True
    s = SimpleNamespace(renders=[_flat((10 * i, 0, 0)) for i in range(8)], masks=[mask] * 8,
                        targets=[_flat((0, 10 * i, 0)) for i in range(8)])
    short = SimpleNamespace(renders=s.renders[:3], masks=[mask] * 3, targets=s.targets[:3])
    g = sample_grid([s, short])
    assert g.shape == (4 * 32, 8 * 32, 3)
    assert (g[0, 5 * 32] == MISSING_COLOR).all() and (g[10, 5 * 32 + 3] == (50, 0, 0)).all()  # render row, view 5
    assert (g[32 + 10, 5 * 32 + 3] == (0, 50, 0)).all()  # target row, view 5
    assert (g[3 * 32 + 10, 3 * 32 + 3] == 0).all()  # the 3-view sample's row ends black


def _centre(img, color):
    ys, xs = np.nonzero((np.abs(img.astype(int) - color) < 8).all(axis=2))
    return ys.mean(), xs.mean(), len(ys)


def test_labelled_grid_keeps_each_tile_at_its_row_and_column():
    red, green, blue = (230, 20, 20), (20, 200, 20), (20, 20, 230)
    tiles = [[_flat(green), _flat((128, 128, 128)), _flat((128, 128, 128))],
             [_flat((128, 128, 128)), _flat((128, 128, 128)), _flat(red)],
             [_flat(blue), _flat((128, 128, 128)), _flat((128, 128, 128))]]
    g = labelled_grid(tiles, [["row a"], ["row b"], ["row c"]], [["view 0"], ["view 1", "10% missing"], ["view 2"]],
                      "a note under the grid")
    assert g.dtype == np.uint8 and g.ndim == 3 and g.shape[2] == 3
    (gy, gx, gn), (ry, rx, rn), (by, bx, bn) = (_centre(g, c) for c in (green, red, blue))
    assert min(gn, rn, bn) > 0.8 * gn > 1000  # each tile shown whole, at one size
    assert gy < ry < by and gx == bx < rx  # (0, 0) top left, (1, 2) right of it and lower, (2, 0) under it
    taller = labelled_grid(tiles + tiles, [["r"]] * 6, [["c"]] * 3)
    assert taller.shape[0] > g.shape[0] and taller.shape[1] < g.shape[1]  # more rows; shorter labels
