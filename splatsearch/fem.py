"""Feature Extraction Module (paper IV.E): the object score s_max and the match decision.

i* = argmax_i E(I^g, I_i) over an object's (completed) views, s_max = E(I^g, I_i*), and the object
matches the goal when s_max >= tau_m. E is any :class:`~splatsearch.perception.Matcher`.

Ours, beside the paper:
- ``fem.on_object``: with a feature matcher, E may count only keypoints on the object, inside its mask
  in each view and inside the goal object's mask in I^g, so that background shared by the goal image and
  a rival's views is no evidence;
- ``fem.appearance_min``: a view's E counts only if the object's colour in it looks like the goal
  object's: the Bhattacharyya coefficient of their hue-saturation histograms (:func:`object_appearance`,
  inside the object's mask in the view and the goal object's mask in I^g) is at least ``appearance_min``.
  E stays the number of correspondences; the gate sets it to 0 for a view of another-looking object;
- ``fem.appearance_view0``: renders shift an object's colour (the map's fill, blended keyframes), the
  robot's frame does not; when view 0, the robot's frame of the object, passes the gate, every view is
  matched.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .perception.base import Matcher


@dataclass
class FEMConfig:
    """Object score s_max and match threshold tau_m (IV.E)."""

    tau_m: int = 7  # ours, from `splatsearch perception calibrate` (SIFT, val 0:4); the paper gives no number
    on_object: bool = False  # ours: count only keypoints on the object, in the goal image and in the views
    goal_mask_dilate_px: int = 4  # the goal object's detected mask, dilated, bounds the goal keypoints
    # FEM's view 0 of an NVSM call: "frame" the whole robot frame in which the object was seen largest (the
    # paper's I_0, "the robot view in which the candidate object is detected"); "crop" NVSM's square crop of
    # it, which exists for VCICN's square input
    view0: str = "frame"
    # ours: a view's E counts only if the object's hue-saturation histogram there and the goal object's have
    # a Bhattacharyya coefficient >= this (fem.object_appearance); 0 = off, the paper's FEM
    appearance_min: float = 0.0
    # ours: when view 0 (the robot's own frame of the object) passes the gate, every view of the NVSM call
    # is matched, whatever the colour of its render; the others are gated one by one
    appearance_view0: bool = False


@dataclass
class ObjectScore:
    """s_max, the view i* that reached it, E(I^g, I_i) of every view, and s_max >= tau_m."""

    s_max: int
    best_view: int
    counts: list[int]  # E of each view, 0 where the appearance gate rejected it
    match: bool
    appearance: list[float] | None = None  # each view's appearance similarity to the goal object, if gated


#: hue x saturation bins of :func:`object_appearance` (value is left out: it changes with shading)
APPEARANCE_BINS = (18, 8)


def object_appearance(image: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """The object's colour inside ``mask`` (H, W) bool (the whole image when None): the square root of its
    normalised hue-saturation histogram, a unit vector, so that the dot product of two is their
    Bhattacharyya coefficient (1 = the same colour distribution, 0 = disjoint).

    Args:
        image: [H, W, 3] uint8 RGB image.
        mask: [H, W] bool, where the object is; None for the whole image.

    Returns:
        [18 * 8] float32 (:data:`APPEARANCE_BINS`) unit vector; all zeros for an empty mask.

    Raises:
        ValueError: not an RGB uint8 image, or a mask of another size.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"object_appearance: expected an RGB uint8 image (H, W, 3), got {image.dtype} {image.shape}")
    m = None
    if mask is not None:
        if np.shape(mask) != image.shape[:2]:
            raise ValueError(f"object_appearance: mask {np.shape(mask)} does not match the image {image.shape[:2]}")
        m = np.asarray(mask, bool).astype(np.uint8)
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    h = cv2.calcHist([hsv], [0, 1], m, list(APPEARANCE_BINS), [0, 180, 0, 256]).ravel()
    total = h.sum()
    return np.sqrt(h / total) if total > 0 else h


