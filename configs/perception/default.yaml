# Recognition half of SplatSearch (paper IV.B SOIM, IV.C NVSM, IV.E FEM) and its perception backends.
# "paper" = a value the paper states; "ours" = chosen here (the paper gives no number).
# Backends with local weights (set *_path to a local folder): detector yolo_onnx (YOLOv7 .onnx, OpenCV DNN) | owlv2,
# segmenter sam, encoder blip2 | clip, matcher efficient_loftr (~14 s per pair on this CPU). Encoder efficientnet_lite0
# needs no path: its ImageNet weights ship inside a registry package.
backends:
  # SOIM (issue 28): one network trained here stands in for YOLOv7 + MobileSAM: EfficientNet-Lite0 (ImageNet
  # weights from a registry package) + a small decoder, per-pixel classes cut into instances at depth edges,
  # trained on labelled frames of the embedded train homes (splatsearch/models/soim_embedded/MODEL_CARD.md).
  # `oracle` (the simulator's instance/class ground truth) is the diagnostic: AGENT@oracle, configs/perception/oracle.yaml
  # Trained on train homes 200:600, its checkpoint picked on train homes 400:410, reported on train homes 500:520;
  # the switch from oracle is the issue's requirement, not a measured choice (its tune bench: docs/perception.md)
  detector: learned
  detector_path: null        # null: the shipped splatsearch/models/soim_embedded
  segmenter: learned
  segmenter_path: null
  # stands in for BLIP-2's image encoder (issue 28): SOIM's learned segmenter's mean class probabilities, L2-normalised
  # (free on a frame SOIM has seen). On held-out train homes 500:520 its cosine with the goal image tells "the goal's
  # class is in the frame" at ROC AUC 0.825 [0.801, 0.848], against 0.744 for the colour + gradient histograms
  # (color_histogram, no semantics) and 0.73-0.75 for EfficientNet-Lite0's ImageNet features (docs/perception.md).
  # Chosen there, not on tune; on tune val_hard (val homes 0:50) splatsearch with it is below no_scs (docs/perception.md)
  encoder: soim_classes
  encoder_path: null
  matcher: sift              # stands in for Efficient LoFTR: OpenCV SIFT + ratio test + RANSAC inliers
  matcher_path: null
  min_pixels: 200            # ours
  learned_min_score: 0.5     # ours, not chosen by measurement (F1 sweep on train homes 400:410: MODEL_CARD.md)
  learned_depth_jump: 0.1    # ours, not chosen by measurement
  sift_ratio: 0.75           # Lowe's ratio
  sift_ransac_px: 3.0        # ours
soim:
  mask_erode_px: 1           # ours
  voxel_m: 0.02              # ours
  max_points: 4000           # ours
  gaussian_radius_m: 0.05    # ours
  merge_distance_m: 0.5      # ours; the paper compares centroids but gives no distance
  f_O: 3                     # ours; the paper does not give f_O
  min_view_distance_m: 0.5   # ours; "distinct viewpoints" is not quantified in the paper
  min_view_angle_deg: 20.0   # ours
nvsm:
  n_views: 8                 # paper: N_R = 8 (view 0 = the robot's observation)
  radius_m: 1.5              # ours; r_v is not given in the paper
  elevation_deg: 20.0        # ours; the paper only says "upper hemisphere"
  min_camera_height_m: 0.2   # ours
  image_size: 256            # MVInpainter-O's size (the paper's VCICN backbone)
  hfov_deg: 60.0             # ours
  opacity_threshold: 0.5     # ours: VCICN's missing pixels; the same value as the map's tau_o (Eq. 5), another decision
  occlusion_check: true      # paper
  min_correspondences: 1     # paper: "no feature correspondences" with the previous view -> discarded
  replacement_step_deg: 15.0 # ours
  max_replacements: 2        # ours
  crop_margin: 1.5           # ours
fem:
  tau_m: 7                   # ours: `splatsearch perception calibrate` (SIFT, val homes 0:4, goal-image pairs:
                             # best F1 0.60 at precision 0.51, recall 0.74); the paper sets tau_m "through simulated experiments"
