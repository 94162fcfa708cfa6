# The full SplatSearch agent (paper IV): what differs from AgentConfig and configs/perception/default.yaml.
# Chosen where: the recognition lab on val homes 25:45 (docs/history/recognition.md); the bench on val homes 0:25.
nvsm_views: hybrid  # ours: keyframes reprojected, the map filling holes; best in the lab (val homes 25:45)
goal_class: detected  # paper: the class is found in the goal image (IIN gives nothing else)
score_frames: true  # ours: FEM also scores the robot's frame; +0.06 SR on val homes 0:25 (bench_history.md)
backends:
  sift_affine_goal: true  # ours: ASIFT on the goal image ranked the goal first most often (lab, val homes 25:45)
fem:
  appearance_min: 0.9  # ours: a view counts only where its colour matches the goal's (lab, val homes 25:45)
  appearance_view0: true  # ours: view 0 passing the gate opens the whole NVSM call (lab, val homes 25:45)
  tau_m: 10  # ours: for ASIFT with the gate (lab, val homes 25:45; kept over 11 on val homes 0:25)
vcicn:
  num_inference_steps: 5  # ours: keeps an 8-view call under 1 s on 2 cores (the paper: 50; docs/history/vcicn.md)
