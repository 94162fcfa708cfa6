# Embedded simulator: Habitat IIN v1 agent (radius 0.18 m, camera 0.88 m, hfov 79 deg) at 320x240.
camera:
  width: 320          # habitat v1 is 640x480; 320x240 is this CPU's default
  height: 240
  hfov_deg: 79.0
  min_depth: 0.0
  max_depth: 10.0
  height_m: 0.88
forward_step_m: 0.25
turn_deg: 30.0
agent_radius: 0.18
agent_height: 0.88
max_steps: 500        # ours; habitat's IIN budget is 1000 steps
grid_resolution: 0.05
allow_sliding: false
