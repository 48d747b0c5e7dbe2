"""Articulated objects: rigid parts joined by compliant joints.

Coordinates.  The parts are described like the nodes of an FE model (one node a
part, at its attachment point ``X_k``: the grasp point when an arm holds it,
else its centre of mass) and reduced on the free-free modal basis of that model
(:func:`articulated_model`: each node's mass block is the part's rigid inertia
about it at rest, each joint a linearised spring).  This fixes the
coordinates: with the object frame R_p (``p``, ``R``) and the elastic
coordinates ``q_e``, part k's node sits at ``p + R s_k``, ``s_k = X_k +
Phi_d(k) q_e``, and the part is turned by ``E_k = exp([theta_k]x)``,
``theta_k = Phi_r(k) q_e`` (R_p axes; planar: a rotation about z by
``theta_k,z``).

Dynamics (:class:`ArticulatedBody`).  Each part is then a RIGID BODY with these
exact kinematics: its centre of mass is at ``c_k = s_k + E_k rho_k``
(``rho_k = com_k - X_k``), turning with the part's own rotation, its inertia
about it is ``E_k I_k E_k^T``; with ``nu_b = [v_b; W; qd_e]`` (body axes of
R_p) its COM velocity and angular velocity in R_p axes are

    V_k = A_k nu_b,  A_k = [I, -[c_k]x, Phi_d(k) - [E_k rho_k]x J_l(theta_k) Phi_r(k)],
    O_k = B_k nu_b,  B_k = [0,  I,      J_l(theta_k) Phi_r(k)],

``J_l`` the left Jacobian of SO(3) (the identity on the planar z rates).  Kane's
equations for the generalised speeds ``nu_b`` give ``M_b = sum m A^T A + B^T I B``
and the velocity terms ``sum m A^T (Adot nu + W x V) + B^T (I (Bdot nu + W x O) +
O x I O)`` (the inertial accelerations written in R_p axes); gravity acts at
each ``c_k``.  A joint at point J between parts a and b is a spring on the
EXACT relative pose of b's copy of J seen from a's: translation
``delta_t = E_a^T (s_b + E_b (J - X_b) - s_a - E_a (J - X_a))`` (a's axes) and
rotation ``delta_r = log(E_a^T E_b)`` (planar: ``theta_b,z - theta_a,z``),
``U = 1/2 sum k_i delta_i^2``, one stiffness per direction; its dashpot, when
the config gives no modal damping, acts on ``delta-dot`` likewise.  At rest
(``q_e = 0``) all of this equals the FE model's linearisation, so the modes,
``K_ee`` and the natural frequencies are unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from coopctl.errors import ConfigError
from coopctl.model.mdh import check_inertia_tensor
from coopctl.model.objects.fem import FEModel
from coopctl.model.objects.flexible import Evaluation, FlexibleBody, grasp_bias
from coopctl.model.spatial import Array, cross, skew


@dataclass(frozen=True)
class RigidPart:
    """One rigid part.

    Attributes
    ----------
    name
        Part name.
    mass
        [kg].
    com
        Centre of mass in R_p at rest [m], shape (3,).
    inertia
        Inertia about the centre of mass, R_p axes [kg m^2], shape (3, 3).
    node
        Attachment point (the FE node) in R_p [m], shape (3,).
    """

    name: str
    mass: float
    com: Array
    inertia: Array
    node: Array


@dataclass(frozen=True)
class CompliantJoint:
    """A spring-damper between two parts.

    Attributes
    ----------
    parts
        Indices of the two parts.
    position
        Joint point in R_p [m], shape (3,).
    stiffness
        Per direction [N/m, N m/rad]: (kx, ky, krz) planar, or
        (kx, ky, kz, krx, kry, krz) spatial.
    damping
        Per direction [N s/m, N m s/rad], same layout, or None.
    """

    parts: tuple[int, int]
    position: Array
    stiffness: Array
    damping: Array | None = None


def _node_mass(part: RigidPart, planar: bool, field: str) -> Array:
    if not np.isfinite(part.mass) or part.mass <= 0:
        raise ConfigError(f"{field}.mass", f"must be a positive mass in kg, got {part.mass}")
    check_inertia_tensor(part.inertia, f"{field}.inertia")
    c = np.asarray(part.com, float) - np.asarray(part.node, float)
    cx = skew(c)
    m = part.mass
    blk = np.block([[m * np.eye(3), -m * cx], [m * cx, part.inertia - m * cx @ cx]])
    if planar:
        blk = blk[np.ix_([0, 1, 5], [0, 1, 5])]
    # Positive definite in exact arithmetic; in double precision only while the
    # centre of mass lies at a sane distance from the node (the spatial inertia's
    # entries grow as m |c|^2): refuse, naming the offset, where it is not.
    lam = np.linalg.eigvalsh(0.5 * (blk + blk.T))
    if not lam[0] > 1e-12 * lam[-1]:
        raise ConfigError(
            f"{field}.com",
            f"the centre of mass lies {np.linalg.norm(c):.3g} m from the part's node "
            f"{np.asarray(part.node, float).tolist()}: its inertia about the node is not "
            "positive definite in double precision (eigenvalue ratio "
            f"{lam[0] / lam[-1]:.3g}); give com and node in metres within the object")
    return np.asarray(blk, dtype=float)


def articulated_model(parts: Sequence[RigidPart], joints: Sequence[CompliantJoint],
                      planar: bool) -> tuple[FEModel, Array]:
    """Mass, stiffness (and physical damping) of parts joined by compliant joints.

    Returns
    -------
    (FEModel, damping)
        The FE model (one node a part) and the physical damping matrix
        (n_dof, n_dof) [N s/m ...], zero where no joint damping is given.
    """
    dpn = 3 if planar else 6
    n = len(parts)
    if n < 2:
        raise ConfigError("object.parts", "an articulated object needs at least two parts")
    mass = np.zeros((n * dpn, n * dpn))
    for k, p in enumerate(parts):
        mass[k * dpn:(k + 1) * dpn, k * dpn:(k + 1) * dpn] = _node_mass(
            p, planar, f"object.parts[{k}]")
    stiff = np.zeros_like(mass)
    damp = np.zeros_like(mass)
    nodes = np.array([np.asarray(p.node, float) for p in parts])
    for j, jt in enumerate(joints):
        field = f"object.joints[{j}]"
        a, b = jt.parts
        if a == b or not (0 <= a < n and 0 <= b < n):
            raise ConfigError(f"{field}.parts", f"must name two different parts, got {jt.parts}")
        k_dir = np.asarray(jt.stiffness, float)
        if k_dir.shape != (dpn,) or np.any(k_dir <= 0) or not np.all(np.isfinite(k_dir)):
            raise ConfigError(f"{field}.stiffness",
                              f"need {dpn} positive stiffnesses (one per direction), got "
                              f"{k_dir.tolist()}")
        # Relative motion at J: C (6 x n*6) in full 6-D, then restricted to the plane.
        c6 = np.zeros((6, n * 6))
        for sign, part in ((1.0, a), (-1.0, b)):
            arm = np.asarray(jt.position, float) - nodes[part]
            blk = np.zeros((6, 6))
            blk[:3, :3] = np.eye(3)
            blk[:3, 3:] = -skew(arm)
            blk[3:, 3:] = np.eye(3)
            c6[:, part * 6:(part + 1) * 6] = sign * blk
        if planar:
            idx = np.array([0, 1, 5])
            cols = np.array([[6 * k + i for i in idx] for k in range(n)]).ravel()
            c = c6[np.ix_(idx, cols)]
        else:
            c = c6
        stiff += c.T @ np.diag(k_dir) @ c
        if jt.damping is not None:
            d_dir = np.asarray(jt.damping, float)
            if d_dir.shape != (dpn,) or np.any(d_dir < 0):
                raise ConfigError(f"{field}.damping", f"need {dpn} non-negative values")
            damp += c.T @ np.diag(d_dir) @ c
    return FEModel(mass, stiff, nodes, dpn), damp


# Taylor coefficients (t = |theta|) of the left Jacobian
# J_l = I + a [theta]x + b [theta]x^2, a = (1 - cos t)/t^2, b = (t - sin t)/t^3, and of
# a'(t)/t, b'(t)/t; used below t = 0.5, where the closed forms lose digits to
# cancellation (the first omitted term is below 1e-14 relative there).
_SERIES_A = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)
_SERIES_B = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)
_SERIES_DA = (-1 / 12, 1 / 180, -1 / 6720, 1 / 453600, -1 / 47900160)
_SERIES_DB = (-1 / 60, 1 / 1260, -1 / 60480, 1 / 4989600, -1 / 622702080)


def _series(coeffs: tuple[float, ...], t2: float) -> float:
    out = 0.0
    for c in reversed(coeffs):
        out = out * t2 + c
    return out


def _left_jacobian(theta: Array) -> tuple[Array, tuple[float, float, float, float]]:
    """Return the left Jacobian ``J_l(theta)`` (3, 3) and ``(a, b, a'/t, b'/t)``.

    ``J_l(theta)`` gives ``exp([theta]x)`` 's rate: ``Edot E^T = [J_l thetadot]x``.
    """
    t2 = float(theta @ theta)
    if t2 < 0.25:
        a, b = _series(_SERIES_A, t2), _series(_SERIES_B, t2)
        da, db = _series(_SERIES_DA, t2), _series(_SERIES_DB, t2)
    else:
        t = np.sqrt(t2)
        s, c = np.sin(t), np.cos(t)
        a, b = (1.0 - c) / t2, (t - s) / (t2 * t)
        da = (t * s - 2.0 * (1.0 - c)) / (t2 * t2)
        db = (3.0 * s - t * (2.0 + c)) / (t2 * t2 * t)
    tx = skew(theta)
    return np.eye(3) + a * tx + b * (tx @ tx), (a, b, da, db)


def _left_jacobian_rate(theta: Array, rate: Array, coeffs: tuple[float, float, float, float]
                        ) -> Array:
    """Return ``Jdot_l rate`` for ``thetadot = rate``.

    ``Jdot_l rate = adot th x r + bdot th x (th x r) + b r x (th x r)`` with
    ``adot = (a'/t) th . r``, ``bdot = (b'/t) th . r``.
    """
    _, b, da, db = coeffs
    dot = float(theta @ rate)
    txr = cross(theta, rate)
    return np.asarray(da * dot * txr + db * dot * cross(theta, txr) + b * cross(rate, txr))


@dataclass(frozen=True)
class _PartState:
    """One part's kinematics at q_e (R_p axes)."""

    rot: Array  # E_k
    s: Array  # node position s_k
    r: Array  # E_k rho_k, node to COM
    c: Array  # COM c_k
    inertia: Array  # E_k I_k E_k^T
    a_e: Array  # elastic columns of A_k (3, N)
    b_e: Array  # elastic columns of B_k: J_l Phi_r (3, N)
    theta: Array
    coeffs: tuple[float, float, float, float] | None  # None: planar (J_l = I)


