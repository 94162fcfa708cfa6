# Harvesting VCICN data (paper V.A): SplatSearch without VCICN explores each home; every NVSM trigger is a sample.
sim:
  max_steps: 300          # ours: exploration budget per home
agent:
  use_vcicn: false        # the paper harvests without VCICN
  use_scs: false          # no goal image while harvesting: frontiers by distance only
  use_vcs: false
  nvsm_views: hybrid      # ours: the splatsearch preset's views (keyframes reprojected, the map in their holes),
                          #   chosen in the recognition lab on val homes 25:45 (docs/recognition.md)
  backends:               # SOIM on the simulator's masks while harvesting: the samples' objects and targets are
    detector: oracle      #   ground truth either way (the agent's default is the learned segmenter); not measured,
                          #   it keeps the harvest as it was before the learned segmenter
    segmenter: oracle
  nvsm:
    n_views: 8            # N_R (paper)
    image_size: 128       # ours: the bench's NVSM size, kept over 256 in the lab on val homes 25:35
                          #   (docs/history/resolution.md); MVInpainter-O's is 256
min_missing: 0.02         # ours: skip samples with nothing to inpaint ...
max_missing: 0.97         # ... or nothing left to condition on
min_object_fraction: 0.02 # ours: skip samples whose object is mostly outside the views
min_target_object_ratio: 0.25 # ours, a constant not chosen by measurement: skip samples with a view whose target
                          #   shows under this share of the object pixels its render shows (a wall the map lacks)
