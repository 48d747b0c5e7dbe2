"""The state from the encoders: the closure estimator."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import coopctl
from coopctl.control.kinematic_estimate import KinematicEstimator, grasp_support
from coopctl.model.arms import Arm
from tests.conftest import shipped

#: Hypothesis as the project's fuzz tests run it: the same draws on every machine and run
#: (``COOPCTL_FUZZ_RANDOM=1`` explores new ones).
DRAWS = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck),
                 database=None, derandomize=not os.environ.get("COOPCTL_FUZZ_RANDOM"))

# Round-trip tolerances, measured over 300 seeded draws of the ranges below and bounded
# with >= 10x margin.  Planar (closed-form IK, round-off only): pose 1.8e-15, twist
# 6.1e-15, q_e 5.0e-16, qd_e 2.6e-15.  Spatial: the drawn state's own joints come from
# Newton IK converged to 1e-12, which sets the pose error (2.0e-13); twist 3.7e-15.
POSE_TOL = {3: 2e-14, 6: 3e-12}
TWIST_TOL = 1e-13
ELASTIC_TOL = {"q_e": 1e-14, "qd_e": 5e-14}


def _draw_state(system: coopctl.CooperativeSystem, u: list[float]) -> coopctl.SystemState:
    """A moving state from 20 numbers in [-1, 1]: +-3 cm, +-0.15 rad about nominal,
    twist +-0.5 m/s and rad/s, q_e +-5e-3 (+-5 mm at the paper object's nodes), qd_e
    +-0.1 /s."""
    u_arr = np.asarray(u)
    n = system.n_elastic
    if system.dim == 3:
        pose = system.nominal_pose + u_arr[:3] * np.array([0.03, 0.03, 0.15])
    else:
        pose = np.array(system.nominal_pose, dtype=float)
        pose[:3, 3] += 0.03 * u_arr[:3]
        pose[:3, :3] = pin.exp3(0.15 * u_arr[3:6]) @ pose[:3, :3]
    twist = 0.5 * u_arr[6:6 + system.dim]
    q_e, qd_e = 5e-3 * u_arr[12:12 + n], 0.1 * u_arr[16:16 + n]
    return system.state_at(pose, twist, q_e, qd_e)


UNIT = st.lists(st.floats(-1.0, 1.0), min_size=20, max_size=20)


@pytest.mark.parametrize("name", ["paper_rigid", "paper_articulated", "three_arm_spatial"])
def test_exact_readings_give_the_state_back(name: str) -> None:
    """Exact encoder positions and joint rates at a moving state give its pose, twist (and
    q_e, qd_e) back, from the nominal state as the warm start (tolerances above)."""
    system = shipped(name)
    est = KinematicEstimator(system)

    @DRAWS
    @given(UNIT)
    def check(u: list[float]) -> None:
        true = _draw_state(system, u)
        got = est.estimate(true.arm_q, true.arm_qd, system.nominal_state)
        assert np.abs(got.placement.minus(true.placement)).max() < POSE_TOL[system.dim]
        assert np.abs(got.twist - true.twist).max() < TWIST_TOL
        if system.n_elastic:
            assert np.abs(got.q_e - true.q_e).max() < ELASTIC_TOL["q_e"]
            assert np.abs(got.qd_e - true.qd_e).max() < ELASTIC_TOL["qd_e"]
        for q_got, q_true in zip(got.arm_q, true.arm_q, strict=True):
            np.testing.assert_allclose(q_got, q_true, atol=1e-9)

    check()


def test_articulated_with_one_arm_off_is_refused_naming_it() -> None:
    """paper_articulated: one planar grasp fixes 3 of the 6 coordinates (pose and 3
    elastic): refused, naming the arm; one joint off drops its arm too (its grasp frame
    needs every joint), and the message names that joint."""
    system = shipped("paper_articulated")
    with pytest.raises(coopctl.ConfigError,
                       match=r"plant\.sensors\.encoders: the read grasps fix 3 of the "
                             r"object's 6 .*'arm2' \(joints \[0, 1, 2\] off\)"):
        KinematicEstimator(system, [True, False])
    with pytest.raises(coopctl.ConfigError, match=r"'arm1' \(joints \[1\] off\)"):
        KinematicEstimator(system, [[True, False, True], True])
    with pytest.raises(coopctl.ConfigError, match=r"plant\.sensors\.encoders: 1 entries"):
        KinematicEstimator(system, [True])


@pytest.mark.parametrize("name", ["paper_rigid", "three_arm_spatial"])
def test_rigid_object_from_one_arm(name: str) -> None:
    """A rigid object needs one full grasp: with only the first arm read (the others'
    readings None, or NaN on a joint) pose and twist come back as with all arms."""
    system = shipped(name)
    n = len(system.arms)
    est = KinematicEstimator(system, [True] + [False] * (n - 1))
    true = _draw_state(system, list(np.linspace(-0.9, 0.8, 20)))
    off = [true.arm_q[0]] + [None] * (n - 1)
    rates = [true.arm_qd[0]] + [None] * (n - 1)
    got = est.estimate(off, rates, system.nominal_state)
    assert np.abs(got.placement.minus(true.placement)).max() < POSE_TOL[system.dim]
    assert np.abs(got.twist - true.twist).max() < TWIST_TOL
    # A NaN joint on the other arms (all encoders configured): those arms drop out.
    nan_q = [q.copy() for q in true.arm_q]
    for q in nan_q[1:]:
        q[1] = np.nan
    got = KinematicEstimator(system).estimate(nan_q, list(true.arm_qd), system.nominal_state)
    assert np.abs(got.placement.minus(true.placement)).max() < POSE_TOL[system.dim]
    with pytest.raises(coopctl.ConfigError, match="no arm's grasp frame"):
        est.estimate([None] * n, [None] * n, system.nominal_state)


def test_grasp_support_leaves_out_joints_after_the_grasp_frame() -> None:
    """The paper arm's grasp frame depends on all three joints; a frame on link 2 on the
    first two only, so an estimator would read that arm with joint 3's encoder off."""
    arm = shipped("paper_rigid").arms[0]
    assert grasp_support(arm).tolist() == [True, True, True]
    on_link2 = Arm(arm.name, arm.model, "arm1_link2", arm.actuated)
    assert grasp_support(on_link2).tolist() == [True, True, False]
