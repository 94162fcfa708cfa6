# Episode generation (habitat-lab InstanceImageNav format).
sim: {}               # fields of configs/sim/default.yaml may be overridden here
episodes:
  goal_image_size: 256          # Mod-IIN uses 512x512
  goal_hfov_deg: 79.0
  view_point_radius: 1.0        # habitat IIN: navigable points within 1 m of the object's box
  view_point_spacing: 0.1       # GOAT-bench spaces view points 0.1-0.25 m
  min_view_points: 8
  images_per_goal: 2
  min_geodesic_m: 2.0           # ours
  max_geodesic_m: 20.0
  min_frame_coverage: 0.03      # ours
  min_object_coverage: 0.7      # GOAT-bench keeps object coverage > 0.7
  hard_radius_m: [0.5, 2.5]     # paper, HM3D-val-hard
  hard_height_m: [1.0, 2.0]     # paper
  hard_jitter_deg: 10.0         # paper
  easy_radius_m: [0.8, 2.0]     # ours: robot-like goal cameras for train/val/test
  camera_tries: 60
