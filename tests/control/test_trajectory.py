"""coopctl.control.trajectory: the pose error the controllers' motion tasks use."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.control.trajectory import pose_error
from coopctl.model.pose import Pose

_floats = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.tuples(_floats, _floats, _floats), st.tuples(_floats, _floats, _floats))
def test_the_planar_pose_error_is_pose_minus_to_the_bit(ref: tuple[float, ...],
                                                        pose: tuple[float, ...]) -> None:
    """The planar fast path gives Pose.minus's numbers exactly, the heading wrapped."""
    a = pose_error(np.array(ref), np.array(pose))
    b = Pose.of(np.array(ref), 3).minus(np.array(pose))
    np.testing.assert_array_equal(a, b)
    assert -np.pi <= a[2] < np.pi


def test_the_planar_pose_error_of_headings_a_turn_apart_is_zero() -> None:
    e = pose_error(np.array([1.0, 2.0, 0.25 + 2 * np.pi]), np.array([1.0, 2.0, 0.25]))
    np.testing.assert_allclose(e, 0.0, atol=1e-15)


def test_a_spatial_pose_error_is_the_rotation_log() -> None:
    ref, pose = np.eye(4), np.eye(4)
    ref[:3, 3] = [0.1, 0.0, -0.2]
    c, s = np.cos(0.3), np.sin(0.3)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_allclose(pose_error(ref, pose), [0.1, 0.0, -0.2, 0.0, 0.0, -0.3],
                               atol=1e-15)
