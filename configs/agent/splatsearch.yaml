# The full SplatSearch agent (paper IV). Values the paper does not give are ours, marked so.
recognition: nvsm
use_nvsm: true
use_vcicn: true          # needs --checkpoint (a VCICN diffusers folder); without one it runs as no_vcicn and says so
use_scs: true
use_vcs: true
use_gaussian_map: true
initial_turns: 11        # ours (VLFM also looks around first)
tau_succ: 1.0            # paper
map_every: 1
utility:                 # Eq. 9-10 weights: the paper gives no numbers (ours)
  alpha: 1.0
  beta: 1.0
  delta: 1.0
  C: 1.0
nvsm:
  n_views: 8             # N_R, paper
  radius_m: 1.5          # r_v, ours (the paper ablates 0.5 and 2.0)
vcicn:
  num_inference_steps: 20  # ours on CPU; MVInpainter uses 50
  guidance_scale: 1.0
  asynchronous: true     # VCICN beside the main loop, as in the paper
