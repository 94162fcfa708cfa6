"""SIFT correspondences: the no-weights stand-in for Efficient LoFTR's E(a, b) (paper IV.E).

OpenCV SIFT keypoints, Lowe's ratio test, then the inliers of a RANSAC fundamental-matrix fit (a
general 3D scene, not a plane). On this CPU ~37 ms per 320x240 pair.

Options the recognition lab compares (``splatsearch perception recognition``):
- ``root``: RootSIFT descriptors (Arandjelovic & Zisserman 2012: L1-normalise, square root), so the
  ratio test compares Hellinger distances;
- ``affine_goal``: ASIFT (OpenCV's ``AffineFeature`` around SIFT, Morel & Yu 2009) on the goal image
  only, once per episode, which simulates the tilts of a viewpoint change on one side;
- masks: keypoints only where a mask is set (the object in the goal image and in the views), so
  correspondences on shared background do not count.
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


def _mask_u8(mask, shape: tuple[int, int], name: str):
    if mask is None:
        return None
    mask = np.asarray(mask, bool)
    if mask.shape != shape:
        raise ValueError(f"{name}: mask {mask.shape} does not match the image {shape}")
    return mask.astype(np.uint8) * 255


def root_sift(descriptors: np.ndarray) -> np.ndarray:
    """RootSIFT: sqrt of the L1-normalised SIFT descriptor (its L2 distance is the Hellinger kernel's)."""
    d = descriptors.astype(np.float32)
    return np.sqrt(d / np.maximum(d.sum(axis=1, keepdims=True), 1e-7))


class SiftMatcher:
    """E(a, b) = number of RANSAC inliers among ratio-test SIFT matches (0 when there are too few)."""

    def __init__(self, ratio: float = 0.75, ransac_px: float = 3.0, max_features: int = 0, root: bool = False,
                 affine_goal: bool = False):
        if not 0.0 < ratio < 1.0:
            raise ValueError(f"ratio must be in (0, 1), got {ratio}")
        self.ratio, self.ransac_px, self.root, self.affine_goal = ratio, ransac_px, root, affine_goal
        self._sift = cv2.SIFT_create(nfeatures=max_features)
        self._asift = cv2.AffineFeature_create(self._sift) if affine_goal else None
        self._bf = cv2.BFMatcher(cv2.NORM_L2)

    def features(self, image: np.ndarray, name: str = "image", mask: np.ndarray | None = None):
        """SIFT keypoints and descriptors (None when the image has no keypoints), only inside ``mask``
        (H, W) bool when given."""
        return self._detect(self._sift, image, name, mask)

    def goal_features(self, image: np.ndarray, mask: np.ndarray | None = None):
        """The goal image's features, computed once per episode: ASIFT when ``affine_goal``."""
        return self._detect(self._asift or self._sift, image, "goal", mask)

    def _detect(self, detector, image, name: str, mask):
        gray = _gray(image, name)
        kp, des = detector.detectAndCompute(gray, _mask_u8(mask, gray.shape, name))
        if des is not None and self.root:
            des = root_sift(des)
        return kp, des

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
