"""The recognition lab's metrics (eval/recognition.py) against hand-computed rows."""

from __future__ import annotations

import math

import numpy as np

from eval.recognition import (
    LabGoal,
    LabObject,
    _true_entry,
    choice_markdown,
    fpr_against_reference,
    fpr_markdown,
    pitch_markdown,
    summarize,
    sweep_markdown,
)


def _row(true, rival, rivals=1, source="hybrid", matcher="asift"):
    return {"episode": "e", "category": "chair", "source": source, "matcher": matcher, "true": true,
            "rival": rival, "rivals": rivals}


def test_ranked_first_tpr_and_fpr_by_hand():
    rows = [_row(20, 3), _row(9, 9), _row(0, 0), _row(16, 30), _row(12, None, rivals=0)]
    (t,) = summarize(rows, {"asift": 15})
    assert (t["goals"], t["with_rivals"]) == (5, 4)
    assert t["rank1"] == 0.25  # only 20 > 3; a tie (9, 9) and 0 > 0 are not wins; no-rival goals are left out
    assert t["tpr"] == 2 / 5  # 20 and 16 reach 15, over every goal
    assert t["fpr"] == 1 / 4  # the rival at 30, over goals with rivals
    (t7,) = summarize(rows, {"asift": 7})
    assert (t7["tpr"], t7["fpr"]) == (4 / 5, 2 / 4)


def test_the_threshold_sweep_is_tpr_and_fpr_at_each_tau_m():
    rows = [_row(20, 3), _row(9, 9), _row(0, 0), _row(16, 30), _row(12, None, rivals=0), _row(9, 1, source="frames")]
    lines = sweep_markdown(rows, thresholds=[7, 15], sources=("hybrid", "frames")).splitlines()
    assert lines[2] == "| source | matcher | 7 | 15 |"
    assert lines[4] == "| hybrid | asift | 0.800 / 0.500 | 0.400 / 0.250 |"
    assert lines[5] == "| frames | asift | 1.000 / 0.000 | 0.000 / 0.000 |"


def test_the_choice_is_tpr_minus_fpr_averaged_over_frames_and_hybrid():
    rows = [_row(20, 3), _row(9, 9), _row(0, 0), _row(16, 30), _row(12, None, rivals=0), _row(9, 1, source="frames"),
            _row(12, 2, source="frames", matcher="b"), _row(12, 2, matcher="b")]
    lines = choice_markdown(rows, thresholds=[7, 15]).splitlines()
    assert lines[2] == "| matcher | 7 | 15 |"
    # asift at 7: hybrid 0.8 - 0.5, frames 1 - 0 -> 0.65; at 15: (0.4 - 0.25 + 0 - 0) / 2; b: 1 at 7, 0 at 15
    assert lines[4] == "| asift | 0.650 | 0.075 |"
    assert lines[5] == "| b | **1.000** | 0.000 |"


def test_the_fpr_is_compared_with_sift_on_frames_at_tau_7_paired_by_goal():
    """Goals g0..g4 with rivals (g5 has none): SIFT on frames is false at 7 on g0 and g1; hybrid ASIFT at
    10 is false on g1 and g2 (g4's rival 9 stays under). Paired over g0..g4: 2/5 - 2/5 = 0, one goal each."""
    ref = [_row(0, r, source="frames", matcher="sift") | {"episode": f"g{i}"} for i, r in enumerate([7, 8, 1, 0, 6])]
    own = [_row(0, r, source="hybrid", matcher="asift") | {"episode": f"g{i}"} for i, r in enumerate([3, 12, 10, 0, 9])]
    rows = ref + own + [_row(0, None, 0, "hybrid", "asift") | {"episode": "g5"}]
    (c,) = fpr_against_reference(rows, {"asift": 10, "sift": 10})
    assert (c["source"], c["matcher"], c["difference"].n) == ("hybrid", "asift", 5)
    assert (c["fpr"], c["reference_fpr"], c["difference"].mean) == (0.4, 0.4, 0.0)
    assert (c["only_this"], c["only_reference"]) == (1, 1)
    assert c["difference"].low < 0 < c["difference"].high
    (c11,) = fpr_against_reference(rows, {"asift": 11, "sift": 10})  # g2's 10 is no longer false
    assert c11["difference"].mean == -0.2 and (c11["only_this"], c11["only_reference"]) == (0, 1)
    assert "| hybrid | asift | 11 | 5 | 0.200 | 0.400 | -0.200 [" in fpr_markdown([c11])


