"""Typed configs of the recognition half (paper IV.B, IV.C, IV.E) and of its perception backends.

``configs/perception/default.yaml`` is the preset; :func:`splatsearch.config.load_config` loads it.
Each field says whether its value is the paper's or ours.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class BackendsConfig:
    """Which backend stands in for each learned component (``learned`` ships with the package;
    ``oracle``/``sift``/``color_histogram`` need no weights; the others load a local checkpoint folder
    given as ``*_path``)."""

    # paper: YOLOv7 + MobileSAM; ours: the learned SOIM segmenter shipped in splatsearch/models/soim_embedded
    # (issue 28). "oracle" reads the simulator's ground truth: a diagnostic (configs/perception/oracle.yaml)
    detector: str = "learned"
    detector_path: str | None = None  # None: the shipped segmenter
    segmenter: str = "learned"
    segmenter_path: str | None = None
    encoder: str = "soim_context"  # paper: BLIP-2 image encoder; ours: a head on the learned SOIM (perception preset)
    encoder_path: str | None = None
    encoder_image_size: int = 120  # ours: efficientnet_lite0 resizes an image's shorter side to this
    matcher: str = "sift"  # paper: Efficient LoFTR
    matcher_path: str | None = None
    min_pixels: int = 200  # ours: detections with fewer visible pixels are dropped
    learned_min_score: float = 0.5  # ours: a learned instance's mean class probability must reach this
    learned_depth_jump: float = 0.1  # ours: the learned segmenter splits a class's pixels where depth jumps this much
    sift_ratio: float = 0.75  # Lowe's ratio test
    sift_ransac_px: float = 3.0  # RANSAC reprojection threshold of the fundamental-matrix fit, pixels
    sift_root: bool = False  # RootSIFT descriptors
    sift_affine_goal: bool = False  # ASIFT (OpenCV AffineFeature) on the goal image, once per episode


@dataclass
class SOIMConfig:
    """Object database D_O (IV.B). None of these values is given in the paper."""

    mask_erode_px: int = 1  # drop mask border pixels, where depth mixes object and background
    # points lower than this above the floor are floor, not object (the occupancy map's obstacle_min_height): a
    # learned mask that bleeds onto the floor otherwise stretches the object toward the robot, and EP stops short
    # of the goal (issue 28: diagnosed on tune val/12 and val/14; kept on tune val_hard, 97 paired episodes, dSR
    # +0.186, docs/perception.md; the value itself is the occupancy map's, not tuned). Needs the floor's height
    # (the agent passes it); 0 = keep all
    floor_clearance_m: float = 0.1
    voxel_m: float = 0.02  # the points kept per object are thinned to one per voxel of this side
    max_points: int = 4000  # at most this many points per object (random subset beyond)
    gaussian_radius_m: float = 0.05  # a Gaussian belongs to the object if its mean is this close to a point
    merge_distance_m: float = 0.5  # same class and centroids closer than this -> the same object
    f_O: int = 3  # NVSM runs when |X| mod f_O == 0 (the paper does not give f_O)
    min_view_distance_m: float = 0.5  # a position is new if this far from every previous one ...
    min_view_angle_deg: float = 20.0  # ... or seen from a direction this different around the centroid


@dataclass
class NVSMConfig:
    """Novel viewpoint synthesis (IV.C). The paper gives N_R = 8; r_v and the rest are ours."""

    n_views: int = 8  # N_R (paper), view 0 included
    radius_m: float = 1.5  # r_v (not given in the paper)
    radius_mode: str = "fixed"  # "fixed": r_v = radius_m; "object": r_v = radius_per_extent x the object's size
    radius_per_extent: float = 1.2  # "object" mode: the object then spans about 0.7 of a 60 deg view
    min_radius_m: float = 0.8  # "object" mode bounds; also the closest a backed-off camera comes
    max_radius_m: float = 2.5
    backoff_factor: float = 0.7  # a camera in a wall or without line of sight first moves this much closer ...
    backoff_steps: int = 1  # ... this many times, before the next angle is tried
    wall_clearance_m: float = 0.25  # ours: a camera this close to an occupied cell stands in a wall
    object_margin_m: float = 0.15  # ours: occupied cells this close to the object's points are the object
    elevation_deg: float = 20.0  # above the centroid's horizontal plane: the upper hemisphere
    min_camera_height_m: float = 0.2  # cameras stay this far above the floor
    image_size: int = 256  # MVInpainter-O's 256x256
    hfov_deg: float = 60.0
    # VCICN's mask M_i: rendered opacity below this is missing (1 = to inpaint). The same 0.5 as the map's
    # tau_o, but another decision, kept apart: tau_o (Eq. 5) says where the map densifies as it is built,
    # this says which pixels of a finished view VCICN completes; either may be tuned without the other.
    opacity_threshold: float = 0.5
    occlusion_check: bool = True  # the paper's check with the FEM matcher
    min_correspondences: int = 1  # fewer correspondences with the previous view -> occluded
    replacement_step_deg: float = 15.0  # a discarded view is replaced by the next angle, this far on
    max_replacements: int = 2  # tries per view before the last try is kept and flagged occluded
    crop_margin: float = 1.5  # view 0: square crop of the robot frame, this x the mask's bounding box
    object_mask_dilate_px: int = 3  # the object's projected points, dilated, are its mask in each view


@dataclass
class FEMConfig:
    """Object score s_max and match threshold tau_m (IV.E)."""

    tau_m: int = 7  # ours, from `splatsearch perception calibrate` (SIFT, val 0:4); the paper gives no number
    on_object: bool = False  # ours: count only keypoints on the object, in the goal image and in the views
    goal_mask_dilate_px: int = 4  # the goal object's detected mask, dilated, bounds the goal keypoints
    # FEM's view 0 of an NVSM call: "frame" the whole robot frame in which the object was seen largest (the
    # paper's I_0, "the robot view in which the candidate object is detected"); "crop" NVSM's square crop of
    # it, which exists for VCICN's square input
    view0: str = "frame"
    # ours: a view's E counts only if the object's hue-saturation histogram there and the goal object's have
    # a Bhattacharyya coefficient >= this (fem.object_appearance); 0 = off, the paper's FEM
    appearance_min: float = 0.0
    # ours: when view 0 (the robot's own frame of the object) passes the gate, every view of the NVSM call
    # is matched, whatever the colour of its render; the others are gated one by one
    appearance_view0: bool = False


@dataclass
class PerceptionConfig:
    backends: BackendsConfig = field(default_factory=BackendsConfig)
    soim: SOIMConfig = field(default_factory=SOIMConfig)
    nvsm: NVSMConfig = field(default_factory=NVSMConfig)
    fem: FEMConfig = field(default_factory=FEMConfig)
