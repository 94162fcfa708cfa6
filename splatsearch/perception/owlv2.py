"""OWLv2 open-vocabulary detection from a local transformers checkpoint (in place of YOLOv7, IV.B;
open vocabulary is the paper's stated future work, so the class set is not fixed).

The frame is padded to a square (bottom/right, grey, as OWLv2's processor does), resized to the
model's input size and CLIP-normalised; text queries are "a photo of a <class>". Every patch's best
query above ``threshold`` gives a box, then per-class non-maximum suppression.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..task import CLASSES, Observation
from .base import Detection, nms_detections
from .hf_encoders import CLIP_MEAN, CLIP_STD, checkpoint_dir, model_type


class Owlv2Detector:
    def __init__(self, path, threshold: float = 0.1, nms_iou: float = 0.3):
        from transformers import AutoTokenizer, Owlv2ForObjectDetection

        p = checkpoint_dir(path, "owlv2 detector")
        if model_type(p) != "owlv2":
            raise ValueError(f"owlv2 detector: {p} holds a {model_type(p)!r} checkpoint, not OWLv2")
        self.model = Owlv2ForObjectDetection.from_pretrained(p).eval()
        self.tokenizer = AutoTokenizer.from_pretrained(p)
        self.size = self.model.config.vision_config.image_size
        self.threshold, self.nms_iou = threshold, nms_iou

    def detect(self, obs: Observation, classes: Sequence[str] | None = None) -> list[Detection]:
        import torch

        classes = list(CLASSES[1:] if classes is None else classes)
        h, w = obs.rgb.shape[:2]
        side = max(h, w)
        square = np.full((side, side, 3), 0.5, np.float32)
        square[:h, :w] = obs.rgb / 255.0
        x = (cv2.resize(square, (self.size, self.size), interpolation=cv2.INTER_LINEAR) - CLIP_MEAN) / CLIP_STD
        text = self.tokenizer([f"a photo of a {c}" for c in classes], padding="max_length", truncation=True,
                              max_length=self.model.config.text_config.max_position_embeddings, return_tensors="pt")
        with torch.no_grad():
            out = self.model(input_ids=text.input_ids, attention_mask=text.attention_mask,
                             pixel_values=torch.from_numpy(x).permute(2, 0, 1)[None].float())
        scores = out.logits[0].sigmoid().numpy()  # (P, Q)
        best, query = scores.max(axis=1), scores.argmax(axis=1)
        cxcywh = out.pred_boxes[0].numpy() * side  # (P, 4) pixels of the padded square
        xywh = np.concatenate([cxcywh[:, :2] - cxcywh[:, 2:] / 2, cxcywh[:, 2:]], axis=1)
        return nms_detections([classes[q] for q in query], best, xywh, w, h, self.threshold, self.nms_iou)
