"""SAM masks from box prompts, from a local transformers checkpoint: the paper's MobileSAM step (IV.B).

transformers has no MobileSAM class; ``SamModel`` takes SAM (and SAM-architecture) checkpoints. The
frame is resized so its longest side is the model's input size, zero-padded to a square, normalised
with ImageNet statistics (SAM's preprocessing); each box becomes a prompt; the low-resolution mask
logits are upsampled back to the frame and thresholded at 0.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..task import Observation
from .base import Detection
from .hf_encoders import checkpoint_dir, model_type

_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)


class SamSegmenter:
    def __init__(self, path):
        from transformers import SamModel

        p = checkpoint_dir(path, "sam segmenter")
        if model_type(p) != "sam":
            raise ValueError(f"sam segmenter: {p} holds a {model_type(p)!r} checkpoint, not SAM")
        self.model = SamModel.from_pretrained(p).eval()
        self.size = self.model.config.vision_config.image_size

    def segment(self, obs: Observation, detections: list[Detection]) -> list[Detection]:
        import torch

        if not detections:
            return []
        h, w = obs.rgb.shape[:2]
        s = self.size / max(h, w)
        rh, rw = round(h * s), round(w * s)
        x = np.zeros((self.size, self.size, 3), np.float32)
        x[:rh, :rw] = (cv2.resize(obs.rgb, (rw, rh), interpolation=cv2.INTER_LINEAR) / 255.0 - _MEAN) / _STD
        boxes = torch.tensor([[list(d.box) for d in detections]], dtype=torch.float32) * s  # (1, n, 4)
        with torch.no_grad():
            out = self.model(pixel_values=torch.from_numpy(x).permute(2, 0, 1)[None], input_boxes=boxes,
                             multimask_output=False)
        logits = torch.nn.functional.interpolate(out.pred_masks[0, :, 0][:, None], (self.size, self.size),
                                                 mode="bilinear", align_corners=False)[:, 0, :rh, :rw]  # (n, rh, rw)
        result = []
        for d, m in zip(detections, logits.numpy()):
            mask = cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR) > 0.0
            if mask.any():
                result.append(Detection(d.category, d.score, d.box, mask))
        return result
