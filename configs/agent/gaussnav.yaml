# GaussNav (Lei et al.) as this world allows: explore the home first, then match 3DGS-map renders of every
# goal-class instance against the goal image (plain SIFT) and go to the best (docs/baselines.md).
explore_first: true
explore_max_steps: 300  # ours, not tuned: localise after 300 of the bench's 400 steps if frontiers are left
nvsm_views: map
score_frames: false
use_scs: false
use_vcs: false
use_vcicn: false
backends:
  sift_affine_goal: false
fem:
  appearance_min: 0.0
  appearance_view0: false
  tau_m: 7  # plain SIFT's best-F1 threshold on tune (perception calibrate --scenes 0:50)
