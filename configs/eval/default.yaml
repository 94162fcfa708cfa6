# Offline inpainting evaluation.
agent: splatsearch        # the agent preset whose VCICN settings and FEM (matcher, colour gate, tau_m) are used
num_inference_steps: null # null: the agent's (vcicn.num_inference_steps: 5); MVInpainter runs 50 DDIM steps
guidance_scale: null      # null: the agent's (vcicn.guidance_scale: 1.0, ours); MVInpainter uses 7.5 for novel views
inpaint_radius: 3         # OpenCV Telea / Navier-Stokes radius, pixels
goal_images: 2            # val_hard goal images rendered per object for goal_matches
ref_kv: null              # null: as the checkpoint was saved; false: Ref-KV off (does VCICN copy view 0's texture?)
grid_samples: 4
seed: 0
