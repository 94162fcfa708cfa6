# Mod-IIN (Krantz et al. 2023) as this world allows: nearest frontiers, the goal re-identified in frames
# by keypoints (plain SIFT for SuperGlue), FMM to it; what stands in for what: docs/baselines.md.
recognition: frame
use_gaussian_map: false
use_scs: false
use_vcs: false
use_vcicn: false
backends:
  sift_affine_goal: false
fem:
  appearance_min: 0.0
  appearance_view0: false
  tau_m: 7  # plain SIFT's best-F1 threshold on tune (perception calibrate --scenes 0:50)
