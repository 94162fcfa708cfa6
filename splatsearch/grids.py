"""Pictures of samples and completions: a grid of same-size views, drawn by diffusers' ``make_image_grid``
(harvested samples: a row of renders, missing pixels in magenta, and a row of targets) or by matplotlib
(labelled: a header per column, a label per row and a note)."""

from __future__ import annotations

import textwrap

import numpy as np

MISSING_COLOR = np.array([255, 0, 255], np.uint8)
TILE_INCHES = 1.2  # each view's side in a labelled grid (at DPI: 120 px)
DPI = 100


def masked_view(render: np.ndarray, mask: np.ndarray) -> np.ndarray:
    out = render.copy()
    out[mask] = MISSING_COLOR
    return out


def sample_grid(samples: list, rows: tuple[str, ...] = ("render", "target")) -> np.ndarray:
    """uint8 image: for each sample, one row per entry of ``rows`` ("render" shows the mask); samples of
    fewer views leave their row's end black."""
    from diffusers.utils import make_image_grid
    from PIL import Image

    views = max(len(s.targets) for s in samples)
    blank = np.zeros_like(samples[0].targets[0])
    tiles = []
    for s in samples:
        for what in rows:
            line = [masked_view(r, m) for r, m in zip(s.renders, s.masks)] if what == "render" else list(s.targets)
            tiles += line + [blank] * (views - len(line))
    grid = make_image_grid([Image.fromarray(t) for t in tiles], rows=len(tiles) // views, cols=views)
    return np.asarray(grid)


def labelled_grid(tiles: list[list[np.ndarray]], row_labels: list[list[str]], col_labels: list[list[str]],
                  note: str = "") -> np.ndarray:
    """``tiles[r][c]`` (RGB images) as a matplotlib figure: each column's header lines above it, each row's
    label lines on its left and ``note`` wrapped underneath; uint8 RGB."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_rows, n_cols = len(tiles), len(tiles[0])
    label_w = 0.09 * max(len(s) for lines in row_labels for s in lines) + 0.2
    head_h = 0.15 * max(map(len, col_labels)) + 0.1
    note_lines = textwrap.wrap(note, max(20, int((label_w + n_cols * TILE_INCHES) * 15))) if note else []
    note_h = 0.17 * len(note_lines) + (0.1 if note_lines else 0)
    width, height = label_w + n_cols * TILE_INCHES, head_h + n_rows * TILE_INCHES + note_h
    fig = Figure(figsize=(width, height), dpi=DPI, facecolor="white")
    for r, row in enumerate(tiles):
        for c, tile in enumerate(row):
            ax = fig.add_axes(((label_w + c * TILE_INCHES) / width, (note_h + (n_rows - 1 - r) * TILE_INCHES) / height,
                               0.97 * TILE_INCHES / width, 0.97 * TILE_INCHES / height))
            ax.imshow(tile, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title("\n".join(col_labels[c]), fontsize=7, pad=2)
            if c == 0:
                ax.set_ylabel("\n".join(row_labels[r]), fontsize=7, rotation=0, ha="right", va="center",
                              labelpad=4)
    if note_lines:
        fig.text(0.01, (note_h - 0.05) / height, "\n".join(note_lines), fontsize=6.5, va="top")
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
