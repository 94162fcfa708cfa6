"""EP (paper IV.F): frontier utility (Eq. 9-10) and FMM navigation to the chosen goal."""

from .fmm import FMMPlanner, PlannerConfig
from .utility import UtilityWeights, frontier_utilities, object_score_term

__all__ = ["FMMPlanner", "PlannerConfig", "UtilityWeights", "frontier_utilities", "object_score_term"]
