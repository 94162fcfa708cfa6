# The full SplatSearch agent (paper IV): what differs from AgentConfig and configs/perception/default.yaml.
nvsm_views: hybrid  # ours: keyframes reprojected, the map filling holes; best in docs/recognition.md
goal_class: detected  # paper: the class is found in the goal image (IIN gives nothing else)
score_frames: true  # ours: FEM also scores the robot's frame at each sighting; +0.06 SR (docs/history/bench_history.md)
backends:
  sift_affine_goal: true  # ours: ASIFT on the goal image ranked the goal first most often (docs/recognition.md)
fem:
  appearance_min: 0.9  # ours: a view counts only where its colour matches the goal's (docs/recognition.md)
  appearance_view0: true  # ours: view 0 passing the gate opens the whole NVSM call (docs/recognition.md)
  tau_m: 10  # ours: chosen for ASIFT with the gate in the recognition lab (docs/recognition.md)
vcicn:
  num_inference_steps: 5  # ours: keeps an 8-view call under 1 s on 2 cores (the paper: 50; docs/history/vcicn.md)
