"""FEM (paper IV.E): s_max = max_i E(I^g, I_i) and the tau_m decision."""

from __future__ import annotations

import numpy as np
import pytest

from perception_scenes import TRUTH, chair_frames
from splatsearch.fem import FEMConfig, object_score
from splatsearch.perception import make_matcher


class TableMatcher:
    """E(goal, view) read from the view's first pixel."""

    def correspondences(self, a, b) -> int:
        return int(b[0, 0, 0])


def _views(counts):
    v = np.zeros((len(counts), 8, 8, 3), np.uint8)
    v[:, 0, 0, 0] = counts
    return v


def test_s_max_is_the_best_view_and_tau_m_is_inclusive():
    goal = np.zeros((8, 8, 3), np.uint8)
    s = object_score(goal, _views([3, 60, 12]), TableMatcher(), FEMConfig(tau_m=60))
    assert (s.s_max, s.best_view, s.counts, s.match) == (60, 1, [3, 60, 12], True)
    assert not object_score(goal, _views([3, 59]), TableMatcher(), FEMConfig(tau_m=60)).match


def test_sift_scores_the_same_object_above_an_unrelated_one():
    _, frames, _ = chair_frames()
    sift = make_matcher("sift")
    rng = np.random.default_rng(1)
    noise = rng.integers(0, 255, size=(2, 120, 160, 3), dtype=np.uint8)
    same = object_score(frames[0].rgb, np.stack([noise[0], frames[0].rgb]), sift)
    other = object_score(frames[0].rgb, noise, sift)
    assert same.best_view == 1 and same.s_max > 50 and other.s_max < 10


def test_views_of_different_sizes_are_scored_each_with_its_mask():
    """NVSM's renders beside the whole robot frame (fem.view0): one list, one mask per view."""
    frame, view = np.zeros((6, 10, 3), np.uint8), np.zeros((8, 8, 3), np.uint8)
    frame[0, 0, 0], view[0, 0, 0] = 9, 4
    s = object_score(frame, [frame, view], TableMatcher(), FEMConfig(tau_m=9))
    assert (s.counts, s.best_view, s.match) == ([9, 4], 0, True)
    masks = [np.ones((6, 10), bool), np.ones((8, 8), bool)]
    assert object_score(frame, [frame, view], TableMatcher(), None, masks).counts == [9, 4]
    with pytest.raises(ValueError, match="one \\(H, W\\) per view"):
        object_score(frame, [frame, view], TableMatcher(), None, masks[::-1])


def test_bad_views_are_an_error():
    with pytest.raises(ValueError, match="views must be"):
        object_score(np.zeros((8, 8, 3), np.uint8), np.zeros((0, 8, 8, 3), np.uint8), TableMatcher())


def test_tau_m_calibration_separates_positive_from_negative_pairs():
    from splatsearch.fem import calibrate_tau_m

    c = calibrate_tau_m([80, 120, 95, 40], [3, 10, 0, 45])
    assert c.tau_m == 40 and c.precision == 0.8 and c.recall == 1.0  # F1 0.89 beats 0.86 at tau_m = 80
    assert calibrate_tau_m([80, 120, 95], [3, 10, 0, 45]).tau_m == 80  # separable: the lowest positive
    assert c.roc[0] == (0, 1.0, 1.0) and [t for t, _, _ in c.roc] == sorted(t for t, _, _ in c.roc)
    with pytest.raises(ValueError, match="positive and negative"):
        calibrate_tau_m([], [1])


def test_root_sift_is_the_square_root_of_the_l1_normalised_descriptor():
    from splatsearch.perception.sift import root_sift

    d = np.array([[1.0, 3.0, 0.0, 0.0], [4.0, 0.0, 0.0, 0.0]], np.float32)
    r = root_sift(d)
    np.testing.assert_allclose(r, [[0.5, np.sqrt(0.75), 0, 0], [1.0, 0, 0, 0]], rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, rtol=1e-6)  # Hellinger: unit L2 norm


def test_masks_keep_keypoints_on_the_object_only():
    from splatsearch.perception.sift import SiftMatcher

    _, frames, _ = chair_frames()
    img = frames[0].rgb
    left = np.zeros(img.shape[:2], bool)
    left[:, :60] = True
    m = SiftMatcher()
    kp_all, _ = m.features(img)
    kp_left, _ = m.features(img, mask=left)
    assert 0 < len(kp_left) < len(kp_all) and all(k.pt[0] < 60 for k in kp_left)
    with pytest.raises(ValueError, match="mask"):
        m.features(img, mask=left[:10])


