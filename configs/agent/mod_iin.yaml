# Mod-IIN (Krantz et al. 2023, home-robot's instanceimagenav), as faithful as this world allows: nearest-frontier
# exploration (alpha only), SOIM's detector restricted to the goal's class (the learned SOIM stands in for Detic),
# the goal re-identified in the robot's own frames by keypoint matching, then FMM to it and STOP. SuperGlue's
# indoor weights cannot be had: plain SIFT (ratio test, RANSAC) stands in, with no affine simulation and no
# colour gate. Ours: the goal is localised by the matched object's SOIM points, not by projecting the matched
# keypoints, as every agent here does.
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
  # plain SIFT's best-F1 threshold on the tune homes (val homes 0:50, `perception calibrate --scenes 0:50`: precision
  # 0.497, recall 0.690 on 590 same-instance / 1,874 other-instance goal-image pairs; docs/baselines.md)
  tau_m: 7
