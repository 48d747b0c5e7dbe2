"""A free planar strip as a lumped chain of rigid segments, for moving-state checks.

Independent of coopctl's object model (built from the strip's raw geometry and
material only, no FE, no modes): K rigid segments of length h = L/K, mass
rho A h, I_zz = m h^2 / 12 about each centre (Euler-Bernoulli: no rotary
inertia of the section), in one Pinocchio tree:

* segment 0 (the left end, x = -L/2 at rest) on a planar floating joint
  (JointModelPlanar: configuration (x, y, cos th, sin th), velocity the
  segment's body twist (vx, vy, wz) in its own axes);
* segment s > 0 on segment s-1 by a revolute z joint at their common end, with
  a rotational spring k = E I / h (the strip is axially rigid).

The chain is geometrically exact (large rotations of every segment), so its
velocity-squared terms contain what any continuum strip has at moving states:
the centrifugal tension of a spinning strip and, through the segments'
foreshortening, its bending (geometric) stiffening.

Gravity is off.  Since the base velocity is the body twist, the accelerations
do not depend on the base pose: the reduced state is (joint angles alpha,
velocity v = [base twist; alpha dot]).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import scipy.linalg as sla


class LumpedStrip:
    """A free, straight-at-rest strip of K rigid segments with rotational springs.

    Parameters
    ----------
    length, height, width
        Strip length, in-plane section height (bending), out-of-plane width [m].
    youngs_modulus, density
        [Pa], [kg/m^3].
    segments
        K.
    """

    def __init__(self, length: float, height: float, width: float, youngs_modulus: float,
                 density: float, segments: int) -> None:
        self.length, self.segments = float(length), int(segments)
        area = height * width
        ei = youngs_modulus * width * height**3 / 12.0
        h = self.length / segments
        self.h = h
        self.segment_mass = density * area * h
        izz = self.segment_mass * h**2 / 12.0
        model = pin.Model()
        model.gravity = pin.Motion.Zero()
        jid = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "seg0")
        self.joints = [jid]
        inertia = pin.Inertia(self.segment_mass, np.array([0.5 * h, 0.0, 0.0]),
                              izz * np.eye(3))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        for s in range(1, segments):
            jid = model.addJoint(jid, pin.JointModelRZ(),
                                 pin.SE3(np.eye(3), np.array([h, 0.0, 0.0])), f"seg{s}")
            model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
            self.joints.append(jid)
        self.model, self.data = model, model.createData()
        self.spring = ei / h
        self.n_joint = segments - 1

    # ---------------------------------------------------------------- state
    def configuration(self, alpha: np.ndarray) -> np.ndarray:
        """q with segment 0's left end at (-L/2, 0), axes aligned, joint angles alpha."""
        return np.concatenate([[-0.5 * self.length, 0.0, 1.0, 0.0], alpha])

    def spin_velocity(self, omega: float) -> np.ndarray:
        """v of the straight chain spinning at ``omega`` about its centre: segment 0's
        body twist (the left end moves at omega x (-L/2, 0)), joints at rest."""
        v = np.zeros(self.model.nv)
        v[1], v[2] = -0.5 * self.length * omega, omega
        return v

    def segment_centres(self, alpha: np.ndarray) -> np.ndarray:
        """World centres of the segments (x, y), shape (K, 2)."""
        q = self.configuration(alpha)
        pin.forwardKinematics(self.model, self.data, q)
        return np.array([(self.data.oMi[j].act(np.array([0.5 * self.h, 0.0, 0.0])))[:2]
                         for j in self.joints])

    def izz(self, alpha: np.ndarray) -> float:
        """Moment of inertia about the total centre of mass at joint angles alpha."""
        c = self.segment_centres(alpha)
        c = c - c.mean(axis=0)  # equal segment masses
        return float(self.segment_mass * (np.sum(c**2) + self.segments * self.h**2 / 12.0))

    def joint_angles_for(self, y_nodes: np.ndarray) -> np.ndarray:
        """Joint angles whose tangent (first order) field is the transverse
        displacement ``y_nodes`` at the K+1 segment ends: slope differences."""
        slopes = np.diff(y_nodes) / self.h
        return np.diff(slopes)

    # ------------------------------------------------------------- dynamics
    def _linearised(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of B zdot = A z for z = (d alpha, d v) about the steady spin."""
        model, data = self.model, self.data
        nv, nj = model.nv, self.n_joint
        q = self.configuration(np.zeros(nj))
        v = self.spin_velocity(omega)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        # d(nle)/dq, d(nle)/dv from the RNEA derivatives at zero acceleration.
        dq, dv, _ = pin.computeRNEADerivatives(model, data, q, v, np.zeros(nv))
        dq = np.array(dq)
        dv = np.array(dv)
        tau_ref = pin.rnea(model, data, q, v, np.zeros(nv))
        if np.abs(tau_ref).max() > 1e-9 * max(1.0, np.abs(m).max() * omega**2):
            raise RuntimeError("the straight spinning chain is not a relative equilibrium")
        # M dv' + dnle/dv dv + (dnle/dalpha + k) dalpha = 0,  dalpha' = dv_joint.
        stiff = dq[:, 3:] + self.spring * np.vstack([np.zeros((3, nj)), np.eye(nj)])
        n = nj + nv
        a = np.zeros((n, n))
        b = np.zeros((n, n))
        a[:nj, nj + 3:] = np.eye(nj)
        b[:nj, :nj] = np.eye(nj)
        a[nj:, :nj] = -stiff
        a[nj:, nj:] = -dv
        b[nj:, nj:] = m
        return a, b

    def spin_frequencies(self, omega: float, count: int) -> np.ndarray:
        """The ``count`` lowest elastic frequencies [rad/s] of small motions about the
        steady spin at ``omega`` [rad/s] (the zero eigenvalues of the conserved
        momenta left out), ascending."""
        a, b = self._linearised(omega)
        lam = sla.eigvals(a, b)
        lam = lam[np.isfinite(lam)]
        # One of each +-i omega pair.  Left out: the zeros and +-i omega of the
        # conserved momenta (the linear momentum turns at omega in the body axes).
        w = np.sort(lam.imag[lam.imag > 10.0 * (1.0 + abs(omega))])
        return w[:count]