def test_summaries_are_per_source_and_matcher():
    rows = [_row(5, 1, source="map"), _row(1, 5, source="frames"), _row(1, 5, source="map", matcher="sift")]
    table = summarize(rows, {"asift": 3, "sift": 3})
    got = {(t["source"], t["matcher"]): t["rank1"] for t in table}
    assert got == {("map", "asift"): 1.0, ("frames", "asift"): 0.0, ("map", "sift"): 0.0}
    assert math.isnan(summarize([_row(5, None, rivals=0)], {"asift": 3})[0]["rank1"])


def test_the_true_entry_is_the_nearest_same_class_object_within_0_75_m():
    def obj(i, cat, x):
        return LabObject(i, cat, np.array([x, 0.0, 0.0]), np.zeros((1, 3)), None, [])

    objects = [obj(0, "chair", 0.0), obj(1, "chair", 2.0), obj(2, "sofa", 1.9)]
    goal = LabGoal("e", "chair", np.array([1.8, 0.0, 0.0]), np.zeros((4, 4, 3), np.uint8), None)
    true, same = _true_entry(goal, objects)
    assert true.index == 1 and [o.index for o in same] == [0, 1]
    far = LabGoal("e", "chair", np.array([1.0, 0.0, 0.0]), goal.image, None)
    assert _true_entry(far, objects)[0] is None  # 1 m from either chair: never mapped


def test_the_lab_gates_each_view_by_appearance_as_fem_does():
    """A gated variant zeroes E of the frame whose object is another colour, and the frames' masks are
    SOIM's grown by NVSM's dilation (3 px): a mask on the red chair's one blue stripe reads red (6 of 7
    rows), as the goal's does."""
    from eval.recognition import _HomeScorer

    class PixelMatcher:  # E = the view's first pixel's red value; features are the image itself
        root = False

        def features(self, image, name, mask=None):
            return image

        def correspondences_of(self, fg, fv):
            return int(fv[0, 0, 0])

    def frame(colour, e, stripe=None):
        image = np.full((20, 20, 3), 128, np.uint8)
        image[4:16, 4:16] = colour
        if stripe is not None:
            image[10, 4:16] = stripe
        image[0, 0] = (e, 128, 128)
        mask = np.zeros((20, 20), bool)
        mask[10, 7:13] = True  # a strip of the object: grown 3 px it is rows 7-13, columns 4-15, still inside it
        return image, mask

    red, blue = (220, 30, 30), (30, 30, 220)
    goal_image, goal_mask = frame(red, 0)
    goal = LabGoal("e", "chair", np.zeros(3), goal_image, goal_mask)
    o = LabObject(0, "chair", np.zeros(3), np.zeros((1, 3)), None, [frame(blue, 40), frame(red, 25, stripe=blue)])
    scorer, m = _HomeScorer({}), PixelMatcher()
    assert scorer.counts("asift", m, scorer.goal("asift", m, goal), o, "frames")[1] == [40, 25]
    assert scorer.counts("asift_colour", m, scorer.goal("asift_colour", m, goal), o, "frames")[1] == [0, 25]
    # asift_colour_v0: a rendered source's view 0 passing admits its blue render; frames are scored alone
    (r0, m0), (b1, m1) = frame(red, 25), frame(blue, 40)
    o = LabObject(0, "chair", np.zeros(3), np.zeros((1, 3)), None, [(r0, m0), (b1, m1)])
    scorer = _HomeScorer({0: {"hybrid": (np.stack([r0, b1]), np.stack([m0, m1]), None)}}, view0="crop")
    side = scorer.goal("asift_colour_v0", m, goal)
    assert scorer.counts("asift_colour_v0", m, side, o, "hybrid")[1] == [25, 40]
    assert scorer.counts("asift_colour", m, scorer.goal("asift_colour", m, goal), o, "hybrid")[1] == [25, 0]
    assert scorer.counts("asift_colour_v0", m, side, o, "frames")[1] == [25, 0]


