"""YOLO exported to ONNX (the paper's YOLOv7 detector, IV.B), run with OpenCV's DNN module, so no
onnxruntime is needed.

``path`` is a ``.onnx`` file or a folder holding ``model.onnx`` and ``classes.txt`` (one class name a
line, in the model's order; COCO's 80 by default). The export is the usual YOLOv5/v7 one without
NMS: output (1, N, 5 + C) rows ``[cx, cy, w, h, objectness, class scores...]`` in input pixels. The
frame is letterboxed to ``input_size`` (grey padding); score = objectness x class score; per-class
NMS. COCO names are mapped to ours (couch -> sofa, dining table -> table, potted plant -> plant).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..task import Observation
from .base import Detection, nms_detections

#: COCO (and VOC) names -> the classes of this toolkit; other names pass through unchanged.
NAME_MAP = {"couch": "sofa", "dining table": "table", "diningtable": "table", "potted plant": "plant",
            "pottedplant": "plant", "tvmonitor": "tv", "sofa": "sofa"}


def _files(path) -> tuple[Path, list[str] | None]:
    p = Path(path) if path is not None else None
    if p is None or not p.exists():
        raise FileNotFoundError(f"yolo_onnx detector: {p} does not exist; pass a YOLO .onnx file or a folder with "
                                "model.onnx and classes.txt (backends.detector_path)")
    model = p / "model.onnx" if p.is_dir() else p
    if not model.is_file() or model.suffix != ".onnx":
        raise FileNotFoundError(f"yolo_onnx detector: no ONNX model at {model}; export YOLOv7 with its "
                                "export.py (without --end2end NMS) and put model.onnx there")
    names = model.parent / "classes.txt"
    return model, names.read_text().split("\n") if names.is_file() else None


class YoloOnnxDetector:
    def __init__(self, path, input_size: int = 640, threshold: float = 0.25, nms_iou: float = 0.45):
        model, names = _files(path)
        try:
            self.net = cv2.dnn.readNetFromONNX(str(model))
        except cv2.error as e:
            raise ValueError(f"yolo_onnx detector: OpenCV cannot read {model} as ONNX ({e})") from None
        from .coco import COCO_NAMES

        raw = [n.strip() for n in (names or COCO_NAMES) if n.strip()]
        self.names = [NAME_MAP.get(n, n) for n in raw]
        self.size, self.threshold, self.nms_iou = input_size, threshold, nms_iou

    def detect(self, obs: Observation, classes: Sequence[str] | None = None) -> list[Detection]:
        h, w = obs.rgb.shape[:2]
        scale = self.size / max(h, w)
        nh, nw = int(round(h * scale)), int(round(w * scale))
        canvas = np.full((self.size, self.size, 3), 114, np.uint8)
        canvas[:nh, :nw] = cv2.resize(obs.rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
        self.net.setInput(canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255.0)
        out = np.asarray(self.net.forward())[0]  # (N, 5 + C)
        if out.ndim != 2 or out.shape[1] != 5 + len(self.names):
            raise ValueError(f"yolo_onnx detector: output {out.shape} does not fit {len(self.names)} classes "
                             "(expected (N, 5 + C) rows cx, cy, w, h, objectness, class scores)")
        cls = out[:, 5:].argmax(axis=1)
        score = out[:, 4] * out[np.arange(len(out)), 5 + cls]
        names = [self.names[c] for c in cls]
        keep = np.array([classes is None or n in classes for n in names], bool)
        xywh = np.stack([out[:, 0] - out[:, 2] / 2, out[:, 1] - out[:, 3] / 2, out[:, 2], out[:, 3]], axis=1) / scale
        if not keep.any():
            return []
        return nms_detections([n for n, k in zip(names, keep) if k], score[keep], xywh[keep], w, h,
                              self.threshold, self.nms_iou)
