"""The Exploration Planner's frontier utility (paper Eq. 9-10).

f* = argmax_f  alpha d_t(f) + beta E_t(f) + delta V(f)                        (Eq. 9)
d_t(f): inverse geodesic distance from the robot to f, normalised by its maximum over frontiers;
E_t(f) = (1 / C) max_i s_max^(i) / (tau_m ||f - mu^(i)||)                     (Eq. 10)
V(f): the value map's mean within r_val of f (``ValueMap.frontier_value``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class UtilityWeights:
    alpha: float = 1.0  # distance term; the paper gives no values for alpha, beta, delta, C
    beta: float = 1.0  # visual context (object scores); 0 in the no_vcs ablation
    delta: float = 1.0  # semantic context (value map); 0 in the no_scs ablation
    C: float = 1.0  # normalisation constant of Eq. 10 (metres^-1 scale)
    min_object_distance: float = 0.5  # metres: ||f - mu|| is floored here so Eq. 10 stays finite


def object_score_term(frontiers_xz: np.ndarray, centroids_xz: np.ndarray, s_max: np.ndarray, tau_m: float,
                      w: UtilityWeights) -> np.ndarray:
    """E_t(f) of Eq. 10 for each frontier (F,), from objects' centroids (M, 2) and scores (M,)."""
    if len(centroids_xz) == 0 or len(frontiers_xz) == 0:
        return np.zeros(len(frontiers_xz))
    dist = np.linalg.norm(frontiers_xz[:, None, :] - centroids_xz[None, :, :], axis=2)
    dist = np.maximum(dist, w.min_object_distance)
    return (np.asarray(s_max)[None, :] / (tau_m * dist)).max(axis=1) / w.C


def frontier_utilities(distances: np.ndarray, object_term: np.ndarray, values: np.ndarray,
                       w: UtilityWeights) -> np.ndarray:
    """Eq. 9's utility per frontier; unreachable frontiers (inf distance) get -inf."""
    distances = np.asarray(distances, dtype=np.float64)
    inv = np.where(np.isfinite(distances), 1.0 / np.maximum(distances, 1e-3), 0.0)
    d_t = inv / inv.max() if inv.max() > 0 else inv
    u = w.alpha * d_t + w.beta * np.asarray(object_term) + w.delta * np.asarray(values)
    return np.where(np.isfinite(distances), u, -np.inf)