@dataclass(frozen=True, eq=False)
class ArticulatedBody(FlexibleBody):
    """Rigid parts joined by compliant joints, exact part kinematics (module docstring).

    The coordinates, modal basis, grasp nodes and rest matrices are those of
    :class:`FlexibleBody` on the parts' FE model (so ``fe``, ``basis``,
    ``stiffness`` = K_ee at rest and ``damping`` keep their meaning); the
    inertia, gravity and spring terms are the parts' exact rigid-body ones at
    the current deflection.  ``evaluation`` has no effect (one evaluation).

    Attributes
    ----------
    parts, joints
        The parts (in FE node order) and joints of :func:`articulated_model`.
    joint_damping
        True: the joints' dashpots act on the exact relative rates (the config
        gives no modal damping); False: ``damping`` (D_ee) acts on ``qd_e``.
    """

    parts: tuple[RigidPart, ...] = ()
    joints: tuple[CompliantJoint, ...] = ()
    joint_damping: bool = False
    _geo: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check one part per FE node and cache the parts' and joints' geometry."""
        super().__post_init__()
        n = self.fe.nodes.shape[0]
        if len(self.parts) != n:
            raise ConfigError("object.parts", f"{len(self.parts)} parts for {n} FE nodes")
        x = self.rest_nodes
        rows = []
        for k, p in enumerate(self.parts):
            pd_k, pr_k = self.node_shapes(k)
            rows.append((np.asarray(x[k], float), np.asarray(pd_k, float),
                         np.asarray(pr_k, float), float(p.mass),
                         np.asarray(p.com, float) - np.asarray(p.node, float),
                         np.asarray(p.inertia, float)))
        jrows = []
        for jt in self.joints:
            a, b = jt.parts
            at = np.asarray(jt.position, float)
            c_dir = np.zeros(len(jt.stiffness)) if jt.damping is None \
                else np.asarray(jt.damping, float)
            jrows.append((a, b, at - rows[a][0], at - rows[b][0],
                          np.asarray(jt.stiffness, float), c_dir))
        object.__setattr__(self, "_geo", {"parts": rows, "joints": jrows})

    def with_evaluation(self, evaluation: Evaluation) -> ArticulatedBody:
        """Return the same body (``evaluation`` has no effect on its terms)."""
        return ArticulatedBody(self.fe, self.basis, self.damping, evaluation, self.parts,
                               self.joints, self.joint_damping)

    # ------------------------------------------------------------ kinematics
    def _part_states(self, q: Array) -> list[_PartState]:
        """Return the parts' kinematics at ``q``.

        The last one is kept: one evaluation of mass, bias, gravity and springs needs it
        four times.
        """
        key = q.tobytes()
        last = self._geo.get("last")
        if last is not None and last[0] == key:
            return last[1]
        out = []
        planar = self.fe.planar
        for x, pd, pr, _, rho, inertia in self._geo["parts"]:
            theta = pr @ q
            if planar:
                ang = float(theta[2])
                cz, sz = np.cos(ang), np.sin(ang)
                rot = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
                b_e, coeffs = pr, None
            else:
                rot = np.asarray(pin.exp3(theta), dtype=float)
                jl, coeffs = _left_jacobian(theta)
                b_e = jl @ pr
            s = x + pd @ q
            r = rot @ rho
            out.append(_PartState(rot, s, r, s + r, rot @ inertia @ rot.T,
                                  pd - skew(r) @ b_e, b_e, theta, coeffs))
        self._geo["last"] = (key, out)
        return out

    @staticmethod
    def _rigid_rows(ps: _PartState, n_e: int) -> tuple[Array, Array]:
        """``(A_k, B_k)``, each (3, 6 + N)."""
        a = np.zeros((3, 6 + n_e))
        a[:, :3] = np.eye(3)
        a[:, 3:6] = -skew(ps.c)
        a[:, 6:] = ps.a_e
        b = np.zeros((3, 6 + n_e))
        b[:, 3:6] = np.eye(3)
        b[:, 6:] = ps.b_e
        return a, b

    # ------------------------------------------------------- body-axes terms
    def body_mass_matrix(self, q_e: Array) -> Array:
        """``M_b = sum_k m_k A_k^T A_k + B_k^T (E_k I_k E_k^T) B_k``, shape (6+N, 6+N)."""
        n_e = q_e.shape[0]
        m = np.zeros((6 + n_e, 6 + n_e))
        for ps, row in zip(self._part_states(q_e), self._geo["parts"],
                           strict=True):
            a, b = self._rigid_rows(ps, n_e)
            m += row[3] * (a.T @ a) + b.T @ ps.inertia @ b
        return 0.5 * (m + m.T)

    def body_velocity_terms(self, q_e: Array, nu_b: Array) -> tuple[Array, Array]:
        """``(M_b, b_b)`` by Kane's equations on the speeds ``nu_b`` (module docstring).

        Per part, with ``w_rel = J_l Phi_r qd_e``, ``beta = Jdot_l Phi_r qd_e``
        (zero planar) and ``cdot = Phi_d qd_e + w_rel x r``:
        ``Adot nu = W x cdot + beta x r + w_rel x (w_rel x r)``, ``Bdot nu = beta``;
        ``b_b = sum m A^T (Adot nu + W x V) + B^T (I (beta + W x O) + O x I O)``.
        """
        n_e = q_e.shape[0]
        qd, w = nu_b[6:], nu_b[3:6]
        m = np.zeros((6 + n_e, 6 + n_e))
        bias = np.zeros(6 + n_e)
        for ps, row in zip(self._part_states(q_e), self._geo["parts"],
                           strict=True):
            mass, pr = row[3], row[2]
            a, b = self._rigid_rows(ps, n_e)
            m += mass * (a.T @ a) + b.T @ ps.inertia @ b
            w_rel = ps.b_e @ qd
            beta = np.zeros(3) if ps.coeffs is None else \
                _left_jacobian_rate(ps.theta, pr @ qd, ps.coeffs)
            v, om = a @ nu_b, b @ nu_b
            cdot = row[1] @ qd + cross(w_rel, ps.r)
            acc = (cross(w, cdot) + cross(beta, ps.r) + cross(w_rel, cross(w_rel, ps.r))
                   + cross(w, v))
            iom = ps.inertia @ om
            alpha = beta + cross(w, om)
            bias += mass * (a.T @ acc) + b.T @ (ps.inertia @ alpha + cross(om, iom))
        return 0.5 * (m + m.T), bias

    # ---------------------------------------------------------------- gravity
    def first_moment(self, q_e: Array) -> Array:
        """``s(q_e) = sum_k m_k c_k`` about R_p's origin, R_p axes [kg m], shape (3,)."""
        out = np.zeros(3)
        for ps, row in zip(self._part_states(q_e), self._geo["parts"],
                           strict=True):
            out += row[3] * ps.c
        return out

    def _gravity_body(self, rotation: Array, q_e: Array, gravity: Array) -> Array:
        """``sum_k A_k^T m_k g_b``: gravity at each part's COM, body axes, (6+N,)."""
        g_b = rotation.T @ gravity
        out = np.zeros(6 + q_e.shape[0])
        for ps, row in zip(self._part_states(q_e), self._geo["parts"],
                           strict=True):
            mg = row[3] * g_b
            out[:3] += mg
            out[3:6] += cross(ps.c, mg)
            out[6:] += ps.a_e.T @ mg
        return out

    # ----------------------------------------------------------------- joints
    def joint_deflections(self, q_e: Array) -> list[tuple[Array, Array]]:
        """Return, per joint, ``(delta, d delta / d q_e)``.

        ``delta`` is the exact relative pose of the child's copy of J from the parent's
        (module docstring), (3,) planar ``(dx, dy, drz)`` or (6,)
        ``(dx, dy, dz, log(E_a^T E_b))``; ``d delta / d q_e`` is its Jacobian (3 or 6, N).
        """
        states = self._part_states(q_e)
        out = []
        for a, b, la, lb, _, _ in self._geo["joints"]:
            pa, pb = states[a], states[b]
            ea, eb = pa.rot @ la, pb.rot @ lb
            d = (pb.s + eb) - (pa.s + ea)
            pd_a, pd_b = self._geo["parts"][a][1], self._geo["parts"][b][1]
            dd = (pd_b - skew(eb) @ pb.b_e) - (pd_a - skew(ea) @ pa.b_e)
            jt = pa.rot.T @ (dd + skew(d) @ pa.b_e)
            dt = pa.rot.T @ d
            if self.fe.planar:
                delta = np.array([dt[0], dt[1], pb.theta[2] - pa.theta[2]])
                jac = np.vstack([jt[:2], (pb.b_e - pa.b_e)[2:3]])
            else:
                rel = pa.rot.T @ pb.rot
                delta = np.concatenate([dt, pin.log3(rel)])
                jac = np.vstack([jt, pin.Jlog3(rel) @ pb.rot.T @ (pb.b_e - pa.b_e)])
            out.append((delta, jac))
        return out

    def elastic_force(self, q_e: Array, qd_e: Array) -> Array:
        """``sum_j J_j^T (K_j delta_j [+ C_j J_j qd_e])`` (+ ``D_ee qd_e``), shape (N,)."""
        out = np.zeros(q_e.shape[0])
        for (delta, jac), row in zip(self.joint_deflections(q_e), self._geo["joints"],
                                     strict=True):
            f = row[4] * delta
            if self.joint_damping:
                f = f + row[5] * (jac @ qd_e)
            out += jac.T @ f
        if not self.joint_damping:
            out += self.damping @ qd_e
        return out

    def elastic_energy(self, q_e: Array) -> float:
        """``1/2 sum_j delta_j^T K_j delta_j`` [J]."""
        energy = 0.0
        for (delta, _), row in zip(self.joint_deflections(q_e), self._geo["joints"],
                                   strict=True):
            energy += 0.5 * float(delta @ (row[4] * delta))
        return energy

    # ----------------------------------------------------------------- grasps
    def grasp_map(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, position: Array,
        node: int | None,
    ) -> tuple[Array, Array, Array]:
        """Return ``W_i``, ``h_i`` and ``r_i`` as :meth:`FlexibleBody.grasp_map` does.

        Spatial: the node frame's rate is ``w + R J_l Phi_r qd_e`` and its bias
        ``w x (R J_l Phi_r qd_e) + R Jdot_l ...``.
        """
        w_map, h, r = super().grasp_map(rotation, twist, q_e, qd_e, position, node)
        if self.fe.planar or node is None:
            return w_map, h, r
        pd, pr = self.node_shapes(node)
        theta = pr @ q_e
        jl, coeffs = _left_jacobian(theta)
        rjp = rotation @ jl @ pr
        w_map[6:, 3:] = rjp.T
        beta = _left_jacobian_rate(theta, pr @ qd_e, coeffs)
        ud = rotation @ pd @ qd_e
        h = grasp_bias(twist[3:], r, ud, rjp @ qd_e)
        h[3:] += rotation @ beta
        return w_map, h, r
