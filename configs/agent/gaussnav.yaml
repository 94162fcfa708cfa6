# GaussNav (Lei et al.), as faithful as this world allows: it explores the whole home first (nearest frontiers,
# no recognition; those steps count against the budget and the path length), building its 3DGS map; then renders
# NVSM's views of every goal-class instance from the map, matches them against the goal image (plain SIFT: no
# affine simulation, no colour gate) and plans to the best match. Ours: the views are NVSM's 8 cameras.
explore_first: true
# ours, not tuned: the bench's 400 steps (habitat's IIN budget is 1000) do not explore a whole embedded home, so
# GaussNav localises after 300 steps if frontiers are left, keeping a quarter of the budget to reach the goal
explore_max_steps: 300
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
  tau_m: 7  # plain SIFT's best-F1 threshold on the tune homes (`perception calibrate --scenes 0:50`, docs/baselines.md)
