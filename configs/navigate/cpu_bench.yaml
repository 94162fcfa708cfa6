# The bench at this CPU's scale (docs/bench.md). The robot's camera is the embedded simulator's default,
# 320x240 (the paper's Habitat camera is 640x480): the bench moved up from 160x120, where FEM
# starved. Chosen on the protocol's tune homes (docs/history/resolution.md): frontier_greedy's val_hard SR went from
# 0.69 to 0.88 (+0.19 [+0.10, +0.29], 22 wins / 3 losses over 100 episodes in 50 homes).
sim:
  max_steps: 400      # ours: habitat's IIN budget is 1000 steps; the embedded homes are 3-5 rooms
