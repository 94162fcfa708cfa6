"""Shared helpers of geometry and the top-down grid against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch import geometry
from splatsearch.mapping.grid import disk_mask


@pytest.mark.parametrize("yaw", [0.0, 0.5, -2.0, math.pi / 2])
def test_the_yaw_of_a_camera_pose_is_the_yaw_it_was_made_with(yaw):
    assert geometry.yaw_from_pose(geometry.camera_pose([1.0, 0.0, 2.0], yaw, 0.9)) == pytest.approx(yaw)


def test_hfov_of_a_pinhole_in_radians():
    K = geometry.intrinsics_from_hfov(320, 240, 90.0)
    assert geometry.hfov_from_intrinsics(K, 320) == pytest.approx(math.pi / 2)


def test_a_disk_of_radius_one_is_a_plus_and_radius_zero_one_cell():
    np.testing.assert_array_equal(disk_mask(1), [[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    np.testing.assert_array_equal(disk_mask(0), [[1]])
    assert disk_mask(3).sum() == 29  # cells with r^2 + c^2 <= 9
