"""The perception protocols: Detector, Segmenter, ImageEncoder, Matcher, and the Detection they exchange.

The paper uses YOLOv7 boxes, MobileSAM masks (IV.B), a BLIP-2 image encoder (IV.A.2) and Efficient
LoFTR correspondences E(a, b) (IV.E). Each is a protocol here so a backend is chosen by config.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..task import Observation


@dataclass
class Detection:
    """One candidate object in a frame: class name, confidence, box (x0, y0, x1, y1) in pixels
    (exclusive end) and, once segmented, its mask (H, W) bool."""

    category: str
    score: float
    box: tuple[int, int, int, int]
    mask: np.ndarray | None = None


class Detector(Protocol):
    def detect(self, obs: Observation, classes: Sequence[str] | None = None) -> list[Detection]:
        """Candidate objects of ``classes`` (all known classes when None) in ``obs.rgb``."""


class Segmenter(Protocol):
    def segment(self, obs: Observation, detections: list[Detection]) -> list[Detection]:
        """The same detections with ``mask`` filled (a detection with no mask found is dropped)."""


class ImageEncoder(Protocol):
    """The value map's scorer: v_t is the dot product of a frame's embedding with the goal image's. An
    encoder may embed the goal image apart (``encode_goal``, read by :func:`encode_goal`)."""

    def encode(self, images: np.ndarray) -> np.ndarray:
        """Images (N, H, W, 3) uint8 -> embeddings (N, D) float32, L2-normalised (cosine = dot) except where
        the encoder says otherwise (``soim_context``'s frames: probabilities)."""


def encode_goal(encoder: ImageEncoder, images: np.ndarray) -> np.ndarray:
    """The goal images' embeddings: the encoder's ``encode_goal`` where it has one, else its ``encode``."""
    return getattr(encoder, "encode_goal", encoder.encode)(images)


class Matcher(Protocol):
    def correspondences(self, a: np.ndarray, b: np.ndarray) -> int:
        """E(a, b) of IV.E: the number of geometrically verified correspondences of two RGB uint8 images."""


def box_of_mask(mask: np.ndarray) -> tuple[int, int, int, int]:
    """Tight (x0, y0, x1, y1) box of a non-empty bool mask, exclusive end."""
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def dilate_mask(mask: np.ndarray, px: int) -> np.ndarray:
    """A bool mask (H, W) grown by ``px`` pixels (a square (2 px + 1) kernel); ``px`` 0 returns it as bool."""
    import cv2

    mask = np.asarray(mask, bool)
    if px <= 0:
        return mask
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)).astype(bool)


def as_image_batch(images) -> np.ndarray:
    """(H, W, 3) or (N, H, W, 3) RGB uint8 -> (N, H, W, 3), or a ValueError naming what came instead."""
    images = np.asarray(images)
    if images.ndim == 3:
        images = images[None]
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"expected RGB uint8 images (N, H, W, 3), got {images.dtype} {images.shape}")
    return images


def nms_detections(names: list[str], scores: np.ndarray, xywh: np.ndarray, width: int, height: int,
                   threshold: float, iou: float) -> list[Detection]:
    """Per-class non-maximum suppression of candidate boxes (``xywh`` (N, 4) pixels, ``scores`` (N,),
    ``names`` (N,) their classes) into Detections clipped to the image."""
    import cv2

    out = []
    names = np.asarray(names)
    for name in np.unique(names[scores >= threshold]):
        sel = np.nonzero((names == name) & (scores >= threshold))[0]
        boxes = [[float(v) for v in xywh[i]] for i in sel]
        for k in np.asarray(cv2.dnn.NMSBoxes(boxes, scores[sel].astype(float).tolist(), threshold, iou)).ravel():
            bx, by, bw, bh = boxes[k]
            x0, y0 = int(np.clip(bx, 0, width - 1)), int(np.clip(by, 0, height - 1))
            x1, y1 = int(np.clip(np.ceil(bx + bw), x0 + 1, width)), int(np.clip(np.ceil(by + bh), y0 + 1, height))
            out.append(Detection(str(name), float(scores[sel[k]]), (x0, y0, x1, y1)))
    return out
