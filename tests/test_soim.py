"""SOIM (paper IV.B): centroids, merging, the f_O trigger, bad detections; no ground truth read."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from perception_scenes import TRUTH, chair_frames, ideal_map, observe, orbit_pose
from splatsearch import geometry
from splatsearch.gaussians.online_map import OnlineGaussianMap
from splatsearch.perception import Detection, make_detector, make_segmenter
from splatsearch.soim import ObjectDatabase, SOIMConfig


def _segmented(obs, classes=("chair",)):
    """The observation and its oracle detections, segmented."""
    dets = make_segmenter("oracle", ground_truth=TRUTH).segment(
        obs, make_detector("oracle", ground_truth=TRUTH).detect(obs, classes))
    return obs, dets


def _feed(db, frames, gmap, classes=("chair",)):
    out = []
    for obs in frames:
        obs, dets = _segmented(obs, classes)
        out.append(db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, gmap))
    return out


def test_centroid_of_a_known_object_is_its_centre():
    sim, frames, gmap = chair_frames()
    true = np.asarray(sim.scene.object(1).center)
    db = ObjectDatabase()
    _feed(db, frames, ideal_map(frames))
    (entry,) = db.entries
    assert entry.centroid_from_gaussians and len(entry.gaussian_ids) > 100
    # surfaces seen from four sides: only the unseen bottom biases the mean (upwards)
    assert np.linalg.norm(entry.centroid[[0, 2]] - true[[0, 2]]) < 0.03
    assert abs(entry.centroid[1] - true[1]) < 0.05
    # the small online map (1 iteration per frame) is sparser on the faces seen later
    db = ObjectDatabase()
    _feed(db, frames, gmap)
    assert db.entries[0].centroid_from_gaussians
    assert np.linalg.norm(db.entries[0].centroid - true) < 0.2


def test_sightings_of_one_object_merge_and_two_chairs_stay_apart():
    sim, frames, gmap = chair_frames()
    db = ObjectDatabase()
    sightings = _feed(db, frames, gmap)
    assert len(db) == 1 and db.entries[0].sightings == 4
    assert [s[0].merged for s in sightings] == [False, True, True, True]
    both = observe(sim, geometry.look_at([3.0, 1.0, -1.0], [3.0, 0.4, 1.5]))
    obs, dets = _segmented(both)
    assert len(dets) == 2
    db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, ideal_map([both]))
    assert len(db) == 2 and [e.category for e in db.entries] == ["chair", "chair"]
    c1, c2 = (np.asarray(sim.scene.object(i).center) for i in (1, 2))
    assert np.linalg.norm(db.entries[0].centroid - c1) < 0.25
    assert np.linalg.norm(db.entries[1].centroid - c2) < 0.25


def test_nvsm_is_due_every_f_O_new_viewpoints():
    sim, frames, gmap = chair_frames()
    center = np.asarray(sim.scene.object(1).center)
    near_first = observe(sim, orbit_pose(center, 5.0))  # 0.14 m and 5 deg from the first: not distinct
    db = ObjectDatabase(SOIMConfig(f_O=2))
    sightings = _feed(db, [frames[0], near_first, *frames[1:]], gmap)
    assert [s[0].new_viewpoint for s in sightings] == [True, False, True, True, True]
    assert [s[0].nvsm_due for s in sightings] == [False, False, True, False, True]
    assert len(db.entries[0].positions) == 4


def test_bad_detections_are_skipped_with_a_reason():
    _, frames, gmap = chair_frames()
    obs, (det,) = _segmented(frames[0])
    empty = Detection("chair", 1.0, det.box, np.zeros_like(det.mask))
    behind = dataclasses.replace(det)  # its pixels have no valid depth (behind the camera / out of range)
    depth = obs.depth.copy()
    depth[det.mask] = -1.0
    wrong = Detection("chair", 1.0, det.box, det.mask[:10])
    db = ObjectDatabase()
    out = db.observe(obs.rgb, depth, obs.K, obs.pose_c2w, [empty, behind, wrong], gmap)
    assert [s.entry for s in out] == [None, None, None] and len(db) == 0
    assert out[0].skipped == "empty mask"
    assert "no valid depth" in out[1].skipped and "wrong shape" in out[2].skipped


def test_no_gaussians_near_falls_back_to_the_points():
    _, frames, _ = chair_frames()
    obs, dets = _segmented(frames[0])
    db = ObjectDatabase()
    (s,) = db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, OnlineGaussianMap())
    assert not s.entry.centroid_from_gaussians and len(s.entry.gaussian_ids) == 0
    np.testing.assert_allclose(s.entry.centroid, s.entry.points.mean(axis=0))


def test_mismatched_depth_is_an_error():
    _, frames, gmap = chair_frames()
    obs, dets = _segmented(frames[0])
    with pytest.raises(ValueError, match="differ in size"):
        ObjectDatabase().observe(obs.rgb, obs.depth[:10], obs.K, obs.pose_c2w, dets, gmap)


def test_a_mask_bled_onto_the_floor_keeps_only_the_object_above_it():
    """A mask grown 15 px over the floor around a chair stretches its points out over the floor; given the floor's
    height, SOIM drops the points below ``floor_clearance_m`` (issue 28), and a mask of floor alone is skipped."""
    import cv2

    sim, frames, gmap = chair_frames()
    box_lo, box_hi = (np.asarray(v)[[0, 2]] for v in (sim.scene.object(1).box_min, sim.scene.object(1).box_max))
    obs, (det,) = _segmented(frames[0])
    bled = cv2.dilate(det.mask.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
    bled_det = dataclasses.replace(det, mask=bled)

    def outside(entry):  # metres of each point's (x, z) beyond the chair's box
        xz = entry.points[:, [0, 2]]
        return np.linalg.norm(np.maximum(np.maximum(box_lo - xz, xz - box_hi), 0.0), axis=1)

    (plain,) = ObjectDatabase().observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, [bled_det], gmap)
    (kept,) = ObjectDatabase().observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, [bled_det], gmap, floor_y=0.0)
    assert outside(plain.entry).max() > 0.2 and plain.entry.points[:, 1].min() < 0.05
    assert kept.entry.points[:, 1].min() >= 0.1 and outside(kept.entry).max() < 0.1
    ring = bled & ~cv2.dilate(det.mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # floor, here
    only_floor = dataclasses.replace(det, mask=ring)
    (s,) = ObjectDatabase().observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, [only_floor], gmap, floor_y=0.0)
    assert s.entry is None and s.skipped == "only floor in the mask"
