"""Perception backends: detectors, segmenters, image encoders and matchers, chosen by config.

The defaults need no weights and are named for what they are: ``oracle`` detector and segmenter
(simulator ground truth, in place of YOLOv7 and MobileSAM), ``color_histogram`` encoder (in place of
BLIP-2) and ``sift`` matcher (in place of Efficient LoFTR). From a local transformers checkpoint folder:
``owlv2`` detector, ``sam`` segmenter, ``blip2`` / ``clip`` encoders, ``efficient_loftr`` matcher.
"""

from .base import Detection, Detector, ImageEncoder, Matcher, Segmenter
from .factories import Backends, make_backends, make_detector, make_encoder, make_matcher, make_segmenter

__all__ = ["Backends", "Detection", "Detector", "ImageEncoder", "Matcher", "Segmenter", "make_backends",
           "make_detector", "make_encoder", "make_matcher", "make_segmenter"]
