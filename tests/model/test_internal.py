"""Internal wrenches: really internal, named, and independent of where R_p sits."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import coopctl
from tests.conftest import config_dict, random_state, shipped, system_from

# Eigen-solves, Riccati and closed-loop figures asserted to round-off-based bounds:
# .ci/run runs these again under another BLAS kernel.
pytestmark = pytest.mark.numeric

# Exact identities of linear algebra on O(1e2) N wrenches: 1e-9 relative.
TOL = 1e-9


def _asymmetric(name: str, gravity_off: bool = False) -> dict[str, Any]:
    """The config with R_p away from the centre of mass, asymmetric grasps and shares."""
    cfg = config_dict(name)
    if name == "paper_rigid":
        cfg["object"]["com"] = [0.05, 0.02, 0.0]
        cfg["grasps"][0]["position"] = [-0.33, 0.02, 0.0]
        cfg["grasps"][1]["position"] = [0.24, -0.015, 0.0]
    else:
        cfg["object"]["com"] = [0.04, 0.02, -0.01]
        cfg["grasps"][0]["position"] = [-0.15, 0.01, 0.02]
        cfg["grasps"][1]["position"] = [0.12, -0.02, 0.0]
    cfg["grasps"][0]["load_share"] = 0.65
    cfg["grasps"][1]["load_share"] = 0.35
    if gravity_off:
        cfg["gravity"] = [0.0, 0.0, 0.0]
    return cfg


@pytest.fixture(params=["paper_rigid", "ur5_pair_rigid"])
def name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.mark.parametrize("variant", ["shipped", "asymmetric"])
def test_motion_part_is_not_internal_and_basis_does_not_move(name: str, variant: str) -> None:
    system = shipped(name) if variant == "shipped" else system_from(_asymmetric(name))
    rng = np.random.default_rng(5)
    for _ in range(10):
        state = random_state(system, rng)
        acc = rng.normal(size=system.dim)
        tm = system.terms(state)
        tau_m = system.inverse_dynamics(state, acc, terms=tm)
        res_m = system.direct_dynamics(state, tau_m, tm)
        scale = np.linalg.norm(np.concatenate(res_m.grasp_wrenches))
        assert np.linalg.norm(system.internal_wrench(state, tau_m, tm)) <= TOL * scale
        basis = system.internal_basis(state, tm)
        np.testing.assert_allclose(tm.W_s @ basis.torques, 0.0, atol=TOL)
        y = 100.0 * rng.normal(size=len(basis.names))
        res = system.direct_dynamics(state, tau_m + basis.torques @ y, tm)
        np.testing.assert_allclose(res.object_acceleration, res_m.object_acceleration,
                                   atol=TOL * max(1.0, np.abs(acc).max()))
        # The internal torques change the grasp wrenches by exactly E y.
        df = np.concatenate(res.grasp_wrenches) - np.concatenate(res_m.grasp_wrenches)
        np.testing.assert_allclose(df, basis.grasp_wrenches @ y, atol=TOL * np.abs(y).max())


def test_pure_translation_load_split(name: str) -> None:
    """Gravity off, at rest, pure translational acceleration a: each grasp carries
    mu_i m a and the moment mu_i (c - r_i) x m a -- the load split a user expects of a
    non-squeezing distribution, computed here from first principles."""
    cfg = _asymmetric(name, gravity_off=True)
    system = system_from(cfg)
    state = system.nominal_state
    m, com, _ = system.obj.rigid_inertia()
    c_world = state.position + state.rotation @ com
    shares = [g.load_share for g in system.grasps]
    tm = system.terms(state)
    for a_lin in (np.array([1.0, 0.0, 0.0]), np.array([0.3, -0.7, 0.2])):
        if system.dim == 3:
            a_lin = a_lin.copy()
            a_lin[2] = 0.0
        # Object acceleration of R_p's origin for a pure translation: a (no rotation).
        acc = np.concatenate([a_lin[:2], [0.0]]) if system.dim == 3 else np.concatenate(
            [a_lin, np.zeros(3)])
        tau = system.inverse_dynamics(state, acc, terms=tm)
        res = system.direct_dynamics(state, tau, tm)
        for k, f in enumerate(res.grasp_wrenches):
            r_k = tm.grasp_points[k]
            force = shares[k] * m * a_lin
            moment = np.cross(c_world - r_k, force)
            expect = np.concatenate([force[:2], [moment[2]]]) if system.dim == 3 else \
                np.concatenate([force, moment])
            np.testing.assert_allclose(f, expect, atol=1e-9 * m)


def _shift_object_frame(cfg: dict[str, Any], delta: np.ndarray) -> dict[str, Any]:
    """The same physical cell with R_p moved by ``delta`` (object axes, at rest pose)."""
    out = {**cfg, "object": dict(cfg["object"]), "grasps": [dict(g) for g in cfg["grasps"]],
           "nominal": dict(cfg["nominal"])}
    out["object"]["com"] = list(np.array(cfg["object"]["com"]) - delta)
    for g in out["grasps"]:
        g["position"] = list(np.array(g["position"]) - delta)
    if cfg["task"] == "planar":
        x, y, th = cfg["nominal"]["pose"]
        c, s = np.cos(th), np.sin(th)
        out["nominal"]["pose"] = [x + c * delta[0] - s * delta[1], y + s * delta[0] + c * delta[1],
                                  th]
    else:
        out["nominal"]["position"] = list(np.array(cfg["nominal"]["position"]) + delta)
    return out


def test_decomposition_does_not_depend_on_object_frame(name: str) -> None:
    """Moving R_p on the body changes no torque and no internal wrench."""
    cfg = _asymmetric(name)
    delta = np.array([0.07, -0.03, 0.0 if name == "paper_rigid" else 0.02])
    sys_a = system_from(cfg)
    sys_b = system_from(_shift_object_frame(cfg, delta))
    st_a, st_b = sys_a.nominal_state, sys_b.nominal_state
    for qa, qb in zip(st_a.arm_q, st_b.arm_q, strict=True):
        np.testing.assert_allclose(qa, qb, atol=1e-10)
    rng = np.random.default_rng(9)
    acc_a = rng.normal(size=sys_a.dim)
    # At rest, the origin's acceleration moves as a_b = a_a + wdot x r.
    r = st_a.rotation @ delta
    if sys_a.dim == 3:
        acc_b = acc_a + np.array([-acc_a[2] * r[1], acc_a[2] * r[0], 0.0])
    else:
        acc_b = acc_a + np.concatenate([np.cross(acc_a[3:], r), np.zeros(3)])
    tau_a = sys_a.inverse_dynamics(st_a, acc_a)
    tau_b = sys_b.inverse_dynamics(st_b, acc_b)
    np.testing.assert_allclose(tau_a, tau_b, atol=1e-9 * np.abs(tau_a).max())
    tau = 20 * rng.normal(size=sys_a.n_actuated)
    np.testing.assert_allclose(sys_a.internal_wrench(st_a, tau), sys_b.internal_wrench(st_b, tau),
                               atol=1e-9 * np.abs(tau).max())


def test_moore_penrose_distribution_squeezes(name: str) -> None:
    """The paper's eq. 26 with W_s^+ moves the object the same way but strains it."""
    system = system_from(_asymmetric(name))
    state = system.nominal_state
    acc = np.ones(system.dim)
    tm = system.terms(state)
    tau_ns = system.inverse_dynamics(state, acc, terms=tm)
    tau_mp = system.inverse_dynamics(state, acc, distribution="pseudo_inverse", terms=tm)
    np.testing.assert_allclose(tm.W_s @ tau_mp, tm.W_s @ tau_ns, atol=1e-9 * np.abs(tau_ns).max())
    squeeze = np.linalg.norm(system.internal_wrench(state, tau_mp, tm))
    assert squeeze > 1e-2 * np.linalg.norm(tau_mp)


