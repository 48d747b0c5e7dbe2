"""paper_articulated's direct dynamics at MOVING states against its parts as bodies.

The reference (:mod:`tests.reference.bodies`) models the two halves as two
Pinocchio bodies: the left one floating on PX-PY-RZ, the right one on a planar
joint (PX-PY-RZ at the joint point, springs k_x = k_y = 1e4 N/m, k_theta =
50 N m/rad on its coordinates), each arm's grasp frame closed on its half by a
loop constraint, KKT solve with crba/rnea/frame Jacobians.  It shares no code
with coopctl's object model; coopctl's state (R_p's pose, its twist ``(vx, vy,
wz)`` of R_p's ORIGIN in world axes, and the modal ``q_e``, ``qd_e`` whose
definition is coopctl's ``Phi``) is mapped to the bodies' coordinates and the
accelerations mapped back (module docstring of the reference).

Compared: the object acceleration ``(ax, ay)`` of R_p's origin and ``alpha_z``
(world axes), the elastic accelerations and both grasp wrenches ``(fx, fy,
nz)`` applied by the arms, world axes, about the grasp points.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest

import coopctl
from coopctl.model.objects.articulated import (
    ArticulatedBody,
    CompliantJoint,
    RigidPart,
    articulated_model,
)
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.objects.modal import free_free_modes, modal_damping
from tests.conftest import config_dict, random_pose, shipped
from tests.reference.bodies import ArticulatedBodies

# Every comparison is against round-off-level agreement (the bodies' KKT solve and
# coopctl's Cholesky solve): .ci/run repeats these under another BLAS kernel.
pytestmark = pytest.mark.numeric

N_STATES = 50
#: Working range of the sampled states: joint deflections (dx, dy [m], dtheta [rad]),
#: their rates, R_p's twist (vx, vy [m/s], wz [rad/s]) and the torques [N m].
DEFLECTION = np.array([3e-3, 3e-3, 0.03])
DEFLECTION_RATE = np.array([0.02, 0.02, 0.3])
TWIST = np.array([1.0, 1.0, 2.0])
TORQUE = 20.0
#: Agreement required of the fixed model: the measured worst relative error over the
#: 50 states is 5.4e-13 (object acceleration: linear 3.5e-15, angular 4.9e-13; elastic
#: accelerations 1.2e-13; wrenches 5.4e-13 / 1.1e-13), the
#: round-off of two direct solves with cond(M_sys) ~ 1e2-1e3; 1e-9 is >1000x above
#: that and >1e5x below the old representation's error (next test).
TOLERANCE = 1e-9


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-300)


@cache
def _setup() -> tuple[coopctl.CooperativeSystem, ArticulatedBodies]:
    system = shipped("paper_articulated")
    phi = system.obj.basis.phi  # type: ignore[attr-defined]
    return system, ArticulatedBodies(config_dict("paper_articulated"), phi)


def _joint_map(ref: ArticulatedBodies) -> np.ndarray:
    """d(dx, dy, dtheta)/d q_e at rest (the reference's own map), shape (3, 3)."""
    return ref.jacobian(np.zeros(6))[3:6, 3:6]


@cache
def _states() -> tuple[tuple[coopctl.SystemState, np.ndarray], ...]:
    """50 seeded moving states (deflections, rates and twists in the working range)
    with random torques."""
    system, ref = _setup()
    jmap = _joint_map(ref)
    rng = np.random.default_rng(20250301)
    out = []
    for _ in range(N_STATES):
        q_e = np.linalg.solve(jmap, DEFLECTION * rng.uniform(-1, 1, 3))
        qd_e = np.linalg.solve(jmap, DEFLECTION_RATE * rng.uniform(-1, 1, 3))
        twist = TWIST * rng.uniform(-1, 1, 3)
        st = system.state_at(random_pose(system, rng), twist, q_e, qd_e)
        out.append((st, TORQUE * rng.normal(size=system.n_actuated)))
    return tuple(out)


def _errors(system: coopctl.CooperativeSystem, ref: ArticulatedBodies
            ) -> dict[str, float]:
    """Worst relative error per quantity over the 50 states (and the loop residuals)."""
    worst = dict.fromkeys(("linear", "angular", "elastic", "wrench0", "wrench1",
                           "closure"), 0.0)
    for st0, tau in _states():
        # The same state made by ``system`` itself (a state belongs to its system).
        st = system.state_at(st0.pose, st0.twist, st0.q_e, st0.qd_e, warm_start=st0.arm_q)
        res = system.direct_dynamics(st, tau)
        out = ref.solve(st.pose, st.twist, st.q_e, st.qd_e, list(st.arm_q), list(st.arm_qd),
                        tau)
        worst["closure"] = max(worst["closure"], out.position_residual, out.velocity_residual)
        acc, acc_ref = res.object_acceleration, out.object_acceleration
        worst["linear"] = max(worst["linear"], _rel(acc[:2], acc_ref[:2]))
        worst["angular"] = max(worst["angular"], _rel(acc[2:], acc_ref[2:]))
        worst["elastic"] = max(worst["elastic"], _rel(res.elastic_acceleration,
                                                      out.elastic_acceleration))
        for k in range(2):
            worst[f"wrench{k}"] = max(worst[f"wrench{k}"], _rel(res.grasp_wrenches[k],
                                                                out.grasp_wrenches[k]))
    return worst


def test_reference_state_map_is_consistent() -> None:
    """The reference's map from coopctl's coordinates is what coopctl defines.

    * ``G = dz/dx`` (hand-written) equals the complex-step Jacobian of ``z = f(x)``
      (exact to round-off: measured 9e-16; bound 1e-13);
    * at rest, coopctl's modes are mass-orthonormal on the BODIES' inertia and
      M-orthogonal to the rigid motion of R_p (mean axes), and the bodies' spring
      stiffness is ``diag(omega^2)`` with coopctl's omega: measured <= 1e-14
      relative; bound 1e-10 (a modelling difference shows at O(1)).
    """
    system, ref = _setup()
    x = np.array([0.6, 0.6, 0.3, 2e-3, -1e-3, 4e-3])
    step = 1e-30
    g_cs = np.column_stack([np.imag(ref.coordinates(x + 1j * step * e)) / step
                            for e in np.eye(6)])
    assert np.abs(g_cs - ref.jacobian(x)).max() < 1e-13
    m_x = ref.mass_x
    assert np.abs(m_x[3:, 3:] - np.eye(3)).max() < 1e-10
    assert np.abs(m_x[:3, 3:]).max() < 1e-10
    omega = system.obj.basis.omega  # type: ignore[attr-defined]
    k_ee = ref.stiffness_x[3:, 3:]
    assert np.abs(k_ee - np.diag(omega**2)).max() < 1e-10 * omega.max() ** 2
    np.testing.assert_allclose(ref.omega, omega, rtol=1e-10)
    # The damping as configured: modal, ratio 0.01 on each mode.
    np.testing.assert_allclose(np.diag(ref.damping_modal), np.diag(  # type: ignore[arg-type]
        modal_damping(omega, 0.01)), rtol=1e-10)


def test_direct_dynamics_matches_bodies_at_moving_states() -> None:
    """50 moving states: every quantity within 1e-9 relative of the bodies' model.

    coopctl's grasp kinematics closes the reference's loops to round-off
    (measured 1.3e-15; bound 1e-12).  Angular convention: ``alpha_z`` is the
    rotation acceleration of R_p (= d wz / dt), the linear part the
    acceleration of R_p's origin, world axes.
    """
    system, ref = _setup()
    worst = _errors(system, ref)
    print(f"\nfixed model vs bodies, worst relative errors over {N_STATES} states: {worst}")
    assert worst.pop("closure") < 1e-12
    assert max(worst.values()) < TOLERANCE, worst


def test_old_node_representation_fails_at_moving_states() -> None:
    """The old representation (each part a FE node with its rigid inertia about the
    node as a constant mass block, COM offset fixed in R_p, linearised springs)
    evaluated through :class:`FlexibleBody` on the same coordinates.

    Measured worst relative errors over the 50 states: object acceleration 3.8e-3
    (linear) / 5.5e-2 (angular), elastic accelerations 1.9e-2, grasp wrenches
    0.19 / 0.074.  Before the flexible body's coupling fix (next test) it was
    7.0e-3 / 4.7e-2 / 1.9e-2 / 0.20 / 0.073, with a twist-only part of 3.3e-3
    and 0.24 N.  Bound: at least 1e-4 (the smallest measured is 38x above it,
    1e5x above TOLERANCE): this model fails the test.
    """
    system, ref = _setup()
    obj = system.obj
    assert isinstance(obj, ArticulatedBody)
    old = dataclasses.replace(system, obj=FlexibleBody(obj.fe, obj.basis, obj.damping))
    worst = _errors(old, ref)
    print(f"\nold node representation vs bodies, worst relative errors: {worst}")
    assert worst.pop("closure") < 1e-12  # the grasp kinematics are the same
    assert min(worst.values()) > 1e-4, worst


def test_old_representation_is_wrong_where_the_parts_are_deflected() -> None:
    """Where the old node representation's error lies, the fixed model at round-off.

    * At zero deflection it is exact whatever the twist: twists 0, (0.25, 0.25, 0.5)
      and twice that give grasp wrenches within 1e-10 relative of the bodies'
      (measured 1.9e-13).  The error quadratic in the twist that the issue found
      (equal extra forces on both grasps, opposite moments) was the flexible body's
      rotation-translation coupling, interpolated linearly along the mesh
      (``FlexibleBody``'s ``A1``, now the FE first moment): with it fixed, the old
      representation's twist-only error is gone too.
    * At rest and deflected, its error grows with the square of the deflection
      (the linearised spring geometry and the centre-of-mass offsets held in R_p):
      0.035, 0.14, 0.56 N (norm of both wrenches) at half, once and twice
      (1, -1 mm, 0.01 rad) at the joint, ratio 4.0 per doubling (asserted 3.7 to
      4.3, room for the O(q^3) part), while the fixed model stays within 1e-10
      relative (measured 9e-14).
    """
    system, ref = _setup()
    obj = system.obj
    assert isinstance(obj, FlexibleBody)
    old = dataclasses.replace(system, obj=FlexibleBody(obj.fe, obj.basis, obj.damping))
    tau = np.array([10.0, -5.0, 3.0, -8.0, 6.0, -2.0])
    jmap = _joint_map(ref)

    def errors(twist: np.ndarray, q_e: np.ndarray) -> tuple[float, float, float]:
        out = []
        for model in (old, system):
            st = model.state_at(system.nominal_pose, twist, q_e, np.zeros(3))
            res = ref.solve(st.pose, st.twist, st.q_e, st.qd_e, list(st.arm_q),
                            list(st.arm_qd), tau)
            f_ref = np.concatenate(res.grasp_wrenches)
            f = np.concatenate(model.direct_dynamics(st, tau).grasp_wrenches)
            out.append(float(np.linalg.norm(f - f_ref)))
        return out[0], out[1], float(np.linalg.norm(f_ref))

    for scale in (0.0, 1.0, 2.0):
        e_old, e_new, size = errors(scale * np.array([0.25, 0.25, 0.5]), np.zeros(3))
        assert e_old < 1e-10 * size and e_new < 1e-10 * size
    deflected = []
    for scale in (0.5, 1.0, 2.0):
        q_e = np.linalg.solve(jmap, scale * np.array([1e-3, -1e-3, 0.01]))
        e_old, e_new, size = errors(np.zeros(3), q_e)
        assert e_new < 1e-10 * size
        deflected.append(e_old)
    print(f"\nold wrench error at rest, deflection x0.5, x1, x2: {deflected}")
    assert 3.7 < deflected[1] / deflected[0] < 4.3
    assert 3.7 < deflected[2] / deflected[1] < 4.3


def _spatial_body() -> ArticulatedBody:
    """A spatial two-part object (uneven inertias, anisotropic springs)."""
    parts = [RigidPart("a", 1.0, np.array([-0.15, 0.01, 0.0]),
                       np.diag([0.002, 0.0075, 0.007]), np.array([-0.3, 0.0, 0.0])),
             RigidPart("b", 1.5, np.array([0.12, 0.0, -0.02]),
                       np.diag([0.003, 0.009, 0.0085]), np.array([0.3, 0.0, 0.0]))]
    joints = [CompliantJoint((0, 1), np.zeros(3),
                             np.array([1e4, 2e4, 1.5e4, 40.0, 60.0, 50.0]))]
    fe, _ = articulated_model(parts, joints, planar=False)
    basis = free_free_modes(fe, 6, 6)
    return ArticulatedBody(fe, basis, modal_damping(basis.omega, 0.01), "fast",
                           tuple(parts), tuple(joints))


@pytest.mark.parametrize("spatial", [False, True])
def test_velocity_terms_are_the_lagrangian_ones(spatial: bool) -> None:
    """Kane's velocity terms equal the Euler-Poincare form built from M_b alone:
    ``Mdot nu - [0; 0; dT/dq] + [W x P; W x L + v x P; 0]`` with ``Mdot`` and
    ``dT/dq`` by central differences of :meth:`body_mass_matrix` (step 1e-6,
    truncation ~1e-12 relative, round-off ~1e-10).  Measured ~1e-10 relative;
    bound 1e-7.  Spatial: the part rotations' left Jacobian and its rate, which
    the planar paper case does not exercise; the springs' force is checked
    against the gradient of their energy the same way (measured ~1e-10).
    """
    body = _spatial_body() if spatial else shipped("paper_articulated").obj
    assert isinstance(body, ArticulatedBody)
    n = body.n_elastic
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = 0.02 * rng.normal(size=n)
        nu = np.concatenate([rng.uniform(-1, 1, 3), 2 * rng.uniform(-1, 1, 3),
                             0.3 * rng.normal(size=n)])
        if not spatial:
            nu[[2, 3, 4]] = 0.0  # planar motion
        m, b = body.body_velocity_terms(q, nu)
        h = 1e-6
        dm = [(body.body_mass_matrix(q + h * e) - body.body_mass_matrix(q - h * e)) / (2 * h)
              for e in np.eye(n)]
        mdot_nu = sum((nu[6 + j] * dm[j] for j in range(n)), np.zeros((6 + n, 6 + n))) @ nu
        dtdq = np.array([0.5 * nu @ dm[j] @ nu for j in range(n)])
        lagrange = FlexibleBody._assemble_bias(m, nu, mdot_nu, dtdq)
        assert np.linalg.norm(b - lagrange) < 1e-7 * np.linalg.norm(lagrange)
        zero = np.zeros(n)
        grad = np.array([(body.elastic_energy(q + h * e) - body.elastic_energy(q - h * e))
                         / (2 * h) for e in np.eye(n)])
        force = body.elastic_force(q, zero)
        assert np.linalg.norm(force - grad) < 1e-7 * np.linalg.norm(force)