def test_asift_on_the_goal_finds_more_keypoints_and_fem_uses_it():
    from splatsearch.fem import goal_features
    from splatsearch.perception.sift import SiftMatcher

    _, frames, _ = chair_frames()
    goal = frames[0].rgb
    plain, asift = SiftMatcher(), SiftMatcher(affine_goal=True)
    n_plain, n_asift = len(goal_features(goal, plain)[0]), len(goal_features(goal, asift)[0])
    assert n_asift > 2 * n_plain
    views = np.stack([frames[0].rgb, frames[1].rgb])
    s = object_score(goal, views, asift, goal_features=goal_features(goal, asift))
    assert s.counts[0] > 50  # the goal's own frame still matches through the simulated tilts


def test_on_object_masks_drop_correspondences_off_the_object():
    from splatsearch.perception.sift import SiftMatcher

    _, frames, _ = chair_frames()
    goal, views = frames[0].rgb, np.stack([frames[0].rgb])
    m = SiftMatcher()
    full = object_score(goal, views, m).s_max
    on = FEMConfig(on_object=True)
    none_on = object_score(goal, views, m, on, view_masks=np.zeros(views.shape[:3], bool)).s_max
    chair = TRUTH(frames[0]).instance == 1
    on_chair = object_score(goal, views, m, on, view_masks=chair[None]).s_max
    assert full > on_chair > 0 and none_on == 0
    assert object_score(goal, views, m, view_masks=chair[None]).s_max == full  # masks alone restrict nothing
    with pytest.raises(ValueError, match="view_masks"):
        object_score(goal, views, m, on, view_masks=chair[None, :10])
    with pytest.raises(ValueError, match="view_masks"):
        object_score(goal, views, m, on)
    with pytest.raises(ValueError, match="feature matcher"):
        object_score(goal, views, TableMatcher(), on, view_masks=chair[None])


def _object_image(colours, size=20):
    """A grey image with a (size/2)^2 object in its centre, striped in ``colours`` (RGB), and its mask."""
    image = np.full((size, size, 3), 128, np.uint8)
    mask = np.zeros((size, size), bool)
    q = size // 4
    mask[q:3 * q, q:3 * q] = True
    rows = np.array_split(np.arange(q, 3 * q), len(colours))
    for c, r in zip(colours, rows):
        image[r, q:3 * q] = c
    return image, mask


def test_object_appearance_is_the_bhattacharyya_coefficient_of_hue_saturation_histograms():
    from splatsearch.fem import object_appearance

    red, blue = (220, 30, 30), (30, 30, 220)
    (a, ma), (b, mb), (ab, mab) = _object_image([red]), _object_image([blue]), _object_image([red, blue])
    assert object_appearance(a, ma) @ object_appearance(a, ma) == pytest.approx(1.0)
    assert object_appearance(a, ma) @ object_appearance(b, mb) == pytest.approx(0.0)
    # half red, half blue against red: sum sqrt(p q) = sqrt(0.5 * 1)
    assert object_appearance(ab, mab) @ object_appearance(a, ma) == pytest.approx(np.sqrt(0.5))
    other_background = a.copy()
    other_background[~ma] = (20, 200, 20)
    assert object_appearance(other_background, ma) @ object_appearance(a, ma) == pytest.approx(1.0)  # mask only
    assert object_appearance(other_background) @ object_appearance(a) < 0.9  # without it the background counts
    assert not object_appearance(a, np.zeros_like(ma)).any()  # nothing to compare: similarity 0
    with pytest.raises(ValueError, match="mask"):
        object_appearance(a, ma[:5])