def test_rendered_sources_share_the_whole_reference_frame_as_view_0():
    """--view0 frame (the agent's fem.view0): view 0 of every rendered source is the object's whole
    reference frame with its mask grown 3 px; --view0 crop keeps NVSM's crop; frames are unchanged."""
    from eval.recognition import _object_views
    from splatsearch.soim import ReferenceView

    frame = np.full((12, 16, 3), 7, np.uint8)
    mask = np.zeros((12, 16), bool)
    mask[6, 8] = True
    ref = ReferenceView(frame, mask, np.eye(4), np.eye(3))
    crops, masks = np.zeros((3, 8, 8, 3), np.uint8), np.zeros((3, 8, 8), bool)
    views = {0: {"hybrid": (crops, masks, masks)}}
    o = LabObject(0, "chair", np.zeros(3), np.zeros((1, 3)), ref, [(frame, mask)])
    imgs, ms = _object_views(o, views, "hybrid", "frame")
    assert imgs[0] is frame and ms[0].sum() == 49 and len(imgs) == 3 and imgs[1].shape == (8, 8, 3)
    imgs, ms = _object_views(o, views, "hybrid", "crop")
    assert imgs[0].shape == (8, 8, 3) and not ms[0].any()
    assert _object_views(o, views, "frames", "frame")[0] == [frame]


def test_vcicn_completes_the_map_and_hybrid_views_as_new_sources_cached_per_checkpoint(tmp_path):
    """--vcicn: each object's map and hybrid views come back completed (known pixels kept, holes filled) as
    sources map+vcicn and hybrid+vcicn; a second call reads the cache, and the cache key follows the weights."""
    import pickle
    import shutil

    from eval.recognition import checkpoint_tag, inpaint_home, sources_of
    from splatsearch.agents import shipped_vcicn

    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (3, 64, 64, 3), dtype=np.uint8)
    missing = np.zeros((3, 64, 64), bool)
    missing[1:, 20:44, 20:44] = True
    images[missing] = 0
    objects = np.zeros((3, 64, 64), bool)
    views = {4: {"poses": None, "radius": 1.5, "occluded": None, **{s: (images, objects, missing) for s in
                                                                   ("map", "reprojection", "hybrid", "simulator")}}}
    explore, views_path = tmp_path / "explore" / "home.pkl", tmp_path / "views" / "default" / "home.pkl"
    for p, obj in ((explore, {"objects": [LabObject(4, "chair", None, None, None, [])]}), (views_path, views)):
        p.parent.mkdir(parents=True)
        p.write_bytes(pickle.dumps(obj))
    ckpt = tmp_path / "vcicn"
    shutil.copytree(shipped_vcicn(), ckpt)
    tag = checkpoint_tag(ckpt)
    out = inpaint_home((explore, views_path, str(ckpt), tag))
    assert out == tmp_path / "views" / f"default+{tag}" / "home.pkl"
    done = pickle.loads(out.read_bytes())
    assert sources_of(done) == ("frames", "map", "reprojection", "hybrid", "simulator", "map+vcicn", "hybrid+vcicn")
    for source in ("map+vcicn", "hybrid+vcicn"):
        filled, masks, holes = done[4][source]
        assert filled.shape == images.shape and np.array_equal(holes, missing)
        assert np.array_equal(filled[~missing], images[~missing])  # known pixels kept
        assert filled[missing].mean() > 5  # the holes were black; VCICN drew something there
    written = out.stat().st_mtime_ns
    assert inpaint_home((explore, views_path, str(ckpt), tag)) == out and out.stat().st_mtime_ns == written
    (ckpt / "model_index.json").write_text((ckpt / "model_index.json").read_text() + " ")
    assert checkpoint_tag(ckpt) != tag


def test_ranked_first_by_goal_pitch_band_by_hand():
    """Issue 51's ceiling is read by how far the goal image looks down: < 30, 30-50 and > 50 degrees. Per band,
    the ranked-first share over goals with rivals; a band without goals is -, rows of old caches (no pitch) are
    left out."""
    rows = [{**_row(20, 3), "pitch": 10.0}, {**_row(5, 9), "pitch": 25.0}, {**_row(12, 2), "pitch": 40.0},
            {**_row(8, 1), "pitch": 30.0}, {**_row(1, 0), "pitch": None}]
    text = pitch_markdown(rows, {"asift": 7})
    assert "| source | matcher | < 30 (goals) | 30-50 (goals) | > 50 (goals) |" in text
    assert "| hybrid | asift | 0.667 (3) | 1.000 (1) | - |" in text  # 20 > 3 and 8 > 1 won, 5 < 9 lost; 12 > 2
    assert pitch_markdown([{**_row(1, 0), "pitch": None}], {"asift": 7}) == ""


