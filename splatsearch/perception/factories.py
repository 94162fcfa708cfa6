"""Build a backend by name: ``make_detector``, ``make_segmenter``, ``make_encoder``, ``make_matcher``.

Each registry maps a name to a builder ``(path, config, ground_truth) -> backend``. Backends that load
weights take the local checkpoint folder as ``path``; the no-weights ones ignore it. Only the oracle
backends take ``ground_truth`` (``Simulator.ground_truth``), which whoever drives the agent passes in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from ..errors import UserError
from .base import Detector, ImageEncoder, Matcher, Segmenter
from .config import BackendsConfig


def _needs_ground_truth(kind: str, ground_truth):
    if ground_truth is None:
        raise ValueError(f"the oracle {kind} reads the simulator's ground truth: build the backends with "
                         f"make_backends(cfg, ground_truth=sim.ground_truth), or name a learned {kind} "
                         f"(backends.{kind}=...)")
    return ground_truth


def _oracle_detector(path, cfg: BackendsConfig, ground_truth=None):
    from .oracle import OracleDetector
    return OracleDetector(_needs_ground_truth("detector", ground_truth), cfg.min_pixels)


def _oracle_segmenter(path, cfg: BackendsConfig, ground_truth=None):
    from .oracle import OracleSegmenter
    return OracleSegmenter(_needs_ground_truth("segmenter", ground_truth))


def _learned_soim(path, cfg: BackendsConfig, ground_truth=None):
    """One network for detector and segmenter alike: a second call with the same settings returns it."""
    from .learned import LearnedSOIM

    key = (str(path), cfg.min_pixels, cfg.learned_min_score, cfg.learned_depth_jump)
    if key not in _LEARNED:
        _LEARNED[key] = LearnedSOIM(path, cfg.min_pixels, cfg.learned_min_score, cfg.learned_depth_jump)
    return _LEARNED[key]


_LEARNED: dict[tuple, object] = {}


def _soim_classes(path, cfg: BackendsConfig, ground_truth=None):
    """The learned SOIM's class probabilities as the value map's encoder: the detector's network unless
    ``encoder_path`` names another."""
    return _learned_soim(path or cfg.detector_path, cfg)


def _soim_context(path, cfg: BackendsConfig, ground_truth=None):
    """The context head (``encoder_path``, default the shipped one) on the learned SOIM's class statistics."""
    from .context import SHIPPED, ContextHead, SoimContextEncoder

    return SoimContextEncoder(_learned_soim(cfg.detector_path, cfg), ContextHead.from_pretrained(path or SHIPPED))


def _color_histogram(path, cfg: BackendsConfig, ground_truth=None):
    from .color_histogram import ColorHistogramEncoder
    return ColorHistogramEncoder()


def _efficientnet_lite0(path, cfg: BackendsConfig, ground_truth=None):
    from .efficientnet import EfficientNetLite0Encoder
    return EfficientNetLite0Encoder(path, cfg.encoder_image_size)


def _sift(path, cfg: BackendsConfig, ground_truth=None):
    from .sift import SiftMatcher
    return SiftMatcher(cfg.sift_ratio, cfg.sift_ransac_px, root=cfg.sift_root, affine_goal=cfg.sift_affine_goal)


def _from_folder(module: str, cls: str) -> Callable:
    """A builder for a backend whose only argument is its local checkpoint folder (imported lazily)."""
    def build(path, cfg: BackendsConfig, ground_truth=None):
        import importlib

        return getattr(importlib.import_module(f"{__package__}.{module}"), cls)(path)
    return build


_blip2 = _from_folder("hf_encoders", "Blip2VisionEncoder")
_clip = _from_folder("hf_encoders", "ClipVisionEncoder")
_efficient_loftr = _from_folder("loftr", "EfficientLoftrMatcher")
_sam = _from_folder("sam", "SamSegmenter")
_owlv2 = _from_folder("owlv2", "Owlv2Detector")
_yolo_onnx = _from_folder("yolo_onnx", "YoloOnnxDetector")


DETECTORS: dict[str, Callable] = {"learned": _learned_soim, "oracle": _oracle_detector, "owlv2": _owlv2,
                                  "yolo_onnx": _yolo_onnx}
SEGMENTERS: dict[str, Callable] = {"learned": _learned_soim, "oracle": _oracle_segmenter, "sam": _sam}
ENCODERS: dict[str, Callable] = {"color_histogram": _color_histogram, "efficientnet_lite0": _efficientnet_lite0,
                                 "soim_classes": _soim_classes, "soim_context": _soim_context, "blip2": _blip2,
                                 "clip": _clip}
MATCHERS: dict[str, Callable] = {"sift": _sift, "efficient_loftr": _efficient_loftr}


def _make(kind: str, registry: dict, name: str, path, cfg: BackendsConfig | None, ground_truth=None):
    if name not in registry:
        raise UserError(f"unknown {kind} {name!r}; known: {sorted(registry)}")
    return registry[name](path, cfg or BackendsConfig(), ground_truth)


def make_detector(name: str, path: str | None = None, config: BackendsConfig | None = None,
                  ground_truth=None) -> Detector:
    return _make("detector", DETECTORS, name, path, config, ground_truth)


def make_segmenter(name: str, path: str | None = None, config: BackendsConfig | None = None,
                   ground_truth=None) -> Segmenter:
    return _make("segmenter", SEGMENTERS, name, path, config, ground_truth)


def make_encoder(name: str, path: str | None = None, config: BackendsConfig | None = None) -> ImageEncoder:
    return _make("image encoder", ENCODERS, name, path, config)


def make_matcher(name: str, path: str | None = None, config: BackendsConfig | None = None) -> Matcher:
    return _make("matcher", MATCHERS, name, path, config)


class Backends(NamedTuple):
    detector: Detector
    segmenter: Segmenter
    encoder: ImageEncoder
    matcher: Matcher


def make_backends(cfg: BackendsConfig, ground_truth=None) -> Backends:
    """All four backends that ``cfg`` names; ``ground_truth`` (``Simulator.ground_truth``) reaches the
    oracle detector and segmenter only."""
    return Backends(make_detector(cfg.detector, cfg.detector_path, cfg, ground_truth),
                    make_segmenter(cfg.segmenter, cfg.segmenter_path, cfg, ground_truth),
                    make_encoder(cfg.encoder, cfg.encoder_path, cfg),
                    make_matcher(cfg.matcher, cfg.matcher_path, cfg))
