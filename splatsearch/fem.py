"""Feature Extraction Module (paper IV.E): the object score s_max and the match decision.

i* = argmax_i E(I^g, I_i) over an object's (completed) views, s_max = E(I^g, I_i*), and the object
matches the goal when s_max >= tau_m. E is any :class:`~splatsearch.perception.Matcher`.

Ours, beside the paper (``fem.on_object``): with a feature matcher, E may count only keypoints on the
object, inside its mask in each view and inside the goal object's mask in I^g, so that background
shared by the goal image and a rival's views is no evidence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .perception.base import Matcher
from .perception.config import FEMConfig


@dataclass
class ObjectScore:
    """s_max, the view i* that reached it, E(I^g, I_i) of every view, and s_max >= tau_m."""

    s_max: int
    best_view: int
    counts: list[int]
    match: bool


def object_score(goal: np.ndarray, views: np.ndarray, matcher: Matcher, config: FEMConfig | None = None,
                 view_masks: np.ndarray | None = None, goal_features=None) -> ObjectScore:
    """Score the views (N, H, W, 3) uint8 of one object against the goal image (H', W', 3) uint8.

    ``view_masks`` (N, H, W) bool: where each view shows the object (keypoints elsewhere are ignored);
    ``goal_features``: the goal's precomputed features (:func:`goal_features`), reused across objects."""
    cfg = config or FEMConfig()
    views = np.asarray(views)
    if views.ndim != 4 or len(views) == 0:
        raise ValueError(f"views must be (N >= 1, H, W, 3), got shape {views.shape}")
    if view_masks is not None and np.shape(view_masks) != views.shape[:3]:
        raise ValueError(f"view_masks {np.shape(view_masks)} must be (N, H, W) = {views.shape[:3]}")
    counts = _counts(goal, views, matcher, view_masks, goal_features)
    i_star = int(np.argmax(counts))
    return ObjectScore(counts[i_star], i_star, counts, counts[i_star] >= cfg.tau_m)


def goal_features(goal: np.ndarray, matcher: Matcher, mask: np.ndarray | None = None):
    """The goal image's features for a feature matcher (ASIFT where it is configured), inside ``mask``
    (H', W') bool when given; None for a matcher without features (Efficient LoFTR)."""
    if not hasattr(matcher, "features"):
        return None
    if hasattr(matcher, "goal_features"):
        return matcher.goal_features(goal, mask)
    return matcher.features(goal, "goal", mask)


def _counts(goal: np.ndarray, views: np.ndarray, matcher: Matcher, view_masks, fg) -> list[int]:
    """E(I^g, I_i) for every view; a matcher with ``features`` reuses the goal's features."""
    if not hasattr(matcher, "features"):
        if view_masks is not None:
            raise ValueError(f"{type(matcher).__name__} has no keypoint features: fem.on_object needs a "
                             "feature matcher (sift)")
        return [matcher.correspondences(goal, v) for v in views]
    fg = goal_features(goal, matcher) if fg is None else fg
    masks = [None] * len(views) if view_masks is None else view_masks
    return [matcher.correspondences_of(fg, matcher.features(v, f"view {i}", m))
            for i, (v, m) in enumerate(zip(views, masks))]


@dataclass
class Calibration:
    """tau_m chosen on scored pairs, with the ROC and the precision / recall at tau_m."""

    tau_m: int
    precision: float
    recall: float
    f1: float
    roc: list[tuple[int, float, float]]  # (threshold, false-positive rate, true-positive rate), thresholds rising


def calibrate_tau_m(positives, negatives) -> Calibration:
    """Pick tau_m ("determined through simulated experiments", IV.E) as the threshold of best F1 on
    s_max of positive pairs (goal vs the same instance) and negative pairs (goal vs another instance
    of its class). Ties go to the larger threshold (fewer false matches)."""
    pos, neg = np.asarray(positives, np.int64), np.asarray(negatives, np.int64)
    if len(pos) == 0 or len(neg) == 0:
        raise ValueError(f"need positive and negative pairs, got {len(pos)} and {len(neg)}")
    best, roc = None, []
    for t in np.unique(np.concatenate([pos, neg, [0]])):
        tp, fp = int((pos >= t).sum()), int((neg >= t).sum())
        precision, recall = (tp / (tp + fp) if tp + fp else 1.0), tp / len(pos)
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        roc.append((int(t), fp / len(neg), recall))
        if best is None or f1 >= best.f1:
            best = Calibration(int(t), precision, recall, f1, roc)
    return best
