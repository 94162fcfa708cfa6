# Offline inpainting evaluation.
num_inference_steps: 5    # the full agent's (configs/agent/splatsearch.yaml); MVInpainter runs 50 DDIM steps
guidance_scale: 1.0       # ours for the tiny model; MVInpainter uses 7.5 for novel views
inpaint_radius: 3         # OpenCV Telea / Navier-Stokes radius, pixels
goal_images: 2            # val_hard goal images rendered per object for goal_matches
fem_agent: splatsearch    # the agent preset whose FEM (matcher, colour gate, tau_m) scores the views
ref_kv: null              # null: as the checkpoint was saved; false: Ref-KV off (does VCICN copy view 0's texture?)
grid_samples: 4
seed: 0
