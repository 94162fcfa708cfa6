"""The YOLO ONNX detector (paper's YOLOv7) through OpenCV DNN, on a tiny model exported in the test."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from splatsearch.perception.factories import make_detector
from splatsearch.task import Observation

onnx = pytest.importorskip("onnx")  # torch's exporter needs it (the test extra installs it)


def _export(folder, rows):
    import torch

    class Fixed(torch.nn.Module):  # a "YOLO" whose predictions are fixed rows (N, 5 + C)
        def forward(self, x):
            return torch.tensor(rows, dtype=torch.float32)[None] + 0 * x.mean()

    folder.mkdir()
    with warnings.catch_warnings():  # the legacy exporter (dynamo=False needs no onnxscript) warns that it is legacy,
        warnings.simplefilter("ignore", DeprecationWarning)  # and tracing warns that the fixed rows are constants:
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # both are what this fixture wants
        torch.onnx.export(Fixed(), torch.zeros(1, 3, 64, 64), str(folder / "model.onnx"), dynamo=False,
                          input_names=["images"], output_names=["output"])
    (folder / "classes.txt").write_text("chair\ncouch\npotted plant\n")


def test_yolo_onnx_detects_maps_names_and_rescales(tmp_path):
    # input 64x64; a 128x96 frame is letterboxed with scale 0.5
    rows = [[32, 24, 20, 10, 0.9, 0.1, 0.9, 0.0],   # couch -> sofa, centre (64, 48) in the frame
            [32, 24, 19, 10, 0.8, 0.1, 0.9, 0.0],   # its duplicate: suppressed
            [10, 10, 6, 6, 0.9, 0.8, 0.1, 0.1],     # chair
            [50, 40, 6, 6, 0.1, 0.1, 0.1, 0.9]]     # plant below the threshold
    _export(tmp_path / "yolo", rows)
    from splatsearch.perception.yolo_onnx import YoloOnnxDetector

    det = YoloOnnxDetector(tmp_path / "yolo", input_size=64)
    obs = Observation(np.zeros((96, 128, 3), np.uint8), np.zeros((96, 128), np.float32), np.eye(4), np.eye(3), 0,
                      False)
    found = {d.category: d for d in det.detect(obs)}
    assert set(found) == {"sofa", "chair"}
    assert found["sofa"].box == (44, 38, 84, 58)
    assert [d.category for d in det.detect(obs, ["chair"])] == ["chair"]


def test_yolo_onnx_clear_errors(tmp_path):  # through the factory, as a config names it
    with pytest.raises(FileNotFoundError, match="does not exist"):
        make_detector("yolo_onnx", str(tmp_path / "nope"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no ONNX model"):
        make_detector("yolo_onnx", str(tmp_path / "empty"))
