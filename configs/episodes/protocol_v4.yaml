# The bench protocol's episodes from version 4 on (configs/bench/protocol.yaml names this preset): what
# configs/episodes/default.yaml generates, with val_hard as the paper builds it from val.
episodes:
  hard_full_circle: false       # paper: val-hard's azimuth in (0, pi] (versions 1-3 mirrored it to a full circle)
  require_lattice_path: true    # ours: no start that the robot's own actions cannot take to a view point
  round_decimals: 6             # ours: goal cameras and distances rounded, so every machine writes the same bytes
