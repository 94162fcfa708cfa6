"""Image encoders from local transformers checkpoints: BLIP-2's vision encoder (the paper's, IV.A.2)
and CLIP's vision tower. Both embed with ``pooler_output``, L2-normalised.

BLIP-2: ``Blip2VisionModel.from_pretrained(full_blip2_dir)`` silently leaves the weights random,
so the vision model is built from ``Blip2Config.vision_config`` and
its ``vision_model.*`` tensors are loaded from the checkpoint's safetensors, every key checked.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .base import as_image_batch

#: OpenAI CLIP's pixel mean / std, used by both CLIP and BLIP-2 image processors.
CLIP_MEAN = np.array([0.48145466, 0.4578275, 0.40821073], np.float32)
CLIP_STD = np.array([0.26862954, 0.26130258, 0.27577711], np.float32)


def checkpoint_dir(path, what: str) -> Path:
    """The folder ``path`` if it holds a transformers ``config.json``, else a ValueError naming the fix."""
    if path is None:
        raise ValueError(f"the {what} backend needs a local checkpoint folder: set its *_path in the perception config")
    p = Path(path)
    if not (p / "config.json").is_file():
        raise ValueError(f"{what}: {p} is not a transformers checkpoint folder (no config.json); "
                         f"download the weights there (e.g. with huggingface-cli on a machine with network)")
    return p


def model_type(p: Path) -> str:
    return json.loads((p / "config.json").read_text()).get("model_type", "?")


class _PooledEncoder:
    """Shared preprocessing (resize to the model's size, CLIP normalisation) and pooled embedding."""

    def __init__(self, model, image_size: int):
        self.model, self.image_size = model.eval(), image_size

    def encode(self, images: np.ndarray) -> np.ndarray:
        import cv2
        import torch

        images = as_image_batch(images)
        s = self.image_size
        x = np.stack([cv2.resize(im, (s, s), interpolation=cv2.INTER_CUBIC) for im in images]).astype(np.float32)
        x = (x / 255.0 - CLIP_MEAN) / CLIP_STD  # (N, S, S, 3)
        with torch.no_grad():
            out = self.model(pixel_values=torch.from_numpy(x).permute(0, 3, 1, 2))  # (N, 3, S, S)
        e = out.pooler_output.float().numpy()
        return (e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12)).astype(np.float32)


class ClipVisionEncoder(_PooledEncoder):
    def __init__(self, path):
        from transformers import CLIPVisionModel

        p = checkpoint_dir(path, "clip encoder")
        if model_type(p) not in ("clip", "clip_vision_model"):
            raise ValueError(f"clip encoder: {p} holds a {model_type(p)!r} checkpoint, not CLIP")
        model = CLIPVisionModel.from_pretrained(p)
        super().__init__(model, model.config.image_size)


class Blip2VisionEncoder(_PooledEncoder):
    def __init__(self, path):
        from safetensors.torch import load_file
        from transformers import Blip2Config, Blip2VisionModel

        p = checkpoint_dir(path, "blip2 encoder")
        if model_type(p) != "blip-2":
            raise ValueError(f"blip2 encoder: {p} holds a {model_type(p)!r} checkpoint, not BLIP-2")
        model = Blip2VisionModel(Blip2Config.from_pretrained(p).vision_config)
        files = sorted(p.glob("*.safetensors"))
        if not files:
            raise ValueError(f"blip2 encoder: no .safetensors weights in {p}")
        prefix = "vision_model."
        state = {k[len(prefix):]: v for f in files for k, v in load_file(f).items() if k.startswith(prefix)}
        missing, unexpected = model.load_state_dict(state, strict=False)
        if missing or unexpected:
            raise ValueError(f"blip2 encoder: the vision weights in {p} do not fit its config "
                             f"(missing {missing[:5]}, unexpected {unexpected[:5]})")
        super().__init__(model, model.config.image_size)
