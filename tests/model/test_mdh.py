"""Modified-DH tables as Pinocchio models."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import coopctl
from coopctl.model.mdh import MDHRow, khalil_inertia, mdh_transform


def test_paper_arm_forward_kinematics_closed_form() -> None:
    """Planar 3R of Table I: grasp at base + sum of l_k (cos, sin) of cumulated angles."""
    rows = [MDHRow(0, XX=1, YY=1, ZZ=1, M=1), MDHRow(0, d=0.5, XX=1, YY=1, ZZ=1, M=1),
            MDHRow(0, d=0.5, XX=1, YY=1, ZZ=1, M=1), MDHRow(2, d=0.2)]
    model, grasp = coopctl.build_mdh_model(rows, pin.SE3(np.eye(3), np.array([1.2, 0, 0])),
                                           np.array([0, -9.81, 0]), "arm")
    data = model.createData()
    q = np.array([0.3, -1.1, 0.7])
    pin.framesForwardKinematics(model, data, q)
    p = data.oMf[model.getFrameId(grasp)].translation
    a1, a2, a3 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    # Frame 2 sits 0.5 m along x1 (d2), frame 3 0.5 m along x2, the tool 0.2 m along x3.
    x = 1.2 + 0.5 * np.cos(a1) + 0.5 * np.cos(a2) + 0.2 * np.cos(a3)
    y = 0.5 * np.sin(a1) + 0.5 * np.sin(a2) + 0.2 * np.sin(a3)
    np.testing.assert_allclose(p, [x, y, 0.0], atol=1e-14)


def test_transform_order() -> None:
    """Rot_z(gamma) Trans_z(b) Rot_x(alpha) Trans_x(d) Rot_z(theta) Trans_z(r)."""
    row = MDHRow(0, gamma=0.3, b=0.2, alpha=-0.7, d=0.4, theta=0.1, r=0.25)
    t = mdh_transform(row, 0.5)
    rz = lambda a: pin.utils.rotate("z", a)  # noqa: E731
    rx = lambda a: pin.utils.rotate("x", a)  # noqa: E731
    expect = (pin.SE3(rz(0.3), np.zeros(3)) * pin.SE3(np.eye(3), np.array([0, 0, 0.2]))
              * pin.SE3(rx(-0.7), np.zeros(3)) * pin.SE3(np.eye(3), np.array([0.4, 0, 0]))
              * pin.SE3(rz(0.6), np.zeros(3)) * pin.SE3(np.eye(3), np.array([0, 0, 0.25])))
    np.testing.assert_allclose(t.homogeneous, expect.homogeneous, atol=1e-15)


def test_khalil_inertia_parallel_axis() -> None:
    """First moments move the centre of mass; the tensor is shifted back to it."""
    row = MDHRow(0, XX=0.5, YY=0.6, ZZ=0.3, MX=0.4, M=2.0)
    inertia = khalil_inertia(row, "row")
    np.testing.assert_allclose(inertia.lever, [0.2, 0, 0], atol=1e-15)
    # About the origin again: J_c + m (|c|^2 I - c c^T).
    c = inertia.lever
    back = inertia.inertia + 2.0 * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(back, np.diag([0.5, 0.6, 0.3]), atol=1e-15)


def test_last_row_must_be_fixed() -> None:
    with pytest.raises(coopctl.ConfigError, match="last row must be a fixed frame"):
        coopctl.build_mdh_model([MDHRow(0, M=1, XX=1, YY=1, ZZ=1)], pin.SE3.Identity(),
                                np.zeros(3), "a")


def test_inertia_negative_by_round_off_is_a_named_error() -> None:
    """ZZ = -1e-300 (found by the fuzz test on the Prescott kernel) passes the
    positive-semi-definite check within its 1e-9 relative tolerance, but Pinocchio's
    ``Inertia`` refuses it with a RuntimeError; it is now a ConfigError naming the row
    and its inertia fields."""
    row = MDHRow(sigma=0, XX=5.0, YY=5.0, ZZ=-1e-300, M=10.0)
    with pytest.raises(coopctl.ConfigError, match=r"^arms\[1\]\.mdh\[0\]: the inertia about the "
                       r"centre of mass \(XX, XY, XZ, YY, YZ, ZZ .* not positive"):
        khalil_inertia(row, "arms[1].mdh[0]")
