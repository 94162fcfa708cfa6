"""Pictures of harvested samples: per sample a row of renders (missing pixels in magenta) and a row
of targets."""

from __future__ import annotations

import numpy as np

MISSING_COLOR = np.array([255, 0, 255], np.uint8)


def masked_view(render: np.ndarray, mask: np.ndarray) -> np.ndarray:
    out = render.copy()
    out[mask] = MISSING_COLOR
    return out


def sample_grid(samples: list, rows: tuple[str, ...] = ("render", "target")) -> np.ndarray:
    """uint8 image: for each sample, one row per entry of ``rows`` ("render" shows the mask)."""
    lines = []
    for s in samples:
        for what in rows:
            views = [masked_view(r, m) for r, m in zip(s.renders, s.masks)] if what == "render" else list(s.targets)
            lines.append(np.concatenate(views, axis=1))
    width = max(line.shape[1] for line in lines)
    lines = [np.pad(line, ((0, 0), (0, width - line.shape[1]), (0, 0))) for line in lines]
    return np.concatenate(lines, axis=0)
