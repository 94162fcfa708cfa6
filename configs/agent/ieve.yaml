# IEVE (Lei et al. 2024) as this world allows: explore, verify by getting closer, exploit; a rule stands in
# for its learned switch policy (docs/baselines.md).
recognition: frame
use_gaussian_map: false
use_scs: false
use_vcs: false
use_vcicn: false
approach_min: 7  # plain SIFT's best-F1 threshold on tune: approach and match again from here
backends:
  sift_affine_goal: false
fem:
  appearance_min: 0.0
  appearance_view0: false
  tau_m: 16  # accept without approaching where plain SIFT's false-positive rate halves (tune)