def object_score(goal: np.ndarray, views, matcher: Matcher, config: FEMConfig | None = None,
                 view_masks=None, goal_features=None, goal_appearance: np.ndarray | None = None) -> ObjectScore:
    """Score the views of one object, (N, H, W, 3) uint8 or a list of N (H_i, W_i, 3) uint8 (NVSM's renders
    beside the whole robot frame, ``fem.view0``), against the goal image (H', W', 3) uint8.

    ``view_masks`` (N, H, W) bool, or a list: where each view shows the object; keypoints elsewhere are ignored when
    ``fem.on_object``, and the appearance gate (``fem.appearance_min`` > 0) reads the object's colour
    there. ``goal_features``: the goal's precomputed features (:func:`goal_features`), reused across
    objects; ``goal_appearance``: :func:`object_appearance` of the goal object (default: all of I^g).

    Args:
        goal: [H', W', 3] uint8 goal image I^g.
        views: [N, H, W, 3] uint8, or N arrays [H_i, W_i, 3] uint8.
        matcher: E (:class:`~splatsearch.perception.Matcher`).
        config: the FEM config (default :class:`~splatsearch.perception.config.FEMConfig`).
        view_masks: [N, H, W] bool, or N arrays [H_i, W_i] bool; needed by ``fem.on_object`` and the gate.
        goal_features: the goal's features from :func:`goal_features`, or None to compute them.
        goal_appearance: [18 * 8] float goal appearance, or None.

    Returns:
        :class:`ObjectScore`: s_max, i*, E of each view, the match decision and, if gated, the similarities.

    Raises:
        ValueError: no views, views or masks of the wrong shape, or masks needed but missing.
    """
    cfg = config or FEMConfig()
    views = [np.asarray(v) for v in views]
    if not views or any(v.ndim != 3 or v.shape[2] != 3 for v in views):
        raise ValueError(f"views must be N >= 1 images (H, W, 3), got shapes {[v.shape for v in views]}")
    if view_masks is not None and (len(view_masks) != len(views) or
                                   any(np.shape(m) != v.shape[:2] for m, v in zip(view_masks, views))):
        raise ValueError(f"view_masks {[np.shape(m) for m in view_masks]} must be one (H, W) per view: "
                         f"{[v.shape[:2] for v in views]}")
    gated = cfg.appearance_min > 0
    if (cfg.on_object or gated) and view_masks is None:
        raise ValueError("fem.on_object and fem.appearance_min need view_masks: where each view shows the object")
    similarity, keep = None, list(range(len(views)))
    if gated:  # the colour test is cheap: match only the views that pass it
        ga = object_appearance(goal) if goal_appearance is None else goal_appearance
        similarity = [float(ga @ object_appearance(v, m)) for v, m in zip(views, view_masks)]
        keep = gated_views(similarity, cfg)
    counts = [0] * len(views)
    kept = _counts(goal, [views[i] for i in keep], matcher,
                   [view_masks[i] for i in keep] if cfg.on_object else None, goal_features)
    for i, c in zip(keep, kept):
        counts[i] = c
    i_star = int(np.argmax(counts))
    return ObjectScore(counts[i_star], i_star, counts, counts[i_star] >= cfg.tau_m, similarity)


def gated_views(similarity: list[float], config: FEMConfig) -> list[int]:
    """The views that pass the appearance gate, given each view's similarity to the goal object: those at
    ``appearance_min`` or above, or all of them when view 0 passes and ``appearance_view0``.

    Args:
        similarity: N appearance similarities (Bhattacharyya coefficients), view 0 first.
        config: the FEM config (``appearance_min``, ``appearance_view0``).

    Returns:
        The indices of the views that pass, ascending.
    """
    if config.appearance_view0 and similarity and similarity[0] >= config.appearance_min:
        return list(range(len(similarity)))
    return [i for i, a in enumerate(similarity) if a >= config.appearance_min]


def goal_features(goal: np.ndarray, matcher: Matcher, mask: np.ndarray | None = None):
    """The goal image's features for a feature matcher (ASIFT where it is configured), inside ``mask``
    (H', W') bool when given; None for a matcher without features (Efficient LoFTR).

    Args:
        goal: [H', W', 3] uint8 goal image.
        matcher: the matcher (``features`` / ``goal_features`` where it has them).
        mask: [H', W'] bool, where the goal object is; None for the whole image.

    Returns:
        The matcher's features of the goal, or None.
    """
    if not hasattr(matcher, "features"):
        return None
    if hasattr(matcher, "goal_features"):
        return matcher.goal_features(goal, mask)
    return matcher.features(goal, "goal", mask)


def _counts(goal: np.ndarray, views: list, matcher: Matcher, view_masks, fg) -> list[int]:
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
    of its class). Ties go to the larger threshold (fewer false matches).

    Args:
        positives: [N_pos] int s_max of the positive pairs.
        negatives: [N_neg] int s_max of the negative pairs.

    Returns:
        :class:`Calibration`: tau_m, its precision, recall and F1, and the ROC over all thresholds.

    Raises:
        ValueError: no positive or no negative pair.
    """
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
