"""MGM, part 2 (paper IV.A.2): top-down occupancy, frontiers, and the semantic value map."""

from .frontiers import Frontier, detect_frontiers
from .grid import MapGrid
from .occupancy import OccupancyConfig, OccupancyMap
from .value_map import ValueMap, ValueMapConfig

__all__ = ["MapGrid", "OccupancyConfig", "OccupancyMap", "Frontier", "detect_frontiers", "ValueMap",
           "ValueMapConfig"]
