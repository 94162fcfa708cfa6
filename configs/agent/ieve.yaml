# IEVE (Lei et al., CVPR 2024: explore, verify, exploit), as faithful as this world allows: frontier exploration,
# keypoint matching of the goal image against the robot's frames (plain SIFT: no affine simulation, no colour
# gate), and "getting closer to confirm": a candidate whose match lies between approach_min and tau_m is
# approached and matched again before it is accepted. Ours: a rule stands in for IEVE's learned switch policy
# (verify whenever an ambiguous candidate is known, else explore the nearest frontier).
recognition: frame
use_gaussian_map: false
use_scs: false
use_vcs: false
use_vcicn: false
# the two thresholds from plain SIFT's ROC on the tune homes (`perception calibrate --scenes 0:50`, docs/baselines.md):
# approach at its best-F1 threshold (7: false-positive rate 0.220, recall 0.690), accept without approaching where
# the false-positive rate is half that (16: 0.113, recall 0.427)
approach_min: 7
backends:
  sift_affine_goal: false
fem:
  appearance_min: 0.0
  appearance_view0: false
  tau_m: 16
