# The issue-7 bench at this CPU's scale (docs/bench.md): every episode of every agent in about a minute.
sim:
  camera:
    width: 160        # ours: the paper's Habitat camera is 640x480; 320x240 costs twice the 3DGS map time
    height: 120
  max_steps: 400      # ours: habitat's IIN budget is 1000 steps; the embedded homes are 3-5 rooms
