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
