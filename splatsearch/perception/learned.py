"""SOIM with the learned segmenter (:mod:`.segnet`): detections and masks from pixels alone.

``detector: learned`` runs the network on a frame and cuts its class map into instances: the pixels of
one class, split where depth jumps (two chairs side by side are two objects when one stands in front),
connected components (a frame without depth is not split) with at least ``min_pixels`` pixels and a mean
class probability of at least ``min_score``. Each detection carries its mask, so ``segmenter: learned``
passes them through and fills only the masks another detector left empty (the largest component of the
detection's class in its box).
No ground truth is read: this is the default agent's perception.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..task import CLASSES, Observation
from .base import Detection, box_of_mask

#: The segmenter trained on the embedded training homes that ships with the package (its MODEL_CARD.md).
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "soim_embedded"


def depth_edges(depth: np.ndarray, rel_jump: float) -> np.ndarray:
    """Pixels (H, W) bool where depth changes by more than ``rel_jump`` of itself to a 4-neighbour,
    or where it is invalid (0)."""
    d = np.asarray(depth, np.float32)
    jump = np.zeros(d.shape, bool)
    dy = np.abs(np.diff(d, axis=0)) > rel_jump * np.minimum(d[1:], d[:-1]).clip(1e-3)
    dx = np.abs(np.diff(d, axis=1)) > rel_jump * np.minimum(d[:, 1:], d[:, :-1]).clip(1e-3)
    jump[1:] |= dy
    jump[:-1] |= dy
    jump[:, 1:] |= dx
    jump[:, :-1] |= dx
    return jump | (d <= 0)


def instances_of(probs: np.ndarray, depth: np.ndarray | None, classes: Sequence[str], wanted: Sequence[str],
                 min_pixels: int, min_score: float, rel_jump: float) -> list[Detection]:
    """Instances of the ``wanted`` classes in a class-probability map (C, H, W) (see the module docstring)."""
    label = probs.argmax(0)
    has_depth = depth is not None and bool((np.asarray(depth) > 0).any())
    cut = depth_edges(depth, rel_jump) if has_depth else np.zeros(label.shape, bool)
    out = []
    for name in wanted:
        c = classes.index(name)
        mask = label == c
        if mask.sum() < min_pixels:
            continue
        n, comp, stats, _ = cv2.connectedComponentsWithStats((mask & ~cut).astype(np.uint8), connectivity=8)
        for k in range(1, n):
            if stats[k, cv2.CC_STAT_AREA] < min_pixels:
                continue
            m = comp == k
            score = float(probs[c][m].mean())
            if score >= min_score:
                out.append(Detection(name, score, box_of_mask(m), m))
    return out


class LearnedSOIM:
    """Detector and segmenter from one :class:`~.segnet.SegNet`; the last frame's prediction is kept, so
    detecting and segmenting a frame runs the network once."""

    def __init__(self, path: str | Path | None = None, min_pixels: int = 200, min_score: float = 0.5,
                 depth_jump: float = 0.1):
        from .segnet import SegNet

        self.path = Path(path) if path else SHIPPED
        self.net = SegNet.from_pretrained(self.path)
        self.classes = list(self.net.cfg.classes)
        self.min_pixels, self.min_score, self.depth_jump = min_pixels, min_score, depth_jump
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (the frame itself, its probabilities)

    def probabilities(self, rgb: np.ndarray) -> np.ndarray:
        """Class probabilities (C, H, W) of a frame; the same frame again (equal pixels) costs nothing."""
        last = self._last
        if last is None or not (last[0] is rgb or (last[0].shape == rgb.shape and np.array_equal(last[0], rgb))):
            self._last = (rgb, self.net.probabilities(rgb))
        return self._last[1]

    def encode(self, images: np.ndarray) -> np.ndarray:
        """The value map's encoder ``soim_classes`` (an :class:`~.base.ImageEncoder`): each image's mean
        probability of every object class (background left out), L2-normalised. Its cosine with the goal
        image's is high where the frame shows the goal image's classes; on a frame SOIM has just seen it
        costs nothing."""
        from .base import as_image_batch

        e = np.stack([self.probabilities(im).reshape(len(self.classes), -1)[1:].mean(1)
                      for im in as_image_batch(images)])
        return (e / np.linalg.norm(e, axis=1, keepdims=True).clip(1e-12)).astype(np.float32)

    def detect(self, obs: Observation, classes: Sequence[str] | None = None) -> list[Detection]:
        wanted = list(CLASSES[1:] if classes is None else classes)
        unknown = set(wanted) - set(self.classes)
        if unknown:
            raise ValueError(f"unknown classes {sorted(unknown)}; the segmenter at {self.path} knows "
                             f"{self.classes[1:]}")
        return instances_of(self.probabilities(obs.rgb), obs.depth, self.classes, wanted, self.min_pixels,
                            self.min_score, self.depth_jump)

    def segment(self, obs: Observation, detections: list[Detection]) -> list[Detection]:
        out, label = [], None
        for d in detections:
            if d.mask is None:
                x0, y0, x1, y1 = d.box
                label = self.probabilities(obs.rgb).argmax(0) if label is None else label
                inside = np.zeros(label.shape, np.uint8)
                inside[y0:y1, x0:x1] = label[y0:y1, x0:x1] == self.classes.index(d.category)
                n, comp, stats, _ = cv2.connectedComponentsWithStats(inside, connectivity=8)
                if n < 2:
                    continue
                d = Detection(d.category, d.score, d.box, comp == 1 + int(stats[1:, cv2.CC_STAT_AREA].argmax()))
            out.append(d)
        return out
