"""Feature Extraction Module (paper IV.E): the object score s_max and the match decision.

i* = argmax_i E(I^g, I_i) over an object's (completed) views, s_max = E(I^g, I_i*), and the object
matches the goal when s_max >= tau_m. E is any :class:`~splatsearch.perception.Matcher`.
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


def object_score(goal: np.ndarray, views: np.ndarray, matcher: Matcher, config: FEMConfig | None = None) -> ObjectScore:
    """Score the views (N, H, W, 3) uint8 of one object against the goal image (H', W', 3) uint8."""
    cfg = config or FEMConfig()
    views = np.asarray(views)
    if views.ndim != 4 or len(views) == 0:
        raise ValueError(f"views must be (N >= 1, H, W, 3), got shape {views.shape}")
    counts = _counts(goal, views, matcher)
    i_star = int(np.argmax(counts))
    return ObjectScore(counts[i_star], i_star, counts, counts[i_star] >= cfg.tau_m)


def _counts(goal: np.ndarray, views: np.ndarray, matcher: Matcher) -> list[int]:
    """E(I^g, I_i) for every view; a matcher with ``features`` reuses the goal's features."""
    if hasattr(matcher, "features"):
        fg = matcher.features(goal, "goal")
        return [matcher.correspondences_of(fg, matcher.features(v, f"view {i}")) for i, v in enumerate(views)]
    return [matcher.correspondences(goal, v) for v in views]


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
