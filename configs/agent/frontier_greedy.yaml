# Mod-IIN-like baseline: nearest frontier (alpha only), FEM on the robot's current frame, no 3DGS map.
recognition: frame
use_gaussian_map: false
use_scs: false
use_vcs: false
use_vcicn: false
