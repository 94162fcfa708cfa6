"""The perception backends' config: which model stands in for each learned component. Each field says
whether its value is the paper's or ours; the recognition half's preset is ``configs/perception/default.yaml``
(:class:`splatsearch.recognition.PerceptionConfig`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BackendsConfig:
    """Which backend stands in for each learned component (``learned`` ships with the package;
    ``oracle``/``sift``/``color_histogram`` need no weights; the others load a local checkpoint folder
    given as ``*_path``)."""

    # paper: YOLOv7 + MobileSAM; ours: the learned SOIM segmenter shipped in splatsearch/models/soim_embedded;
    # "oracle" reads the simulator's ground truth: a diagnostic (configs/perception/oracle.yaml)
    detector: str = "learned"
    detector_path: str | None = None  # None: the shipped segmenter
    segmenter: str = "learned"  # the instance masks (paper: MobileSAM); as detector
    segmenter_path: str | None = None  # None: the shipped segmenter
    encoder: str = "soim_context"  # paper: BLIP-2 image encoder; ours: a head on the learned SOIM (perception preset)
    encoder_path: str | None = None  # a local BLIP-2 folder for encoder=blip2; None: the shipped head
    encoder_image_size: int = 120  # ours: efficientnet_lite0 resizes an image's shorter side to this
    matcher: str = "sift"  # paper: Efficient LoFTR
    matcher_path: str | None = None  # a local Efficient LoFTR folder for matcher=loftr
    min_pixels: int = 200  # ours: detections with fewer visible pixels are dropped
    learned_min_score: float = 0.5  # ours: a learned instance's mean class probability must reach this
    learned_depth_jump: float = 0.1  # ours: the learned segmenter splits a class's pixels where depth jumps this much
    sift_ratio: float = 0.75  # Lowe's ratio test
    sift_ransac_px: float = 3.0  # RANSAC reprojection threshold of the fundamental-matrix fit, pixels
    sift_root: bool = False  # RootSIFT descriptors
    sift_affine_goal: bool = False  # ASIFT (OpenCV AffineFeature) on the goal image, once per episode
