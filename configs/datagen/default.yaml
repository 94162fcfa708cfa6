# Harvesting VCICN data (paper V.A): SplatSearch without VCICN explores each home; every NVSM trigger is a sample.
sim:
  max_steps: 300          # ours: exploration budget per home
agent:
  use_vcicn: false        # the paper harvests without VCICN
  use_scs: false          # no goal image while harvesting: frontiers by distance only
  use_vcs: false
  nvsm_views: hybrid      # ours: the splatsearch preset's views (docs/recognition.md)
  backends:
    detector: oracle      # ours, not measured: the samples' objects and targets are ground truth either way
    segmenter: oracle
  nvsm:
    n_views: 8            # N_R (paper)
    image_size: 128       # ours: the bench's NVSM size (docs/history/resolution.md); MVInpainter-O's is 256
min_missing: 0.02         # ours: skip samples with nothing to inpaint ...
max_missing: 0.97         # ... or nothing left to condition on
min_object_fraction: 0.02 # ours: skip samples whose object is mostly outside the views
min_target_object_ratio: 0.25 # ours, not measured: skip a view whose target shows under 0.25 of its render's object
