"""SOIM's learned segmenter (issue 28): labelled frames, the network, its trainer, instances and the goal's class."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datagen.frames import FramesConfig, harvest_frames_home
from splatsearch.agent import goal_class_of
from splatsearch.errors import UserError
from splatsearch.frames import iter_frames
from splatsearch.perception.base import Detection
from splatsearch.perception.learned import depth_edges, instances_of
from splatsearch.task import CLASSES


def test_frames_are_the_simulators_labels_and_read_back_whole(frames_dir):
    from splatsearch.sim import make_simulator

    frames = list(iter_frames([frames_dir / "shard-000000.tar"]))
    assert len(frames) == 6 and len({f.key for f in frames}) == 6
    record = json.loads((frames_dir / "homes" / "home-000000.json").read_text())
    pixels = sum(np.bincount(f.semantic.ravel(), minlength=len(CLASSES)) for f in frames)
    assert record["class_pixels"] == {c: int(n) for c, n in zip(CLASSES, pixels)}
    sizes = {f.rgb.shape[:2] for f in frames}
    assert sizes <= {(240, 320), (256, 256)}  # robot and goal cameras
    sim = make_simulator("embedded/train/0")
    try:
        for f in frames:  # every instance id is one class, the one the simulator renders for it
            for inst in np.unique(f.instance[f.instance > 0]):
                assert len(np.unique(f.semantic[f.instance == inst])) == 1
                assert CLASSES[int(f.semantic[f.instance == inst][0])] == sim.object(int(inst)).category
    finally:
        sim.close()
    assert all(f.depth.dtype == np.float32 and f.depth.max() < 10.0 for f in frames)


def test_a_home_redone_with_the_same_seed_gives_the_same_shard(frames_dir, tmp_path):
    harvest_frames_home(("embedded/train/1", str(tmp_path), FramesConfig(per_home=6), 0, 1))
    assert (tmp_path / "shard-000001.tar").read_bytes() == (frames_dir / "shard-000001.tar").read_bytes()


def test_instances_split_where_depth_jumps_and_small_ones_are_dropped():
    probs = np.zeros((len(CLASSES), 40, 60), np.float32)
    probs[0] = 1.0
    chair = CLASSES.index("chair")
    probs[:, 10:30, 5:45] = 0.0
    probs[chair, 10:30, 5:45] = 0.9  # one chair-coloured blob ...
    probs[0, 10:30, 5:45] = 0.1
    probs[:, 0:3, 55:58] = 0.0
    probs[chair, 0:3, 55:58] = 1.0  # ... and a 9-pixel speck
    depth = np.full((40, 60), 3.0, np.float32)
    depth[:, 25:] = 1.5  # ... standing at two depths: two chairs
    two = instances_of(probs, depth, list(CLASSES), ["chair"], min_pixels=50, min_score=0.5, rel_jump=0.1)
    assert sorted(int(d.mask.sum()) for d in two) == [19 * 20, 19 * 20]  # columns 5-23 and 26-44: 24, 25 are cut
    assert all(d.category == "chair" and abs(d.score - 0.9) < 1e-6 for d in two)
    one = instances_of(probs, np.zeros_like(depth), list(CLASSES), ["chair"], 50, 0.5, 0.1)  # no depth: no split
    assert len(one) == 1 and int(one[0].mask.sum()) == 20 * 40 and one[0].box == (5, 10, 45, 30)
    assert instances_of(probs, depth, list(CLASSES), ["chair"], 50, 0.95, 0.1) == []  # below min_score
    assert instances_of(probs, depth, list(CLASSES), ["table"], 50, 0.5, 0.1) == []
    assert depth_edges(depth, 0.1)[:, [24, 25]].all() and not depth_edges(depth, 0.1)[:, [23, 26]].any()


def test_goal_class_is_the_largest_instance_near_the_centre():
    def det(cat, y0, y1, x0, x1):
        m = np.zeros((100, 100), bool)
        m[y0:y1, x0:x1] = True
        return Detection(cat, 1.0, (x0, y0, x1, y1), m)

    centre, corner = det("chair", 40, 60, 40, 60), det("table", 0, 22, 0, 22)  # 400 px vs 484 px
    assert goal_class_of([corner, centre], (100, 100), 0.5) == "chair"
    assert goal_class_of([corner, det("chair", 45, 55, 45, 55)], (100, 100), 0.5) == "table"  # 100 px: too small
    assert goal_class_of([], (100, 100), 0.5) is None
    assert goal_class_of([corner, det("chair", 45, 55, 45, 55)], (100, 100), sigma=0.15) == "chair"  # nearer wins


def test_goal_class_errors_and_the_episodes_another_sigma_changes_by_hand():
    from types import SimpleNamespace

    from eval.goal_class import changed, goal_class_errors

    def det(cat, y0, y1, x0, x1):
        m = np.zeros((100, 100), bool)
        m[y0:y1, x0:x1] = True
        return Detection(cat, 1.0, (x0, y0, x1, y1), m)

    small_centre, corner = det("chair", 45, 55, 45, 55), det("table", 0, 22, 0, 22)

    def ep(i, category):
        return SimpleNamespace(scene_id="s", episode_id=str(i), object_category=category)

    detected = [(ep(0, "chair"), [corner, small_centre], (100, 100)),  # 0.5: table (wrong); 0.15: chair
                (ep(1, "table"), [corner, small_centre], (100, 100)),  # 0.5: table; 0.15: chair (wrong)
                (ep(2, "table"), [corner], (100, 100)),  # table at both
                (ep(3, "bed"), [], (100, 100))]  # nothing detected: wrong at both
    wide, narrow = goal_class_errors(detected, 0.5), goal_class_errors(detected, 0.15)
    assert (wide["wrong"], wide["none_detected"], narrow["wrong"]) == (2, 1, 2)
    assert [r["detected"] for r in narrow["rows"]] == ["chair", "chair", "table", None]
    c = changed(wide, narrow)
    assert (c["changed"], c["fixed"], c["broken"], c["still_wrong"]) == (2, 1, 1, 0) and c["episodes"] == ["s#0", "s#1"]


def test_segnet_round_trips_and_a_folder_without_weights_is_named(tmp_path):
    import torch

    from splatsearch.perception.segnet import SegNet

    torch.manual_seed(0)
    net = SegNet().eval()
    rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    p = net.probabilities(rgb)
    assert p.shape == (len(CLASSES), 120, 160)
    np.testing.assert_allclose(p.sum(0), 1.0, rtol=1e-5)
    net.save_pretrained(tmp_path / "seg")
    np.testing.assert_allclose(SegNet.from_pretrained(tmp_path / "seg").probabilities(rgb), p, rtol=1e-5, atol=1e-6)
    with pytest.raises(UserError, match="not a learned segmenter: it has no config.json"):
        SegNet.from_pretrained(tmp_path)


def test_iou_per_class_from_a_confusion_matrix():
    from splatsearch.image_metrics import iou_per_class

    cm = np.array([[8, 2, 0], [1, 3, 0], [0, 0, 0]])  # rows: true; columns: predicted
    np.testing.assert_allclose(iou_per_class(cm)[:2], [8 / 11, 3 / 6])
    assert np.isnan(iou_per_class(cm)[2])


def test_segmenter_training_resumes_to_the_uninterrupted_weights(frames_dir, tmp_path):
    import shutil

    from safetensors.torch import load_file

    from train.segmenter import main

    common = ["--train_data", str(frames_dir), "--validation_data", str(frames_dir / "shard-000001.tar"),
              "--train_batch_size", "2", "--crop", "32", "--validation_steps", "2", "--checkpointing_steps", "2",
              "--no_pretrained"]
    assert main([*common, "--output_dir", str(tmp_path / "a"), "--max_train_steps", "4"]) == 0
    (tmp_path / "b").mkdir()  # a run stopped after its step-2 checkpoint
    shutil.copytree(tmp_path / "a" / "checkpoint-2", tmp_path / "b" / "checkpoint-2")
    shutil.copy(tmp_path / "a" / "losses.jsonl", tmp_path / "b" / "losses.jsonl")
    assert main([*common, "--output_dir", str(tmp_path / "b"), "--max_train_steps", "4",
                 "--resume_from_checkpoint", "latest"]) == 0
    a, b = load_file(str(tmp_path / "a" / "model.safetensors")), load_file(str(tmp_path / "b" / "model.safetensors"))
    assert a.keys() == b.keys() and all(np.allclose(a[k].numpy(), b[k].numpy(), atol=1e-6) for k in a)
    rows = [json.loads(x) for x in (tmp_path / "b" / "losses.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if r["split"] == "train"] == [1, 2, 3, 4]
    assert (tmp_path / "b" / "best" / "model.safetensors").is_file() and (tmp_path / "b" / "loss_curve.png").is_file()
    assert main([*common, "--output_dir", str(tmp_path / "c"), "--train_data", str(tmp_path)]) == 2  # no shards


def test_the_value_map_encoders_give_unit_embeddings_and_auc_is_mann_whitney():
    from eval.value_encoder import roc_auc
    from splatsearch.perception import make_encoder

    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (2, 120, 160, 3), dtype=np.uint8)
    for name, dim in (("efficientnet_lite0", 1280), ("soim_classes", len(CLASSES) - 1)):
        e = make_encoder(name).encode(images)
        assert e.shape == (2, dim) and e.dtype == np.float32
        np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, rtol=1e-5)
    assert roc_auc([3, 4], [1, 2]) == 1.0 and roc_auc([1], [1]) == 0.5 and roc_auc([1, 3], [2]) == 0.5


def test_an_agent_name_with_at_oracle_layers_oracle_perception():
    from splatsearch.agents import AgentFactory, is_agent_name, load_agent_config

    assert load_agent_config("splatsearch").backends.detector == "learned"
    oracle = load_agent_config("frontier_greedy@oracle")
    assert (oracle.backends.detector, oracle.backends.segmenter, oracle.recognition) == ("oracle", "oracle", "frame")
    assert is_agent_name("no_scs@oracle") and not is_agent_name("no_scs@nothing") and not is_agent_name("nothing")
    with pytest.raises(UserError, match="NAME@oracle"):
        AgentFactory("splatsearch@nothing")


def test_perception_soim_scores_the_shipped_segmenter_on_frames(frames_dir, tmp_path):
    from splatsearch.cli import main

    assert main(["perception", "soim", "--data", str(frames_dir), "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "soim.json").read_text())["frames"]
    assert result["frames"] == 12 and set(result["classes"]) == set(CLASSES[1:])
    for r in result["classes"].values():
        assert r["precision"] is None or 0 <= r["precision"] <= 1
        assert r["recall"] is None or 0 <= r["recall"] <= 1
    assert (tmp_path / "soim.md").read_text().startswith("# SOIM's learned segmenter")


def test_detections_match_instances_one_to_one_by_class_and_iou():
    from eval.soim import match_instances

    def m(x0, x1):
        a = np.zeros((10, 10), bool)
        a[:, x0:x1] = True
        return a

    truth = [("chair", m(0, 4)), ("table", m(5, 10))]
    pred = [Detection("chair", 1, (0, 0, 4, 10), m(0, 4)), Detection("chair", 1, (0, 0, 3, 10), m(0, 3)),
            Detection("chair", 1, (5, 0, 10, 10), m(5, 10)), Detection("table", 1, (6, 0, 10, 10), m(7, 10))]
    # the first chair matches (IoU 1); the second overlaps the same chair (used); the third is the table's
    # pixels under the wrong class; the table prediction has IoU 3/5 >= 0.5
    assert match_instances(pred, truth) == 2
    assert match_instances(pred, truth, min_iou=0.7) == 1


def test_datagen_frames_resumes_and_writes_its_manifest(tmp_path, capsys):
    from splatsearch.cli import main

    args = ["datagen", "frames", "--scenes", "0:2", "--out", str(tmp_path), "--set", "per_home=2"]
    assert main(args) == 0
    first = (tmp_path / "shard-000001.tar").stat().st_mtime_ns
    (tmp_path / "shard-000000.tar").write_bytes(b"cut short")  # home 0 is redone, home 1 kept
    assert main(args) == 0
    assert "1 of 2 homes already done" in capsys.readouterr().err
    assert (tmp_path / "shard-000001.tar").stat().st_mtime_ns == first
    assert len(list(iter_frames([tmp_path / "shard-000000.tar"]))) == 2
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["frames"] == 4 and manifest["homes"] == 2
    assert main([*args[:-1], "per_home=3"]) == 2  # another config in the same folder is refused


def test_perception_goal_class_scores_each_sigma_over_a_protocol_set(tmp_path, capsys):
    from splatsearch.cli import main

    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:2", "--per-scene", "1", "--seed", "0",
                 "--out", str(tmp_path / "eps" / "tune")]) == 0
    assert main(["perception", "goal-class", "--episodes", str(tmp_path / "eps"), "--splits", "val",
                 "--sigmas", "0.5,0.15", "--out", str(tmp_path / "gc")]) == 0
    result = json.loads((tmp_path / "gc" / "goal_class.json").read_text())["results"]["val"]
    assert [r["sigma"] for r in result] == [0.5, 0.15] and all(r["episodes"] == 2 for r in result)
    for r in result:
        assert r["wrong"] == sum(x["detected"] != x["category"] for x in r["rows"])
    table = [ln for ln in (tmp_path / "gc" / "goal_class.md").read_text().splitlines() if ln.startswith("| val |")]
    assert len(table) == 2 and table[0].endswith("| 0 (0 / 0 / 0) |")
    ids = (tmp_path / "gc" / "changed_val_sigma0.15.txt").read_text().split()
    assert ids == [a["episode"] for a, b in zip(result[0]["rows"], result[1]["rows"]) if a["detected"] != b["detected"]]
