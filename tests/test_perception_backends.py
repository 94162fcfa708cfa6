"""The no-weights perception backends: oracle detector/segmenter, SIFT matcher, colour-histogram encoder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from perception_scenes import TRUTH, chair_frames
from splatsearch.config import load_config
from splatsearch.perception import make_backends, make_detector, make_encoder, make_matcher, make_segmenter
from splatsearch.perception.config import BackendsConfig
from splatsearch.recognition import PerceptionConfig


def test_oracle_sees_only_visible_instances_of_the_wanted_classes():
    _, frames, _ = chair_frames()
    obs = frames[0]
    gt = TRUTH(obs)
    det = make_detector("oracle", ground_truth=TRUTH)
    found = det.detect(obs)
    visible = {int(i) for i in np.unique(gt.instance) if i > 0 and (gt.instance == i).sum() >= 200}
    assert len(found) == len(visible) >= 1
    assert [d.category for d in det.detect(obs, ["chair"])] == ["chair"]
    assert det.detect(obs, ["table"]) == [] or all(d.category == "table" for d in det.detect(obs, ["table"]))
    assert make_detector("oracle", config=BackendsConfig(min_pixels=10**6), ground_truth=TRUTH).detect(obs) == []
    (chair,) = make_segmenter("oracle", ground_truth=TRUTH).segment(obs, det.detect(obs, ["chair"]))
    np.testing.assert_array_equal(chair.mask, gt.instance == 1)
    with pytest.raises(ValueError, match="unknown classes"):
        det.detect(obs, ["unicorn"])
    with pytest.raises(ValueError, match="no ground truth for this observation"):
        det.detect(dataclasses.replace(obs))  # a copy: not an observation the simulator returned
    with pytest.raises(ValueError, match="ground_truth=sim.ground_truth"):
        make_detector("oracle")


def test_sift_many_correspondences_for_the_same_view_few_for_unrelated_images():
    _, frames, _ = chair_frames()
    sift = make_matcher("sift")
    a = frames[0].rgb
    assert sift.correspondences(a, a) > 50  # ~80 keypoints in a 160x120 frame
    rng = np.random.default_rng(0)
    assert sift.correspondences(a, rng.integers(0, 255, a.shape, dtype=np.uint8)) < 10
    assert sift.correspondences(a, frames[2].rgb) < sift.correspondences(a, a) // 4  # the chair's far side
    blank = np.full_like(a, 128)
    assert sift.correspondences(blank, a) == 0 and sift.correspondences(blank, blank) == 0  # no keypoints
    with pytest.raises(ValueError, match="RGB uint8"):
        sift.correspondences(a.astype(np.float32), a)


def test_color_histogram_is_a_cosine_ready_descriptor():
    _, frames, _ = chair_frames()
    enc = make_encoder("color_histogram")
    images = np.stack([f.rgb for f in frames] + [np.zeros_like(frames[0].rgb)])
    e = enc.encode(images)
    assert e.shape == (5, enc.dim) and e.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, rtol=1e-5)
    shifted = np.roll(frames[0].rgb, 3, axis=1)
    s = enc.encode(shifted[None])[0]
    assert s @ e[0] > 0.95 and s @ e[0] > e[4] @ e[0]
    with pytest.raises(ValueError, match="RGB uint8"):
        enc.encode(np.zeros((2, 8, 8), np.uint8))


@pytest.mark.parametrize("make", [make_detector, make_segmenter, make_encoder, make_matcher])
def test_unknown_backend_names_are_a_clear_error(make):
    with pytest.raises(ValueError, match="known"):
        make("nonexistent")


def test_the_preset_is_the_defaults_and_builds_every_backend():
    cfg = load_config(PerceptionConfig, "perception", "default")
    assert cfg == PerceptionConfig()
    assert cfg.nvsm.n_views == 8  # the paper's N_R
    assert len(make_backends(cfg.backends, ground_truth=TRUTH)) == 4


def test_perception_commands_are_registered():
    from splatsearch.cli import build_parser

    args = build_parser().parse_args(["perception", "calibrate", "--scenes", "0:1", "--set", "fem.tau_m=5"])
    assert args.func.__name__ == "calibrate" and list(args.scenes) == [0] and args.overrides == ["fem.tau_m=5"]
    assert build_parser().parse_args(["perception", "bench"]).func.__name__ == "bench"
