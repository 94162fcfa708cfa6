# The bench at this CPU's scale: a 320x240 robot (Habitat: 640x480), chosen on tune (docs/history/resolution.md).
sim:
  max_steps: 400      # ours: habitat's IIN budget is 1000 steps; the embedded homes are 3-5 rooms