def test_the_appearance_gate_zeroes_views_of_another_looking_object():
    from splatsearch.fem import object_appearance

    red, blue = (220, 30, 30), (30, 30, 220)
    goal, goal_mask = _object_image([red])
    (vb, mb), (vr, mr) = _object_image([blue]), _object_image([red])
    views = np.stack([vb, vr])
    views[:, 0, 0, 0] = [30, 20]  # TableMatcher's E, on a background pixel
    masks = np.stack([mb, mr])
    gate = FEMConfig(tau_m=20, appearance_min=0.9)
    s = object_score(goal, views, TableMatcher(), gate, masks, goal_appearance=object_appearance(goal, goal_mask))
    assert (s.s_max, s.best_view, s.counts, s.match) == (20, 1, [0, 20], True)
    assert s.appearance == pytest.approx([0.0, 1.0])
    assert object_score(goal, views, TableMatcher(), FEMConfig(tau_m=20), masks).counts == [30, 20]  # gate off
    with pytest.raises(ValueError, match="view_masks"):
        object_score(goal, views, TableMatcher(), gate)


def test_a_view0_that_passes_the_gate_lets_every_view_be_matched():
    """``fem.appearance_view0``: view 0 (the robot's frame) passing the colour test admits renders whose
    colour shifted; when it fails, each view is gated on its own."""
    from splatsearch.fem import object_appearance

    red, blue = (220, 30, 30), (30, 30, 220)
    goal, goal_mask = _object_image([red])
    (vr, mr), (vb, mb) = _object_image([red]), _object_image([blue])
    ga = object_appearance(goal, goal_mask)
    gate = FEMConfig(tau_m=20, appearance_min=0.9, appearance_view0=True)
    views = np.stack([vr, vb, vb])  # view 0 red as the goal, two renders turned blue
    views[:, 0, 0, 0] = [5, 25, 30]
    masks = np.stack([mr, mb, mb])
    assert object_score(goal, views, TableMatcher(), gate, masks, goal_appearance=ga).counts == [5, 25, 30]
    per_view = FEMConfig(tau_m=20, appearance_min=0.9)
    assert object_score(goal, views, TableMatcher(), per_view, masks, goal_appearance=ga).counts == [5, 0, 0]
    views = np.stack([vb, vr, vb])  # view 0 fails: the red render alone passes
    views[:, 0, 0, 0] = [5, 25, 30]
    masks = np.stack([mb, mr, mb])
    assert object_score(goal, views, TableMatcher(), gate, masks, goal_appearance=ga).counts == [0, 25, 0]


def test_goal_pairs_pair_one_instance_as_positives_and_its_rivals_as_negatives(monkeypatch):
    """``perception calibrate``'s pairs (tau_m = 7 comes from them), checked against the object whose
    goal camera rendered each image: a positive is two images of one instance, a negative an image
    of it and one of another instance of its class, every rival once."""
    from eval.bench_perception import goal_pairs
    from splatsearch.sim import EmbeddedSimulator
    from splatsearch.sim.episode_generation import EpisodeGenerator

    camera_of, object_of = {}, {}  # image bytes -> camera pose; camera pose -> (object id, category)
    render, image_goals = EmbeddedSimulator.render, EpisodeGenerator.image_goals

    def recording_render(self, pose, K, size):
        r = render(self, pose, K, size)
        camera_of[r.rgb.tobytes()] = np.asarray(pose).tobytes()
        return r

    def recording_image_goals(self, obj):
        goals = image_goals(self, obj)
        object_of.update({g.pose_c2w().tobytes(): (obj.object_id, obj.category) for g in goals})
        return goals

    class PairMatcher:
        def __init__(self):
            self.pairs = []

        def correspondences(self, a, b) -> int:
            (ia, ca), (ib, cb) = (object_of[camera_of[x.tobytes()]] for x in (a, b))
            self.pairs.append((ia, ib, ca, cb, a.tobytes() == b.tobytes()))
            return 100 if ia == ib else 1

    monkeypatch.setattr(EmbeddedSimulator, "render", recording_render)
    monkeypatch.setattr(EpisodeGenerator, "image_goals", recording_image_goals)
    matcher = PairMatcher()
    pos, neg = goal_pairs(["embedded/val/0"], "val", 0, matcher)
    assert pos and neg and set(pos) == {100} and set(neg) == {1}
    partners, category = {}, {}
    for a, b, ca, cb, same_image in matcher.pairs:
        assert not same_image and ca == cb
        partners.setdefault(a, []).append(b)
        category[a] = ca
    for a, bs in partners.items():  # one positive, then each rival of its class once
        assert bs[0] == a and sorted(bs[1:]) == sorted(i for i in partners if i != a and category[i] == category[a])
    assert len(pos) == len(partners) and len(neg) == sum(len(b) - 1 for b in partners.values())
