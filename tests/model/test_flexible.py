"""The flexible body: fast inertia invariants against the B^T M_FE B projection."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import coopctl
from coopctl.model.objects.flexible import FlexibleBody
from tests.conftest import shipped


def _body(name: str) -> FlexibleBody:
    obj = shipped(name).obj
    assert isinstance(obj, FlexibleBody)
    return obj


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(["paper_flexible", "paper_articulated", "ur5_pair_beam"]))
def test_fast_equals_projection_oracle(seed: int, name: str) -> None:
    """Mass matrix and bias at random (pose, twist, q_e, qd_e) agree to 1e-10 relative.
    q_e is large on purpose (1e-2 per mass-normalised coordinate) so that every q_e
    term of the invariants counts."""
    fast = _body(name)
    oracle = fast.with_evaluation("projection")
    rng = np.random.default_rng(seed)
    n = fast.n_elastic
    rot = pin.exp3(rng.normal(size=3))
    twist = rng.normal(size=6)
    q_e, qd_e = 1e-2 * rng.normal(size=n), rng.normal(size=n)
    g = np.array([0.0, -9.81, 0.0])
    m_f, m_o = fast.mass_matrix(rot, q_e), oracle.mass_matrix(rot, q_e)
    assert np.abs(m_f - m_o).max() <= 1e-10 * np.abs(m_o).max()
    b_f = fast.bias(rot, twist, q_e, qd_e, g)
    b_o = oracle.bias(rot, twist, q_e, qd_e, g)
    assert np.abs(b_f - b_o).max() <= 1e-10 * np.abs(b_o).max()


@pytest.mark.parametrize("name", ["paper_flexible", "ur5_pair_beam"])
def test_free_body_velocity_terms_do_no_work(name: str) -> None:
    """nu^T (Mdot nu - dT/dq + ad*) = 1/2 nu^T Mdot nu: the kinetic energy identity.
    Mdot by central differences of M_b(q_e), which is quadratic in q_e, so the
    difference is exact up to round-off (h = 1e-4): tolerance 1e-9 relative."""
    body = _body(name)
    rng = np.random.default_rng(4)
    n = body.n_elastic
    q, nu = 1e-2 * rng.normal(size=n), rng.normal(size=6 + n)
    _, b = body.body_velocity_terms(q, nu)
    h = 1e-4
    eta = nu[6:]
    mdot = (body.body_mass_matrix(q + h * eta) - body.body_mass_matrix(q - h * eta)) / (2 * h)
    lhs, rhs = float(nu @ b), float(0.5 * nu @ mdot @ nu)
    assert abs(lhs - rhs) <= 1e-9 * np.abs(nu).max() ** 2 * np.abs(mdot).max()


def test_rigid_inertia_of_the_strip() -> None:
    """Mass rho A L = 0.7065 kg at the centre, I_zz = m L^2 / 12 (exact for the
    consistent mass of cubic elements, to round-off)."""
    m, com, ic = _body("paper_flexible").rigid_inertia()
    assert m == pytest.approx(7850 * 0.003 * 0.05 * 0.6, rel=1e-14)
    np.testing.assert_allclose(com, 0.0, atol=1e-15)
    assert ic[2, 2] == pytest.approx(m * 0.6**2 / 12, rel=1e-12)


def test_grasp_map_is_the_node_velocity() -> None:
    """W_i^T nu equals the finite-difference velocity of the deformed node (1e-7)."""
    body = _body("paper_flexible")
    rng = np.random.default_rng(1)
    n = body.n_elastic
    rot = pin.exp3(np.array([0.0, 0.0, 0.3]))
    w = np.array([0.0, 0.0, 0.7])
    v = np.array([0.2, -0.1, 0.0])
    q, qd = 1e-3 * rng.normal(size=n), rng.normal(size=n)
    w_i, _, r = body.grasp_map(rot, np.concatenate([v, w]), q, qd, np.zeros(3), 40)
    h = 1e-6

    def point(t: float) -> np.ndarray:
        rt = pin.exp3(w * t) @ rot
        _, _, rr = body.grasp_map(rt, np.zeros(6), q + t * qd, qd, np.zeros(3), 40)
        return v * t + rr

    fd = (point(h) - point(-h)) / (2 * h)
    vel = w_i.T @ np.concatenate([v, w, qd])
    np.testing.assert_allclose(vel[:3], fd, atol=1e-7)
    np.testing.assert_allclose(r, rot @ (body.fe.nodes[40] + body.node_shapes(40)[0] @ q),
                               atol=1e-15)


def test_grasp_off_the_mesh_is_a_model_error() -> None:
    """A Grasp without an FE node on a flexible body used to raise a bare ValueError."""
    body = _body("paper_flexible")
    n = body.n_elastic
    with pytest.raises(coopctl.ModelError, match=r"must sit at an FE node.*node=None"):
        body.grasp_map(np.eye(3), np.zeros(6), np.zeros(n), np.zeros(n), np.zeros(3), None)
