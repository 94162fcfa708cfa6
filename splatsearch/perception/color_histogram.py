"""A cheap global image descriptor: the no-weights stand-in for BLIP-2's image embedding (IV.A.2).

HSV colour histogram (16 x 4 x 4 bins) + gradient-orientation histograms (8 bins, weighted by
magnitude) on a 2 x 2 grid, each square-rooted (Hellinger) and the whole L2-normalised, so the cosine
of two descriptors is their dot product. It knows colour and coarse texture, not semantics.
"""

from __future__ import annotations

import cv2
import numpy as np

from .base import as_image_batch

_HSV_BINS = (16, 4, 4)
_ORIENT_BINS = 8
_GRID = 2


class ColorHistogramEncoder:
    dim = int(np.prod(_HSV_BINS)) + _ORIENT_BINS * _GRID * _GRID

    def encode(self, images: np.ndarray) -> np.ndarray:
        images = as_image_batch(images)
        return np.stack([self._one(im) for im in images]).astype(np.float32)

    def _one(self, rgb: np.ndarray) -> np.ndarray:
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        colour = cv2.calcHist([hsv], [0, 1, 2], None, list(_HSV_BINS), [0, 180, 0, 256, 0, 256]).ravel()
        colour /= max(colour.sum(), 1.0)
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
        mag, ang = cv2.cartToPolar(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
        bins = np.minimum((ang / (2 * np.pi) * _ORIENT_BINS).astype(int), _ORIENT_BINS - 1)
        h, w = gray.shape
        cells = []
        for i in range(_GRID):
            for j in range(_GRID):
                sl = (slice(i * h // _GRID, (i + 1) * h // _GRID), slice(j * w // _GRID, (j + 1) * w // _GRID))
                cells.append(np.bincount(bins[sl].ravel(), mag[sl].ravel(), _ORIENT_BINS))
        grad = np.concatenate(cells)
        grad /= max(grad.sum(), 1e-6)
        v = np.sqrt(np.concatenate([colour, grad]))
        return v / max(np.linalg.norm(v), 1e-12)
