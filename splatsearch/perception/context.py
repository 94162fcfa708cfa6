"""The value map's context head: from a frame, how likely each class is within a few metres ahead.

VLFM scores a frame by how likely the goal is in that direction (BLIP-2's cosine with a text prompt), and
spreads the score over the frame's field of view (Eq. 2's fusion). ``soim_classes`` (the learned SOIM's
mean class probabilities) scores only whether the goal's class is *visible*. The context head learns the
rest from the embedded homes, where furniture is drawn by room type (``splatsearch.sim.objects``): a bed
in view makes a lamp likely nearby, a sofa a tv. It is a small MLP on the SOIM's class statistics of the
frame (:func:`context_features`), trained on labelled frames of train homes (``datagen frames``'
``ahead.json``) to predict, per object class, whether an instance stands within ``radius_m`` inside the
frame's horizontal field of view, seen or hidden (:func:`classes_ahead`). Ours, not the paper's.

As the encoder ``soim_context`` a frame's embedding is the head's probabilities and the goal image's is
its SOIM class distribution (``soim_classes``), so their dot product, the value map's v_t, is the head's
probability of the goal's class ahead, weighted as the goal image shows its classes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .. import geometry
from ..task import CLASSES

#: The head trained on the embedded training homes that ships with the package (its MODEL_CARD.md).
SHIPPED = Path(__file__).resolve().parents[1] / "models" / "context_embedded"


def classes_ahead(objects, pose_c2w: np.ndarray, K: np.ndarray, width: int) -> np.ndarray:
    """(len(CLASSES) - 1,) horizontal distance from the camera to the nearest instance of each object class
    whose centre lies inside the camera's horizontal field of view (OpenCV pose: +z looks ahead), seen or
    occluded; inf where there is none. ``objects``: the simulator's ``ObjectInfo`` list."""
    eye = np.asarray(pose_c2w, np.float64)[[0, 2], 3]
    forward = np.asarray(pose_c2w, np.float64)[[0, 2], 2]
    forward /= max(np.linalg.norm(forward), 1e-9)
    half = 0.5 * geometry.hfov_from_intrinsics(np.asarray(K), width)
    out = np.full(len(CLASSES) - 1, np.inf, np.float32)
    for o in objects:
        d = np.asarray(o.center, np.float64)[[0, 2]] - eye
        dist = float(np.linalg.norm(d))
        if dist < 1e-6 or math.acos(float(np.clip(d @ forward / dist, -1, 1))) <= half:
            k = CLASSES.index(o.category) - 1
            out[k] = min(out[k], dist)
    return out


def context_features(probs: np.ndarray) -> np.ndarray:
    """(2C,) float32 of a class-probability map (C, H, W): each class's mean probability and the share of
    pixels it wins."""
    c = len(probs)
    flat = np.asarray(probs, np.float32).reshape(c, -1)
    share = np.bincount(flat.argmax(0), minlength=c) / flat.shape[1]
    return np.concatenate([flat.mean(1), share]).astype(np.float32)


class ContextHead:
    """An MLP ``2C -> hidden -> C - 1`` (ReLU) of :func:`context_features` to the logits of "this class
    within ``radius_m`` ahead"; a folder holds ``config.json`` and ``model.safetensors``."""

    def __init__(self, classes=CLASSES, radius_m: float = 3.0, hidden: int = 32, seed: int = 0):
        import torch

        self.classes, self.radius_m, self.hidden = tuple(classes), float(radius_m), int(hidden)
        c = len(self.classes)
        with torch.random.fork_rng():  # seeded initial weights, the caller's random state untouched
            torch.manual_seed(seed)
            self.net = torch.nn.Sequential(torch.nn.Linear(2 * c, hidden), torch.nn.ReLU(),
                                           torch.nn.Linear(hidden, c - 1))

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(N, 2C) features -> (N, C - 1) probabilities."""
        import torch

        with torch.no_grad():
            return torch.sigmoid(self.net(torch.as_tensor(np.asarray(features, np.float32)))).numpy()

    def save_pretrained(self, path) -> None:
        from safetensors.torch import save_file

        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        (path / "config.json").write_text(json.dumps({"classes": list(self.classes), "radius_m": self.radius_m,
                                                      "hidden": self.hidden}, indent=2))
        save_file({k: v.contiguous() for k, v in self.net.state_dict().items()}, str(path / "model.safetensors"))

    @classmethod
    def from_pretrained(cls, path) -> ContextHead:
        from safetensors.torch import load_file

        path = Path(path)
        if not (path / "config.json").is_file() or not (path / "model.safetensors").is_file():
            raise FileNotFoundError(f"{path} is not a context head folder (config.json and model.safetensors, "
                                    "as python -m train.context_head writes)")
        cfg = json.loads((path / "config.json").read_text())
        head = cls(cfg["classes"], cfg["radius_m"], cfg["hidden"])
        head.net.load_state_dict(load_file(str(path / "model.safetensors")))
        head.net.eval()
        return head


class SoimContextEncoder:
    """The value map's encoder ``soim_context`` (see the module docstring): frames embed as the head's
    probabilities (not unit vectors), goal images as the SOIM's unit class distribution."""

    def __init__(self, soim, head: ContextHead):
        if tuple(soim.classes) != head.classes:
            raise ValueError(f"the context head's classes {head.classes} are not the segmenter's {soim.classes}")
        self.soim, self.head = soim, head

    def encode(self, images: np.ndarray) -> np.ndarray:
        from .base import as_image_batch

        return self.head.probabilities(np.stack([context_features(self.soim.probabilities(im))
                                                 for im in as_image_batch(images)]))

    def encode_goal(self, images: np.ndarray) -> np.ndarray:
        return self.soim.encode(images)
