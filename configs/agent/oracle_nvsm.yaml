# A diagnostic, not a method: NVSM's cameras rendered by the simulator instead of the 3DGS map, so FEM
# sees perfect novel views with nothing missing (VCICN has nothing to do). It bounds what better map
# renders could give recognition; it reads the scene, so never report it as SplatSearch.
nvsm_views: simulator
use_gaussian_map: false  # nothing renders the map; SOIM centroids come from depth alone
use_vcicn: false