def test_named_basis_squeeze_compresses() -> None:
    """At the paper's nominal pose the grasp line is +x: squeeze = 100 N pushes arm 1's
    grasp along +x and arm 2's along -x; bending = 1 N m gives opposite moments."""
    system = shipped("paper_rigid")
    state = system.nominal_state
    basis = system.internal_basis(state)
    assert basis.names == ("squeeze", "shear", "bending")
    e = basis.grasp_wrenches
    np.testing.assert_allclose(e[:, 0], [1, 0, 0, -1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(e[:, 2], [0, 0, 1, 0, 0, -1], atol=1e-12)
    # Shear: +y at grasp 1, -y at grasp 2, balanced by l/2 = 0.3 N m moments.
    np.testing.assert_allclose(e[:, 1], [0, 1, 0.3, 0, -1, 0.3], atol=1e-12)
    tau = system.inverse_dynamics(state, np.zeros(3), internal_wrench=np.array([100.0, 0, 0]))
    res = system.direct_dynamics(state, tau)
    hold = system.direct_dynamics(state, system.inverse_dynamics(state, np.zeros(3)))
    np.testing.assert_allclose(res.grasp_wrenches[0] - hold.grasp_wrenches[0], [100, 0, 0],
                               atol=1e-9)
    np.testing.assert_allclose(res.grasp_wrenches[1] - hold.grasp_wrenches[1], [-100, 0, 0],
                               atol=1e-9)


def test_internal_wrench_only_for_redundant_rigid_objects() -> None:
    cfg = config_dict("paper_rigid")
    cfg["arms"][1]["actuated"] = [False, False, False]
    system = system_from(cfg)
    assert system.object_class == "articulated"
    with pytest.raises(coopctl.ModelError, match="internal wrenches"):
        system.internal_wrench(system.nominal_state, np.zeros(3))
