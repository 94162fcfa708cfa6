sim:
  camera:
    width: 320
    height: 240
    hfov_deg: 79.0
    min_depth: 0.0
    max_depth: 10.0
    height_m: 0.88
  forward_step_m: 0.25
  turn_deg: 30.0
  agent_radius: 0.18
  agent_height: 0.88
  max_steps: 500
  grid_resolution: 0.05
  allow_sliding: false
episodes:
  goal_image_size: 256
  goal_hfov_deg: 79.0
  view_point_radius: 1.0
  view_point_spacing: 0.1
  min_view_points: 8
  images_per_goal: 2
  min_geodesic_m: 2.0
  max_geodesic_m: 20.0
  min_frame_coverage: 0.03
  min_object_coverage: 0.7
  hard_radius_m:
  - 0.5
  - 2.5
  hard_height_m:
  - 1.0
  - 2.0
  hard_jitter_deg: 10.0
  easy_radius_m:
  - 0.8
  - 2.0
  camera_tries: 60
  hard_full_circle: false
  require_lattice_path: true
  start_tries: 5
  success_distance: 0.1
  round_decimals: 6
