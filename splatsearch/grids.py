"""Pictures of harvested samples: per sample a row of renders (missing pixels in magenta) and a row
of targets."""

from __future__ import annotations

import cv2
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


FONT = cv2.FONT_HERSHEY_SIMPLEX
MIN_TILE = 96  # tiles are enlarged (nearest neighbour) to at least this width, so labels fit under them


def text_block(lines: list[str], width: int, height: int, scale: float = 0.4, align: str = "left") -> np.ndarray:
    """A white ``height`` x ``width`` RGB image with ``lines`` of black text, top to bottom."""
    out = np.full((height, width, 3), 255, np.uint8)
    step = int(22 * scale) + 4
    for i, line in enumerate(lines):
        (w, _), _ = cv2.getTextSize(line, FONT, scale, 1)
        x = max(2, (width - w) // 2) if align == "center" else 3
        cv2.putText(out, line, (x, step * (i + 1)), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def labelled_grid(tiles: list[list[np.ndarray]], row_labels: list[list[str]], col_labels: list[list[str]],
                  note: str = "") -> np.ndarray:
    """``tiles[r][c]`` (same-size RGB images) as a grid with a label column (lines per row), a header
    (lines per column) and a ``note`` line at the bottom."""
    h, w = tiles[0][0].shape[:2]
    k = max(1, -(-MIN_TILE // w))
    big = [[cv2.resize(t, (w * k, h * k), interpolation=cv2.INTER_NEAREST) for t in row] for row in tiles]
    h, w = h * k, w * k
    line_h = 13
    label_w = 12 + 7 * max(len(s) for lines in row_labels for s in lines)
    head = np.concatenate([text_block([], label_w, line_h * max(map(len, col_labels)) + 6)]
                          + [text_block(c, w, line_h * max(map(len, col_labels)) + 6, 0.38, "center")
                             for c in col_labels], axis=1)
    rows = [np.concatenate([text_block(lab, label_w, h)] + list(row), axis=1) for lab, row in zip(row_labels, big)]
    parts = [head, *rows]
    if note:
        lines = wrap(note, head.shape[1] - 6, 0.38)
        parts.append(text_block(lines, head.shape[1], line_h * len(lines) + 8, 0.38))
    return np.concatenate(parts, axis=0)


def wrap(text: str, width: int, scale: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` pixels."""
    lines = [""]
    for word in text.split():
        trial = f"{lines[-1]} {word}".strip()
        if lines[-1] and cv2.getTextSize(trial, FONT, scale, 1)[0][0] > width:
            lines.append(word)
        else:
            lines[-1] = trial
    return lines
