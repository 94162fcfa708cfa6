"""The value map's context head (splatsearch/perception/context.py): its label, features, folder, encoder and
trainer, and the encoder bench's "ahead" AUC."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from splatsearch.errors import UserError
from splatsearch.frames import Frame, decode_frame, encode_frame, iter_frames
from splatsearch.sim.base import ObjectInfo
from splatsearch.task import CLASSES


def _obj(category, x, z):
    return ObjectInfo(1, category, (x, 0.5, z), (0.5, 0.5, 0.5), 0, "room")


def test_classes_ahead_is_the_nearest_instance_per_class_inside_the_horizontal_field_of_view():
    from splatsearch.perception.context import classes_ahead

    K = np.array([[50.0, 0, 50], [0, 50, 50], [0, 0, 1]])  # 100 px wide: hfov 90 deg
    pose = np.eye(4)  # at the origin, +z ahead
    objects = [_obj("chair", 0, 2), _obj("chair", 0.5, 1.0), _obj("tv", 0, -2), _obj("bed", 2.9, 3.0),
               _obj("lamp", 3.1, 3.0), _obj("sofa", 4, 1)]
    d = dict(zip(CLASSES[1:], classes_ahead(objects, pose, K, 100)))
    assert d["chair"] == pytest.approx(math.hypot(0.5, 1.0))  # the nearer of two
    assert d["bed"] == pytest.approx(math.hypot(2.9, 3.0), rel=1e-5)  # 44 deg off the axis: inside
    assert np.isinf([d["tv"], d["lamp"], d["sofa"], d["plant"]]).all()  # behind, 46 deg, 76 deg, none
    turned = pose.copy()
    turned[:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]  # looking at -x: the chairs are 90 deg and more off
    assert np.isinf(classes_ahead(objects, turned, K, 100)[CLASSES.index("chair") - 1])


def test_frames_carry_their_ahead_labels_and_older_frames_read_without_them(frames_dir):
    f = next(iter_frames([frames_dir / "shard-000000.tar"]))
    assert f.ahead.shape == (len(CLASSES) - 1,) and f.ahead.dtype == np.float32
    files = encode_frame(f)
    back = decode_frame(f.key, files, "test")
    np.testing.assert_allclose(back.ahead, f.ahead, atol=1e-3)
    del files["ahead.json"]
    assert decode_frame(f.key, files, "test").ahead is None
    with pytest.raises(UserError, match="ahead has shape"):
        Frame("k", f.rgb, f.semantic, f.instance, f.depth, np.zeros(3, np.float32)).validate()


def test_context_features_are_class_means_and_winning_shares():
    from splatsearch.perception.context import context_features

    probs = np.zeros((3, 2, 2), np.float32)
    probs[0] = 0.6
    probs[1] = [[0.4, 0.4], [0.4, 0.0]]
    probs[2] = [[0.0, 0.0], [0.0, 0.4]]
    np.testing.assert_allclose(context_features(probs), [0.6, 0.3, 0.1, 1.0, 0.0, 0.0], atol=1e-6)


def test_the_head_round_trips_and_the_encoder_scores_frames_by_the_heads_probabilities(tmp_path):
    from splatsearch.perception import make_encoder
    from splatsearch.perception.base import encode_goal
    from splatsearch.perception.config import BackendsConfig
    from splatsearch.perception.context import ContextHead, SoimContextEncoder, context_features
    from splatsearch.perception.learned import LearnedSOIM

    head = ContextHead(seed=3)
    head.save_pretrained(tmp_path / "head")
    back = ContextHead.from_pretrained(tmp_path / "head")
    x = np.random.default_rng(0).random((4, 2 * len(CLASSES)), dtype=np.float32)
    np.testing.assert_array_equal(back.probabilities(x), head.probabilities(x))
    assert back.probabilities(x).shape == (4, len(CLASSES) - 1)
    with pytest.raises(FileNotFoundError, match="context head folder"):
        ContextHead.from_pretrained(tmp_path)

    enc = make_encoder("soim_context", path=str(tmp_path / "head"), config=BackendsConfig())
    images = np.random.default_rng(1).integers(0, 255, (2, 120, 160, 3), dtype=np.uint8)
    soim = LearnedSOIM()
    want = head.probabilities(np.stack([context_features(soim.probabilities(im)) for im in images]))
    np.testing.assert_allclose(enc.encode(images), want, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(encode_goal(enc, images), axis=1), 1.0, rtol=1e-5)
    with pytest.raises(ValueError, match="classes"):
        SoimContextEncoder(soim, ContextHead(CLASSES[:5]))


def test_the_trainer_keeps_the_best_head_by_validation_and_beats_the_prior(frames_dir, tmp_path):
    import torch
    import torch.nn.functional as F

    from splatsearch.perception.context import ContextHead
    from splatsearch.perception.learned import LearnedSOIM
    from train.context_head import load_features, main

    shard0, shard1 = str(frames_dir / "shard-000000.tar"), str(frames_dir / "shard-000001.tar")
    assert main(["--train_data", shard0, "--validation_data", shard1, "--output_dir", str(tmp_path / "h"),
                 "--max_train_steps", "300", "--validation_steps", "50"]) == 0
    rows = [json.loads(x) for x in (tmp_path / "h" / "losses.jsonl").read_text().splitlines()]
    val = [r["loss"] for r in rows if r["split"] == "validation"]
    assert len(val) == 6 and (tmp_path / "h" / "loss_curve.png").is_file()
    head = ContextHead.from_pretrained(tmp_path / "h")
    x, y = load_features(shard1, LearnedSOIM(), 3.0)
    got = F.binary_cross_entropy(torch.as_tensor(head.probabilities(x)), torch.as_tensor(y)).item()
    assert got == pytest.approx(min(val), rel=1e-4)  # the kept head is the best validated one
    tx, ty = load_features(shard0, LearnedSOIM(), 3.0)
    train_bce = F.binary_cross_entropy(torch.as_tensor(head.probabilities(tx)), torch.as_tensor(ty)).item()
    prior = ty.mean(0).clip(1e-3, 1 - 1e-3)  # the per-class base rate, the best constant predictor
    prior_bce = -float(np.mean(ty * np.log(prior) + (1 - ty) * np.log(1 - prior)))
    assert train_bce < prior_bce


def test_frames_without_ahead_labels_are_refused_with_the_fix(frames_dir, tmp_path):
    import tarfile

    from train.context_head import load_features

    old = tmp_path / "old.tar"
    with tarfile.open(frames_dir / "shard-000000.tar") as src, tarfile.open(old, "w") as dst:
        for m in src.getmembers():
            if not m.name.endswith("ahead.json"):
                dst.addfile(m, src.extractfile(m))
    with pytest.raises(UserError, match="harvest the homes again"):
        load_features(str(old), None, 3.0)


def test_the_ahead_auc_counts_frames_with_the_goal_class_within_the_radius():
    from eval.value_encoder import goal_aucs

    class ByAhead:  # scores a frame by minus its distance to a chair: perfect for "a chair ahead"
        def encode(self, images):
            return images.reshape(len(images), -1)[:, :1].astype(np.float32)

    def frame(key, shape, chair_m, value):
        rgb = np.full((*shape, 3), value, np.uint8)
        semantic = np.zeros(shape, np.uint8)
        if shape == (256, 256):
            semantic[100:156, 100:156] = CLASSES.index("chair")
        ahead = np.full(len(CLASSES) - 1, np.inf, np.float32)
        ahead[CLASSES.index("chair") - 1] = chair_m
        return Frame(key, rgb, semantic, semantic.astype(np.uint16), np.ones(shape, np.float32), ahead)

    frames = [frame("h_0", (256, 256), 1.0, 1), frame("h_1", (12, 16), 2.0, 9), frame("h_2", (12, 16), 5.0, 3),
              frame("h_3", (12, 16), 2.5, 1)]
    assert goal_aucs(frames, ByAhead(), ahead_m=3.0) == {"h": [0.5]}  # positives 9 and 1 against 3
    assert goal_aucs(frames, ByAhead(), ahead_m=2.2) == {"h": [1.0]}  # 9 against 3 and 1
