# Online sparse 3DGS map of the MGM (splatsearch.gaussians.online_map.MapConfig; paper IV.A.1, Eq. 2-5).
# [paper]  the SplatSearch paper; [AS] ActiveSplat / SplaTAM, which the paper follows;
# [ours]   chosen here for a 2-core CPU at 320x240 (measured with `splatsearch gaussians bench`).
tau_o: 0.5                  # [paper/AS] Eq. 5 opacity threshold: densify where O^ < tau_o (SplaTAM's silhouette 0.5)
depth_error_factor: 10.0    # [ours] tau_M = factor x median |D - D^|; the paper's tau_M is the median (factor 1),
                            #   SplaTAM uses 50; 10 densifies in front of the map by >~1-2 cm in the embedded homes
downsample: 2               # [ours] render for Eq. 5, densify and optimise at 160x120 for 320x240 frames
depth_edge_tolerance: 0.05  # [ours] a 2x2 depth block spreading > 5% of its depth is an edge: invalid
densify_stride: 4           # [ours] new Gaussians on a 4x4-pixel grid of the Eq. 5 mask (offset rotates per frame)
init_scale_factor: 0.5      # [ours] initial scale = factor x stride x depth / focal; 0.5 beat 1.0 (SplaTAM: 1 px at stride 1)
                            #   on held-out PSNR (29.2 vs 27.4 dB) and depth (4 vs 20 mm), and is faster
init_opacity: 0.95          # [ours]
min_depth: 0.1              # [ours] metres; observed depth outside [min, max] is invalid
max_depth: 10.0             # [ours] = the embedded camera's max depth
iterations: 1               # [ours] Adam iterations per frame (ActiveSplat/SplaTAM run tens on a GPU); 1 against 2
                            #   on a 120-frame trajectory in train home 0 (no val home): 87 vs 161 ms per update,
                            #   held-out PSNR 27.21 vs 27.32 dB, depth error 12 vs 11 mm (docs/history/resolution.md)
keyframe_every: 4           # [ours] frames between keyframes
keyframe_window: 1          # [ours] keyframes optimised with the current frame in each iteration
keyframes_kept: 8           # [ours] recent keyframes the window is drawn from
depth_weight: 1.0           # [paper] L = L_p + L_g (Eq. 3 + Eq. 4), unweighted
lr_means: 2.0e-4            # [AS] SplaTAM's mapping learning rates (means 1e-4 there)
lr_quats: 1.0e-3            # [AS]
lr_log_scales: 1.0e-3       # [AS]
lr_logit_opacities: 5.0e-2  # [AS]
lr_colors: 2.5e-3           # [AS]
prune_opacity: 0.005        # [AS] remove Gaussians with opacity below this
seed: 0
