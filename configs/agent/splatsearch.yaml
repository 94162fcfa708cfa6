# The full SplatSearch agent (paper IV): what it sets beyond the dataclass defaults of splatsearch/agent.py
# and configs/perception/default.yaml (every module on, tau_succ = 1 m, N_R = 8, r_v = 1.5 m; VCICN is
# --checkpoint's, or without one the shipped splatsearch/models/vcicn_embedded). Values the paper does not give are ours,
# marked so. tests/test_packaging.py keeps the presets minimal: a key that restates its default fails.
# NVSM's view source. The paper renders the 3DGS map ("map"); that stays the path to use on a GPU with
# gsplat at full resolution. Ours, the default here: "hybrid" = the object's RGB-D keyframes reprojected
# into NVSM's cameras, the 3DGS map only filling their holes. The recognition lab picked it
# (docs/recognition.md: goal ranked first 0.47 vs 0.32 for map renders with ASIFT, 0.12 vs 0.06 with SIFT).
nvsm_views: hybrid
# the goal's class is detected in the goal image by SOIM's detector (the paper, Mod-IIN: IIN gives only the goal
# image); `goal_class: episode` takes the episode's category instead, for comparison (issue 28). Not chosen by
# measurement: the task's input. Its error on tune val_hard (val homes 0:50): 9 of 100 goal images at the rule's
# goal_class_sigma 0.15, chosen on tune (docs/perception.md)
goal_class: detected
# ours: FEM also scores the robot's frame at every sighting of a candidate, beside NVSM's views when NVSM is
# due (every f_O new viewpoints). The paper scores NVSM's views only; chosen on the old bench's set A (val_hard,
# val homes 0:25, seed 0), where it lifted SR from 0.64 to 0.70 (docs/bench_history.md, round 3); those homes
# are inside the protocol's tune set (docs/bench.md)
score_frames: true
backends:
  # FEM stands in for Efficient LoFTR with SIFT; ours: ASIFT (OpenCV AffineFeature) on the goal image, once
  # per episode, ranked the goal first most often in the recognition lab (docs/recognition.md)
  sift_affine_goal: true
fem:
  # ours: a view's E counts only where the object's colour matches the goal object's (hue-saturation
  # histograms in the object's masks, Bhattacharyya coefficient >= appearance_min). In the recognition lab it
  # lifted the goal's true-positive rate on hybrid views from 0.15 to 0.46 at a false-positive rate no
  # higher than SIFT's at tau_m = 7 on frames (docs/recognition.md). 0 turns it off (the paper's FEM).
  appearance_min: 0.9
  # ours: when view 0 (the robot's frame of the object) passes the gate, every view of the NVSM call is
  # matched, whatever colour its render shifted to; in the lab (val homes 25:45): goal ranked first 0.588 ->
  # 0.624 on hybrid views, FPR unchanged (docs/recognition.md, round 4); kept on the old bench's set A too
  # (val homes 0:25, docs/bench_history.md, round 3)
  appearance_view0: true
  # ours, for ASIFT with the gate: the recognition lab (val homes 25:45, docs/recognition.md); kept over 11 on
  # the old bench (val homes 0:25, docs/bench_history.md)
  tau_m: 10
vcicn:
  # ours: 5 DDIM steps (the paper's MVInpainter runs 50) keep one 8-view call of the shipped tiny VCICN at 128 px
  # under 1 s on a 2-core CPU; docs/vcicn.md measures what fewer steps cost
  num_inference_steps: 5
