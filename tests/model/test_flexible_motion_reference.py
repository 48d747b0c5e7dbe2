"""The flexible body (floating-frame modal model) at MOVING states.

Two kinds of checks on :class:`coopctl.model.objects.flexible.FlexibleBody`, the free
strip of ``paper_flexible`` (config copied below, gravity as in the shipped
file before it moved; gravity plays no part here: every call passes g = 0):

* exact ones, that need no reference: the bias terms are the Christoffel
  terms of the mass matrix, momenta are conserved and energy balances the
  applied power along a forced free motion;
* against an independent reference (:mod:`tests.reference.lumped_motion`, a
  geometrically exact chain of K rigid segments with rotational springs, K ->
  infinity by Richardson extrapolation, itself checked against the
  Euler-Bernoulli continuum): the velocity-squared terms, measured
  coordinate-free as the shift of the bending frequencies of the strip
  spinning steadily at Omega (omega_k^2(Omega) = omega_k^2(0) + c_k Omega^2)
  and as the Hessian of the moment of inertia along a bending mode.

Findings.  (1) The bias terms are consistent with the mass matrix: Christoffel
identity, Noether momenta and the power balance hold to round-off / integrator
error, at twists up to 2 rad/s and 1 m/s.  (2) It is the linear floating-frame
model: node displacements are linear in q_e and the strain is linear, so a
bent strip does not foreshorten.  Its centrifugal terms keep the softening
(c_k = -1) but lack the centrifugal (geometric) stiffening of a spinning strip
that the continuum and the chain have: c_1 = +2.050 instead of -0.999, and the
moment of inertia decreases with the deflection (d2 I_zz/dq_1^2 = -4.10) where
the model has it increase (+2.00).  (3) The kinetic energy is Galilean
invariant: the q_e-dependence of the rotation-translation coupling is the FE
first moment, A1_j = [Mve_j]x.  It used to come from M_FE acting on the nodal
field W x s_k, whose axial part is interpolated linearly: an O(h^2) defect
(a uniform velocity v put a force -v . (A1_j W) on the modes, 0.18 m/s^2 on the
tip's acceleration at 1.22 m/s and 2 rad/s), now removed.
"""

from __future__ import annotations

import copy
from functools import cache
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla
from scipy.integrate import quad, solve_ivp
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq

from coopctl.model.objects.flexible import FlexibleBody
from tests.conftest import system_from
from tests.reference.lumped_motion import LumpedStrip

# configs/paper_flexible.yaml as of this test's writing (a copy: the shipped
# file's gravity is being changed; nothing here depends on gravity).
_TABLE = [
    {"sigma": 0, "d": 0.0, "XX": 5.0, "YY": 5.0, "ZZ": 5.0, "M": 10.0},
    {"sigma": 0, "d": 0.5, "XX": 5.0, "YY": 5.0, "ZZ": 5.0, "M": 5.0},
    {"sigma": 0, "d": 0.5, "XX": 4.0, "YY": 4.0, "ZZ": 4.0, "M": 5.0},
    {"sigma": 2, "d": 0.2},
]
CONFIG: dict[str, Any] = {
    "name": "paper_flexible_motion",
    "task": "planar",
    "gravity": [0.0, 0.0, -9.81],
    "arms": [
        {"name": "arm1", "base": {"position": [0.0, 0.0, 0.0]}, "mdh": _TABLE,
         "ik": {"method": "planar_3r", "elbow": "negative"}},
        {"name": "arm2", "base": {"position": [1.2, 0.0, 0.0]}, "mdh": _TABLE,
         "ik": {"method": "planar_3r", "elbow": "positive"},
         "actuated": [False, False, False]},
    ],
    "object": {
        "type": "beam", "length": 0.6,
        "section": {"type": "rectangle", "height": 0.003, "width": 0.05},
        "material": {"E": 210.0e9, "density": 7850.0, "nu": 0.3},
        "elements": 40,
        "modes": {"basis": "free_free", "count": 22},
        "damping": {"ratio": 0.002},
    },
    "grasps": [
        {"arm": "arm1", "type": "planar", "position": [-0.3, 0.0, 0.0]},
        {"arm": "arm2", "type": "planar", "position": [0.3, 0.0, 0.0],
         "rpy": [0.0, 0.0, 3.141592653589793]},
    ],
    "nominal": {"pose": [0.6, 0.6, 0.0]},
    "plant": {"dt": 1.0e-3},
    "reference": {"type": "hold"},
    "run": {"duration": 2.0},
}
STRIP = {"length": 0.6, "height": 0.003, "width": 0.05, "youngs_modulus": 210.0e9,
         "density": 7850.0}
