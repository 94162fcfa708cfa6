"""SIFT correspondences: the no-weights stand-in for Efficient LoFTR's E(a, b) (paper IV.E).

OpenCV SIFT keypoints, Lowe's ratio test, then the inliers of a RANSAC fundamental-matrix fit (a
general 3D scene, not a plane). On this CPU ~37 ms per 320x240 pair (notes/perception-backends.md).
"""

from __future__ import annotations

import cv2
import numpy as np

#: Fewer putative matches are no evidence: a fundamental matrix fits 7-8 arbitrary matches exactly.
_MIN_MATCHES = 12


def _gray(image: np.ndarray, name: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"{name}: expected an RGB uint8 image (H, W, 3), got {image.dtype} {image.shape}")
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


class SiftMatcher:
    """E(a, b) = number of RANSAC inliers among ratio-test SIFT matches (0 when there are too few)."""

    def __init__(self, ratio: float = 0.75, ransac_px: float = 3.0, max_features: int = 0):
        if not 0.0 < ratio < 1.0:
            raise ValueError(f"ratio must be in (0, 1), got {ratio}")
        self.ratio, self.ransac_px = ratio, ransac_px
        self._sift = cv2.SIFT_create(nfeatures=max_features)
        self._bf = cv2.BFMatcher(cv2.NORM_L2)

    def features(self, image: np.ndarray, name: str = "image"):
        """SIFT keypoints and descriptors (None when the image has no keypoints)."""
        return self._sift.detectAndCompute(_gray(image, name), None)

    def correspondences(self, a: np.ndarray, b: np.ndarray) -> int:
        return self.correspondences_of(self.features(a, "a"), self.features(b, "b"))

    def correspondences_of(self, fa, fb) -> int:
        """E from precomputed :meth:`features` (the FEM reuses the goal image's features)."""
        (ka, da), (kb, db) = fa, fb
        if da is None or db is None or len(ka) < 2 or len(kb) < 2:
            return 0
        pairs = self._bf.knnMatch(da, db, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.ratio * p[1].distance]
        best: dict[int, cv2.DMatch] = {}  # one match per keypoint of b: many-to-one matches are not evidence
        for m in good:
            if m.trainIdx not in best or m.distance < best[m.trainIdx].distance:
                best[m.trainIdx] = m
        good = list(best.values())
        if len(good) < _MIN_MATCHES:
            return 0
        pa = np.float32([ka[m.queryIdx].pt for m in good])
        pb = np.float32([kb[m.trainIdx].pt for m in good])
        F, inliers = cv2.findFundamentalMat(pa, pb, cv2.FM_RANSAC, self.ransac_px, 0.999)
        # without a model OpenCV leaves the mask uninitialised: no fit, no correspondences
        return 0 if F is None or inliers is None else int(np.count_nonzero(inliers))