def test_paired_ranked_first_against_frames_by_hand():
    """Issue 51's stop rule: perfect views against the robot's frames, paired per goal, over all goals and the
    steep ones (> 30 degrees down); goals without rivals are left out."""
    from eval.recognition import paired_markdown

    def goal(ep, pitch, frames, sim):
        return [{**_row(*frames, source="frames"), "episode": ep, "pitch": pitch},
                {**_row(*sim, source="simulator"), "episode": ep, "pitch": pitch}]

    rows = (goal("a", 40.0, (3, 5), (9, 2)) + goal("b", 45.0, (0, 0), (4, 1)) + goal("c", 20.0, (8, 1), (2, 6))
            + goal("d", 60.0, (7, 2), (7, 1)) + goal("e", 50.0, (1, None), (9, None)))
    for r in rows[-2:]:
        r["rivals"] = 0
    text = paired_markdown(rows)
    # a, b won by the views; c lost; d ranked first on both; e has no rival
    assert "| simulator | asift | 4 | +0.250 | 2 / 1 | 1.000 | 3 | +0.667 | 2 / 0 | 0.500 |" in text
    assert paired_markdown([r for r in rows if r["source"] == "frames"]) == ""


def test_the_goal_camera_source_sees_each_candidate_from_the_goal_camera_moved_by_its_offset():
    """The bound of any NVSM: the true entry rendered from the goal camera itself, a rival from the same
    camera moved by the rival's offset from the true entry, both at NVSM's size and field of view."""
    from agent_scenes import small_sim
    from eval.recognition import GOAL_CAMERA, _goal_camera_views, _object_views
    from splatsearch import geometry
    from splatsearch.nvsm import NVSMConfig, hemisphere_poses
    from splatsearch.perception.oracle import OracleViews
    from splatsearch.soim import ReferenceView

    sim = small_sim()
    chairs = [o for o in sim.objects() if o.category == "chair"]
    centres = [np.array(o.center) for o in chairs]
    pose = hemisphere_poses(centres[0], [225.0], 1.2, [45.0])[0]  # inside the room for both chairs
    goal = LabGoal("embedded/test/0#0", "chair", centres[0], np.zeros((8, 8, 3), np.uint8), None, 40.0, pose)
    ref = ReferenceView(np.zeros((8, 8, 3), np.uint8), np.ones((8, 8), bool), np.eye(4), np.eye(3))
    objects = [LabObject(i, "chair", c + 0.05, c[None] + np.zeros((1, 3)), ref, []) for i, c in enumerate(centres)]
    views = {0: {}, 1: {}}
    cfg = NVSMConfig()
    _goal_camera_views({"goals": [goal], "objects": objects}, views, OracleViews(sim), cfg)
    K = geometry.intrinsics_from_hfov(cfg.image_size, cfg.image_size, cfg.hfov_deg)
    size = (cfg.image_size, cfg.image_size)
    assert np.array_equal(views[0][GOAL_CAMERA][goal.episode][0], sim.render(pose, K, size).rgb)
    moved = pose.copy()
    moved[:3, 3] += centres[1] - centres[0]
    assert np.array_equal(views[1][GOAL_CAMERA][goal.episode][0], sim.render(moved, K, size).rgb)
    c = cfg.image_size // 2
    assert sim.render(moved, K, size).instance[c, c] == chairs[1].object_id  # the rival, centred as the goal was
    imgs, masks = _object_views(objects[1], views, GOAL_CAMERA, "frame", goal)
    assert len(imgs) == 2 and imgs[0] is ref.rgb and masks[1].shape == size
    from eval.recognition import sources_of

    # a home whose first object is of no goal's class still scores the goal camera's views of the others
    assert sources_of({9: {"poses": None, "simulator": ()}, **views}) == ("frames", "simulator", GOAL_CAMERA)
