# Harvesting VCICN data (paper V.A): SplatSearch without VCICN explores each home; every NVSM trigger is a sample.
sim:
  max_steps: 300          # ours: exploration budget per home
agent:
  use_vcicn: false        # the paper harvests without VCICN
  use_scs: false          # no goal image while harvesting: frontiers by distance only
  use_vcs: false
  nvsm:
    n_views: 8            # N_R (paper)
    image_size: 256       # MVInpainter-O's size
min_missing: 0.02         # ours: skip samples with nothing to inpaint ...
max_missing: 0.97         # ... or nothing left to condition on
min_object_fraction: 0.02 # ours: skip samples whose object is mostly outside the views
