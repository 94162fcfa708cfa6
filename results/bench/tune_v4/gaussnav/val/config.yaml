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
  max_steps: 400
  grid_resolution: 0.05
  allow_sliding: false
success_distance: 0.1
simulator: embedded
