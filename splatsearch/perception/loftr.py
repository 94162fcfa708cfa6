"""Efficient LoFTR correspondences from a local transformers checkpoint: the paper's E(a, b) (IV.E).

Both images are converted to grey and resized to ``size`` (sides multiples of 32, as the model
needs); E = the number of matches whose score exceeds ``threshold``, via the image processor's
``post_process_keypoint_matching``. ~14 s per 256x320 pair on a 2-core CPU.
"""

from __future__ import annotations

import cv2
import numpy as np

from .hf_encoders import checkpoint_dir, model_type


class EfficientLoftrMatcher:
    def __init__(self, path, size: tuple[int, int] = (256, 256), threshold: float = 0.2):
        from transformers import EfficientLoFTRForKeypointMatching, EfficientLoFTRImageProcessorPil

        p = checkpoint_dir(path, "efficient_loftr matcher")
        if model_type(p) != "efficientloftr":
            raise ValueError(f"efficient_loftr matcher: {p} holds a {model_type(p)!r} checkpoint, not EfficientLoFTR")
        if size[0] % 32 or size[1] % 32:
            raise ValueError(f"efficient_loftr matcher: size {size} must be multiples of 32")
        self.model = EfficientLoFTRForKeypointMatching.from_pretrained(p).eval()
        self.processor = EfficientLoFTRImageProcessorPil()  # only its post-processing is used
        self.size, self.threshold = size, threshold

    def _gray(self, image: np.ndarray, name: str) -> np.ndarray:
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"{name}: expected an RGB uint8 image (H, W, 3), got {image.dtype} {image.shape}")
        g = cv2.cvtColor(cv2.resize(image, self.size[::-1], interpolation=cv2.INTER_AREA), cv2.COLOR_RGB2GRAY)
        return g.astype(np.float32) / 255.0

    def correspondences(self, a: np.ndarray, b: np.ndarray) -> int:
        import torch

        x = torch.from_numpy(np.stack([self._gray(a, "a"), self._gray(b, "b")]))[None, :, None]  # (1, 2, 1, H, W)
        with torch.no_grad():
            out = self.model(pixel_values=x)
        r = self.processor.post_process_keypoint_matching(out, [[self.size, self.size]], threshold=self.threshold)
        return int(len(r[0]["matching_scores"]))
