# Recognition half of SplatSearch (paper IV.B SOIM, IV.C NVSM, IV.E FEM) and its perception backends.
# "paper" = a value the paper states; "ours" = chosen here (the paper gives no number).
# Backends with local weights (set *_path to a local folder): detector yolo_onnx (YOLOv7 .onnx, OpenCV DNN) | owlv2,
# segmenter sam, encoder blip2 | clip, matcher efficient_loftr (~14 s per pair on this CPU). Encoder efficientnet_lite0
# needs no path: its ImageNet weights ship inside a registry package.
backends:
  detector: learned          # ours, for YOLOv7 + MobileSAM: SOIM's segmenter trained here (MODEL_CARD.md)
  detector_path: null        # null: the shipped splatsearch/models/soim_embedded
  segmenter: learned
  segmenter_path: null
  encoder: soim_context      # ours, for BLIP-2: a head on SOIM's classes, AUC 0.827 held out (docs/perception.md)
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
  elevation_rings_deg: []    # ours: views 1.. take these elevations in turn (e.g. [20, 50]); []: one ring
  min_camera_height_m: 0.2   # ours
  image_size: 256            # MVInpainter-O's size (the paper's VCICN backbone)
  hfov_deg: 60.0             # ours
  opacity_threshold: 0.5     # ours: VCICN's missing pixels (the map's tau_o, Eq. 5, is another decision)
  occlusion_check: true      # paper
  min_correspondences: 1     # paper: "no feature correspondences" with the previous view -> discarded
  replacement_step_deg: 15.0 # ours
  max_replacements: 2        # ours
  crop_margin: 1.5           # ours
fem:
  tau_m: 7                   # ours: SIFT's best F1 by `perception calibrate` (the paper: "simulated experiments")