PLANAR = [0, 1, 5]  # vx, vy, wz of a [v; w] twist
ZERO_G = np.zeros(3)
TIP = 40  # the right-hand end node


@cache
def _body() -> FlexibleBody:
    """The strip of CONFIG, undamped (D_ee = 0: the checks are conservative)."""
    obj = system_from(CONFIG).obj
    assert isinstance(obj, FlexibleBody)
    return FlexibleBody(obj.fe, obj.basis, np.zeros((obj.n_elastic, obj.n_elastic)))


def _rot(theta: float) -> np.ndarray:
    return np.asarray(pin.exp3(np.array([0.0, 0.0, theta])))


def _twist(v: np.ndarray, w: float) -> np.ndarray:
    return np.array([v[0], v[1], 0.0, 0.0, 0.0, w])


def _moving_state(rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    """(theta, q_e, qd_e): equal energy in every mode (~1 mm, ~0.3 m/s at the tips)."""
    omega = _body().basis.omega
    n = omega.size
    q = 1e-3 * omega[0] / omega * rng.normal(size=n)
    qd = 1e-3 * omega[0] * rng.normal(size=n)
    return float(rng.uniform(-np.pi, np.pi)), q, qd


# ================================================================ exact checks
def _planar_mass(theta: float, q: np.ndarray) -> np.ndarray:
    body = _body()
    m = body.mass_matrix(_rot(theta), q)
    idx = PLANAR + list(range(6, 6 + body.n_elastic))
    return m[np.ix_(idx, idx)]


def _christoffel(theta: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """``Mdot Qdot - 1/2 d/dQ (Qdot^T M Qdot)`` in Q = (x, y, theta, q_e), by a
    4th-order central difference (h = 1e-3: truncation ~h^4 ~ 1e-13 relative,
    round-off ~eps/h ~ 1e-13)."""
    n = q.size
    h = 1e-3

    def d(f: Any) -> Any:  # derivative at 0 of f(t)
        return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)

    mdot = d(lambda t: _planar_mass(theta + t * qdot[2], q + t * qdot[3:]))
    grad = np.zeros(3 + n)  # M depends on neither x nor y
    grad[2] = d(lambda t: qdot @ _planar_mass(theta + t, q) @ qdot)
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        grad[3 + j] = d(lambda t, e=e: qdot @ _planar_mass(theta, q + t * e) @ qdot)
    return np.asarray(mdot @ qdot - 0.5 * grad)


def _velocity_bias(theta: float, twist: np.ndarray, q: np.ndarray,
                   qd: np.ndarray) -> np.ndarray:
    """World-axes bias without gravity and K q_e (D_ee = 0): the velocity terms."""
    body = _body()
    b = body.bias(_rot(theta), twist, q, qd, ZERO_G)
    b[6:] -= body.stiffness @ q
    return b


@pytest.mark.numeric
@pytest.mark.parametrize("seed", [0, 1])
def test_bias_is_the_christoffel_term_of_the_mass_matrix(seed: int) -> None:
    """At a deflected moving state (twist 1 m/s, 2 rad/s; every mode moving) the
    velocity terms equal Mdot Qdot - 1/2 d/dQ (Qdot^T M Qdot) of the planar
    generalised coordinates Q = (x, y, theta, q_e) (the world twist's vx, vy, wz
    are their rates).  Compared twice: whole, and the twist-dependent part alone
    (bias at the twist minus at zero twist, the same q_e, qd_e), so the
    centrifugal and Coriolis terms are not hidden under the larger elastic-rate
    ones.  Tolerance 1e-9 relative: the difference stencil's error is ~1e-12 of
    the largest entry of M; out-of-plane rows are zero to round-off."""
    rng = np.random.default_rng(seed)
    theta, q, qd = _moving_state(rng)
    v, w = np.array([1.0, -0.6]), 2.0
    twist = _twist(v, w)
    idx = PLANAR + list(range(6, 6 + q.size))
    b_w = _velocity_bias(theta, twist, q, qd)
    b_0 = _velocity_bias(theta, np.zeros(6), q, qd)
    c_w = _christoffel(theta, q, np.concatenate([v, [w], qd]))
    c_0 = _christoffel(theta, q, np.concatenate([np.zeros(3), qd]))
    scale = float(np.abs(b_w[idx]).max())
    assert np.abs(b_w[[2, 3, 4]]).max() <= 1e-12 * scale
    assert np.abs(b_w[idx] - c_w).max() <= 1e-9 * scale
    dc, db = c_w - c_0, (b_w - b_0)[idx]
    assert np.abs(db - dc).max() <= 1e-9 * float(np.abs(db).max())


def _solve_planar(m: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``M^-1 f`` on the in-plane rows (a planar FE model leaves z, rx, ry massless)."""
    idx = PLANAR + list(range(6, m.shape[0]))
    out = np.zeros(m.shape[0])
    out[idx] = np.linalg.solve(m[np.ix_(idx, idx)], f[idx])
    return out


def _node_acceleration(theta: float, twist: np.ndarray, q: np.ndarray, qd: np.ndarray,
                       nudot: np.ndarray, node: int) -> np.ndarray:
    """World acceleration of an FE node (planar): d/dt [v_p + w x R (X + Phi_d q)]."""
    body = _body()
    rot = _rot(theta)
    pd = body.node_shapes(node)[0]
    rel = rot @ (body.fe.nodes[node] + pd @ q)
    w = twist[3:]
    ud, udd = rot @ pd @ qd, rot @ pd @ nudot[6:]
    return np.asarray(nudot[:3] + np.cross(nudot[3:6], rel)
                      + np.cross(w, np.cross(w, rel) + 2.0 * ud) + udd)


def _free_accelerations(theta: float, twist: np.ndarray, q: np.ndarray,
                        qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M_o, nudot) of the free body under its velocity terms alone (K q_e taken
    out, no force, no gravity)."""
    body = _body()
    m, b = body.mass_and_bias(_rot(theta), twist, q, qd, ZERO_G)
    b[6:] -= body.stiffness @ q
    return m, _solve_planar(m, -b)


@pytest.mark.numeric
def test_free_motion_conserves_momenta() -> None:
    """Free body (no force, no gravity, elastic force taken out) at a deflected
    moving state (0.5 m/s, 2 rad/s): d/dt of the linear momentum and of the angular
    momentum about the world origin (the rigid rows of M_o nu, by Noether) vanish.
    Mdot by the 4th-order stencil; tolerance 1e-9 of the inertial-force scale
    |M nudot| (stencil error ~1e-12)."""
    body = _body()
    rng = np.random.default_rng(7)
    theta, q, qd = _moving_state(rng)
    twist = _twist(np.array([0.4, 0.3]), 2.0)
    pos = np.array([0.6, 0.6, 0.0])
    m, nudot = _free_accelerations(theta, twist, q, qd)
    nu = np.concatenate([twist, qd])
    h = 1e-3

    def mom(t: float) -> np.ndarray:
        r_t = _rot(theta + t * twist[5])
        p_t = pos + t * twist[:3]
        g = body.mass_matrix(r_t, q + t * qd) @ (nu + t * nudot)
        return np.concatenate([g[:3], g[3:6] + np.cross(p_t, g[:3])])

    dmom = (8 * (mom(h) - mom(-h)) - (mom(2 * h) - mom(-2 * h))) / (12 * h)
    assert np.abs(dmom).max() <= 1e-9 * float(np.abs(m @ nudot).max())


@pytest.mark.numeric
def test_uniform_velocity_changes_no_acceleration() -> None:
    """Adding a uniform velocity (1 m/s, -0.7 m/s) to a free moving state (0.5 m/s,
    2 rad/s; undeformed at rest, and deflected and vibrating) leaves every node's
    acceleration unchanged: Galilean invariance, since the rotation-translation
    coupling is M_Omega,v = [s(q_e)]x with s the FE first moment (A1_j = [Mve_j]x).
    Bound 1e-12 of max(|a|, 1 m/s^2): the boost adds velocity terms of ~|v| |W| m that
    must cancel through a solve with the planar mass matrix (cond ~1e2), round-off
    ~1e-14; measured 3.6e-16.  Before the fix (A1 from M_FE on the nodal field
    W x Phi_d(k) q_e) the tip's acceleration changed by 0.18 m/s^2 (undeformed) and
    0.20 m/s^2 (deflected)."""
    boost = _twist(np.array([1.0, -0.7]), 0.0)
    rng = np.random.default_rng(7)
    theta, q, qd = _moving_state(rng)
    twist = _twist(np.array([0.4, 0.3]), 2.0)
    for q_e, qd_e in ((np.zeros_like(q), np.zeros_like(qd)), (q, qd)):
        _, nudot = _free_accelerations(theta, twist, q_e, qd_e)
        _, nudot2 = _free_accelerations(theta, twist + boost, q_e, qd_e)
        for node in (0, 13, 20, TIP):
            a1 = _node_acceleration(theta, twist, q_e, qd_e, nudot, node)
            a2 = _node_acceleration(theta, twist + boost, q_e, qd_e, nudot2, node)
            assert np.abs(a1 - a2).max() <= 1e-12 * max(float(np.abs(a1).max()), 1.0)


def _nodal_field_coupling_force(obj: FlexibleBody, v: np.ndarray, w: float) -> float:
    """The elastic force on mode 1 that a uniform velocity v puts on the undeformed
    strip spinning at w if dM_Omega,v/dq_1 is taken from M_FE on the nodal field
    W x Phi_d(k) (the coupling before the fix): v_t^T M_FE (W x Phi_d e_1), the
    fields written on the planar FE DOFs (ux, uy, rz), rz left at zero."""
    n = obj.fe.nodes.shape[0]
    uniform = np.zeros(3 * n)
    uniform[0::3], uniform[1::3] = v[0], v[1]
    field = np.zeros(3 * n)
    for k in range(n):
        d = obj.node_shapes(k)[0][:, 0]
        field[3 * k], field[3 * k + 1] = -w * d[1], w * d[0]
    return abs(float(uniform @ obj.fe.mass @ field))


@pytest.mark.numeric
def test_galilean_fix_changes_the_coupling_at_order_h2() -> None:
    """On bending mode 1 of the undeformed strip moving at 1 m/s along it and spinning
    at 2 rad/s, the model's elastic force from the uniform velocity is zero (to 1e-15,
    any mesh: Galilean invariance), and the force the nodal-field coupling put there
    instead, i.e. what the fix removed, falls by 4 per halving of the elements
    (20, 40, 80: ratios within 3 % of 4; measured 4.00): a discretisation
    inconsistency of that nodal kinetic energy, not a missing term; at 40 elements
    1.63e-3 (mass-normalised force; measured), a static deflection
    f / omega_1^2 = 2.1e-8 of the coordinate, 5e-8 m at the tips."""
    forces = []
    for elements in (20, 40, 80):
        cfg = copy.deepcopy(CONFIG)
        cfg["object"]["elements"] = elements
        obj = system_from(cfg).obj
        assert isinstance(obj, FlexibleBody)
        n = obj.n_elastic
        zero = np.zeros(n)
        base = _twist(np.zeros(2), 2.0)
        b0 = obj.bias(np.eye(3), base, zero, zero, ZERO_G)
        b1 = obj.bias(np.eye(3), base + _twist(np.array([1.0, 0.0]), 0.0), zero, zero, ZERO_G)
        assert abs(float(b1[6] - b0[6])) <= 1e-15
        forces.append(_nodal_field_coupling_force(obj, np.array([1.0, 0.0]), 2.0))
    assert forces[1] == pytest.approx(1.63e-3, rel=0.02)
    np.testing.assert_allclose([forces[0] / forces[1], forces[1] / forces[2]], 4.0, rtol=0.03)


def _power_balance(w0: float, v0: np.ndarray, duration: float) -> tuple[float, float]:
    """Forced free motion from a deflected moving state; (E(T) - E(0) - work, |work|+|dE|).

    A time-varying wrench acts at the tip node; no damping, no gravity.  DOP853
    at rtol = atol = 1e-11 on (x, y, theta, vx, vy, wz, q_e, qd_e, work)."""
    body = _body()
    n = body.n_elastic
    rng = np.random.default_rng(3)
    theta0, q0, qd0 = _moving_state(rng)

    def wrench(t: float) -> np.ndarray:
        return np.array([2.0 * np.sin(300 * t), 3.0 * np.cos(170 * t), 0.0, 0.0, 0.0,
                         0.05 * np.sin(90 * t)])

    def split(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        rot = _rot(z[2])
        twist = _twist(z[3:5], z[5])
        return rot, twist, z[6:6 + n], z[6 + n:6 + 2 * n]

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        rot, twist, q, qd = split(z)
        m, b = body.mass_and_bias(rot, twist, q, qd, ZERO_G)
        w_map, _, _ = body.grasp_map(rot, twist, q, qd, np.zeros(3), TIP)
        f = wrench(t)
        nudot = _solve_planar(m, w_map @ f - b)
        power = float(f @ (w_map.T @ np.concatenate([twist, qd])))
        return np.concatenate([z[3:6], nudot[PLANAR], qd, nudot[6:], [power]])

    def energy(z: np.ndarray) -> float:
        rot, twist, q, qd = split(z)
        return body.energy(rot, np.array([z[0], z[1], 0.0]), twist, q, qd, ZERO_G)

    z0 = np.concatenate([[0.6, 0.6, theta0], v0, [w0], q0, qd0, [0.0]])
    sol = solve_ivp(rhs, (0.0, duration), z0, method="DOP853", rtol=1e-11, atol=1e-11)
    assert sol.success
    z1 = sol.y[:, -1]
    de, work = energy(z1) - energy(z0), float(z1[-1])
    return de - work, abs(de) + abs(work)


@pytest.mark.slow
@pytest.mark.numeric
def test_energy_balances_the_applied_power_along_a_forced_free_motion() -> None:
    """d/dt (T + U_el) = power of the applied tip wrench, integrated over 5 ms
    (a quarter period of the first mode, 43 periods of the highest) from a
    deflected state spinning at 2 rad/s and moving at 1 m/s, and at rest.  The
    equations are Lagrangian, so energy balances exactly in continuous time and
    the residual is the integrator's (rtol 1e-11): bound 1e-6 of |dE| + |work|
    (measured 1.1e-8 at 2 rad/s, 1.4e-8 at rest: no drift grows with the twist)."""
    for w0, v0 in ((2.0, np.array([1.0, 0.0])), (0.0, np.zeros(2))):
        resid, scale = _power_balance(w0, v0, 0.005)
        assert abs(resid) <= 1e-6 * scale, (w0, resid, scale)


# ============================================== against the lumped chain
def _continuum_stiffening(mode: int) -> float:
    """Euler-Bernoulli free-free strip spinning in its plane about its centre:
    c_k = -1 + int N phi'^2 / int rho A phi^2 with the centrifugal tension
    N(x) = rho A (L^2/4 - x^2) / 2 (per Omega^2): softening plus geometric
    stiffening, by quadrature of the exact mode shape."""
    length = STRIP["length"]
    guess = (4.730, 7.853, 10.996)[mode]
    bl = brentq(lambda z: np.cosh(z) * np.cos(z) - 1.0, guess - 0.2, guess + 0.2)
    b = bl / length
    sg = (np.cosh(bl) - np.cos(bl)) / (np.sinh(bl) - np.sin(bl))

    def phi(x: float) -> float:
        return float(np.cosh(b * x) + np.cos(b * x) - sg * (np.sinh(b * x) + np.sin(b * x)))

    def dphi(x: float) -> float:
        return float(b * (np.sinh(b * x) - np.sin(b * x) - sg * (np.cosh(b * x)
                                                                  + np.cos(b * x))))

    num = quad(lambda x: 0.5 * (length**2 / 4 - (x - length / 2) ** 2) * dphi(x) ** 2,
               0.0, length, limit=200, epsabs=0.0, epsrel=1e-13)[0]
    den = quad(lambda x: phi(x) ** 2, 0.0, length, limit=200, epsabs=0.0, epsrel=1e-13)[0]
    return -1.0 + num / den


SPIN = 2.0  # [rad/s]
SEGMENTS = (20, 40, 80)
MODES = 3


@cache
def _chain_stiffening() -> np.ndarray:
    """c_k of the chain, Richardson-extrapolated (error O(K^-2)) from K = 40, 80;
    rows: K = 20, 40, 80, extrapolated."""
    rows = []
    for k in SEGMENTS:
        chain = LumpedStrip(segments=k, **STRIP)
        w0 = chain.spin_frequencies(0.0, MODES)
        w1 = chain.spin_frequencies(SPIN, MODES)
        rows.append((w1**2 - w0**2) / SPIN**2)
    rows.append(rows[-1] + (rows[-1] - rows[-2]) / 3.0)
    return np.array(rows)


def _model_spin_frequencies(spin: float) -> np.ndarray:
    """Elastic frequencies [rad/s] of coopctl's strip linearised about its steady
    spin (body axes; relative equilibrium q_e* from K q = dT/dq), ascending.

    The body-axes equations are polynomial of degree 2 in (nu_b, q_e), so central
    differences (h = 1e-3) give their Jacobians exactly up to round-off."""
    body = _body()
    n = body.n_elastic
    idx = PLANAR + list(range(6, 6 + n))

    def resid(q: np.ndarray, nup: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nu = np.zeros(6 + n)
        nu[idx] = nup
        m, b = body.body_velocity_terms(q, nu)
        b = b.copy()
        b[6:] += body.stiffness @ q
        return m[np.ix_(idx, idx)], b[idx]

    def jac(f: Any, x: np.ndarray) -> np.ndarray:
        h = 1e-3
        cols = []
        for j in range(x.size):
            e = np.zeros(x.size)
            e[j] = h
            cols.append((f(x + e) - f(x - e)) / (2 * h))
        return np.array(cols).T

    nup = np.zeros(3 + n)
    nup[2] = spin
    q = np.zeros(n)
    for _ in range(2):  # the elastic rows are affine in q at fixed nu: one step is exact
        q = q - np.linalg.solve(jac(lambda x: resid(x, nup)[1][3:], q), resid(q, nup)[1][3:])
    m, r = resid(q, nup)
    assert np.abs(r).max() <= 1e-12
    dq = jac(lambda x: resid(x, nup)[1], q)
    dv = jac(lambda x: resid(q, x)[1], nup)
    a = np.zeros((n + n + 3, n + n + 3))
    bmat = np.zeros_like(a)
    a[:n, n + 3:] = np.eye(n)
    bmat[:n, :n] = np.eye(n)
    a[n:, :n], a[n:, n:] = -dq, -dv
    bmat[n:, n:] = m
    lam = sla.eigvals(a, bmat)
    lam = lam[np.isfinite(lam)]
    return np.sort(lam.imag[lam.imag > 10.0 * (1.0 + spin)])


@cache
def _model_stiffening() -> np.ndarray:
    w0 = _model_spin_frequencies(0.0)[:MODES]
    w1 = _model_spin_frequencies(SPIN)[:MODES]
    return np.asarray((w1**2 - w0**2) / SPIN**2)


@pytest.mark.slow
@pytest.mark.numeric
def test_lumped_chain_has_the_continuum_spin_stiffening() -> None:
    """The reference itself: c_k of the chain (omega_k^2(Omega) - omega_k^2(0)) /
    Omega^2 at Omega = 2 rad/s converges as K^-2 to the continuum's (2.0498,
    5.3974, 10.3246 for the first three modes).  Bounds: the Richardson value
    within 2e-5 relative (measured 1e-6); the K = 80 error a quarter of the K = 40
    one within 5 % (O(K^-2) convergence)."""
    rows = _chain_stiffening()
    exact = np.array([_continuum_stiffening(k) for k in range(MODES)])
    np.testing.assert_allclose(rows[-1], exact, rtol=2e-5)
    ratio = (rows[1] - exact) / (rows[2] - exact)
    np.testing.assert_allclose(ratio, 4.0, rtol=0.05)


@pytest.mark.slow
@pytest.mark.numeric
def test_model_spin_terms_are_the_linear_floating_frame_ones() -> None:
    """What the model does have: centrifugal softening only, c_k = -m_k^{in-plane}
    (-1 up to the 40-element mesh, -0.9988, -0.9953, -0.9899: the O(h^2)
    interpolation of the nodal field W x s_k, in the G1 invariant; measured unchanged
    by the first-moment A1 of the Galilean fix), the same at
    Omega = 0.5, 1 and 2 rad/s (the shift is exactly quadratic in the twist), and
    it plus the continuum's geometric stiffening term equals the chain's c_k to
    the FE mesh's discretisation error (bound 2e-3 relative of c_k, measured 6e-4,
    9e-4, 1e-3): nothing else is missing from the velocity-squared terms."""
    model = _model_stiffening()
    np.testing.assert_allclose(model, -1.0, atol=0.02)
    w0 = _model_spin_frequencies(0.0)[:MODES]
    for spin in (0.5, 1.0):
        c = (_model_spin_frequencies(spin)[:MODES] ** 2 - w0**2) / spin**2
        # The eigenvalues carry round-off of ~1e-9 of omega_k^2 (the stiff 8.6 kHz mode),
        # which divided by spin^2 dominates c at low spins: measured up to 3.6e-3 on c_2
        # at 0.5 rad/s under OpenBLAS's Prescott kernel (2e-4 on the default one), so
        # the bound is 3e-3 / spin^2 (1.2e-2 at 0.5 rad/s, 3e-3 at 1 rad/s).
        np.testing.assert_allclose(c, model, atol=3e-3 / spin**2)
    geometric = np.array([_continuum_stiffening(k) + 1.0 for k in range(MODES)])
    np.testing.assert_allclose(model + geometric, _chain_stiffening()[-1], rtol=2e-3)


@pytest.mark.slow
@pytest.mark.numeric
@pytest.mark.xfail(strict=True, reason=(
    "no centrifugal (geometric) stiffening: spinning at Omega in its plane, the "
    "model's bending frequencies shift by c_k Omega^2 with c = (-0.999, -0.995, -0.990), "
    "the continuum's and the K -> inf chain's by c = (+2.050, +5.397, +10.325); the "
    "missing term is the tension N = rho A Omega^2 (L^2/4 - x^2)/2 acting on the "
    "bending slope (3.05, 6.40, 11.32 Omega^2); at 2 rad/s: 12.2 rad^2/s^2 on "
    "omega_1^2 = 7.75e4, 8e-5 of omega_1"))
def test_spin_stiffening_matches_the_lumped_chain() -> None:
    """c_k of the model against the chain's Richardson limit (bound 1 % of c_k)."""
    np.testing.assert_allclose(_model_stiffening(), _chain_stiffening()[-1], rtol=1e-2)


def _mode_shape(mode: int) -> tuple[np.ndarray, np.ndarray]:
    """Transverse nodal displacements (R_p's y) and slopes of a mass-normalised
    model mode, at the FE nodes."""
    body = _body()
    shapes = [body.node_shapes(k) for k in range(body.fe.nodes.shape[0])]
    return (np.array([d[1, mode] for d, _ in shapes]),
            np.array([r[2, mode] for _, r in shapes]))


def _chain_izz_hessian(mode: int, segments: int) -> float:
    """d^2 I_zz / da^2 at a = 0 of the chain bent along the model's mode shape
    with amplitude a
    of the mass-normalised coordinate.  I_zz is stationary at the straight
    configuration, so the Hessian depends on the tangent (the transverse field
    a Phi) only, not on how the chain is parametrised."""
    chain = LumpedStrip(segments=segments, **STRIP)
    y_fe, slopes = _mode_shape(mode)
    x_fe = _body().fe.nodes[:, 0]
    xs = np.linspace(-0.5 * STRIP["length"], 0.5 * STRIP["length"], segments + 1)
    # The model's own interpolation (cubic Hermite with the nodal slopes) at the chain's ends.
    y = CubicHermiteSpline(x_fe, y_fe, slopes)(xs)
    alpha = chain.joint_angles_for(y)
    h = 1e-3
    return (chain.izz(h * alpha) - 2.0 * chain.izz(0 * alpha) + chain.izz(-h * alpha)) / h**2


def _model_izz_hessian(mode: int) -> float:
    """d^2 I_zz / dq_k^2 of the model (I_zz about the centre of mass, which stays at
    R_p's origin: M_b[5, 5] is exactly quadratic in q_e)."""
    body = _body()
    e = np.zeros(body.n_elastic)
    e[mode] = 1.0
    izz = [body.body_mass_matrix(t * e)[5, 5] for t in (-1.0, 0.0, 1.0)]
    return float(izz[0] - 2.0 * izz[1] + izz[2])


@pytest.mark.numeric
@pytest.mark.xfail(strict=True, reason=(
    "the inertia's dependence on the deflection has the wrong sign: d^2 I_zz/dq_1^2 = "
    "+1.997 kg m^2 (mass-normalised mode 1; the in-plane lateral mass, no "
    "foreshortening) where the chain (K -> inf) and the continuum have -4.100 = "
    "2 (1 - 3.050): a bent strip's ends draw in, which the linear node kinematics "
    "X + Phi_d q_e lack; at the 5 mm tip deflection of the benchmark (q_1 = 2.1e-3) "
    "I_zz is off by 1.3e-5 kg m^2, 6e-4 of I_zz = 0.0212"))
def test_inertia_dependence_on_deflection_matches_the_lumped_chain() -> None:
    """The Hessian of I_zz along bending mode 1 and 2: model against the chain
    (K = 80, 160, Richardson; bound 1 %)."""
    for mode in (0, 1):
        h80, h160 = _chain_izz_hessian(mode, 80), _chain_izz_hessian(mode, 160)
        chain = h160 + (h160 - h80) / 3.0
        assert _model_izz_hessian(mode) == pytest.approx(chain, rel=1e-2)


@pytest.mark.numeric
def test_inertia_hessian_is_the_lateral_mass_plus_foreshortening() -> None:
    """The chain's Hessian of I_zz along mode k (Richardson from K = 80, 160)
    equals the model's plus the foreshortening term -2 int N phi'^2 (per Omega^2),
    computed on the model's own mode shape by quadrature of its Hermite
    interpolation: bound 2e-3 relative (measured 6.7e-4, 1.0e-3: the model's own
    O(h^2) lateral-mass deficit, 1.997 instead of 2).  So the discrepancy of the
    xfail above is that term and nothing else."""
    body = _body()
    x_fe = body.fe.nodes[:, 0]
    half = 0.5 * STRIP["length"]
    rho_a = STRIP["density"] * STRIP["height"] * STRIP["width"]
    for mode in (0, 1):
        y, slopes = _mode_shape(mode)
        dspline = CubicHermiteSpline(x_fe, y, slopes).derivative()
        xs = np.linspace(-half, half, 40001)
        f = 0.5 * rho_a * (half**2 - xs**2) * dspline(xs) ** 2
        geometric = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(xs)))
        h80, h160 = _chain_izz_hessian(mode, 80), _chain_izz_hessian(mode, 160)
        chain = h160 + (h160 - h80) / 3.0
        assert _model_izz_hessian(mode) - 2.0 * geometric == pytest.approx(chain, rel=2e-3)
