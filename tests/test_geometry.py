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


def test_the_nearest_instance_is_of_the_class_and_nearest_in_the_dimensions_given():
    from types import SimpleNamespace as O

    from splatsearch.task import nearest_instance

    objs = [O(category="chair", center=(0.0, 5.0, 0.0)), O(category="chair", center=(1.0, 0.0, 1.0)),
            O(category="sofa", center=(0.0, 0.0, 0.0))]
    assert nearest_instance(objs, "chair", (0.0, 0.0, 0.0)) is objs[1]  # 1.41 m against 5 m in 3-D
    assert nearest_instance(objs, "chair", (0.0, 0.0), lambda o: (o.center[0], o.center[2])) is objs[0]  # top-down
    assert nearest_instance(objs, "tv", (0.0, 0.0, 0.0)) is None
