"""Independent references for deformable objects: one Pinocchio tree plus loop closures.

Built from the raw YAML mapping only, sharing no code with coopctl's model
(the arms come from the modified-DH builder of :mod:`coopctl.testing.closed_chain`,
which is itself independent of coopctl).  Planar cells only.

The object is a chain of rigid bodies.  Its first body hangs on a PX-PY-RZ
chain from the world whose last frame is the object frame R_p (at the
object's centre, x along the object); every further body hangs on its parent
by spring joints:

* articulated object (``type: articulated``): each compliant joint is a
  PX-PY-RZ chain at the joint point (relative translation along the parent's
  axes, then relative rotation), with a spring ``-k q`` on each of the three;
* lumped flexible strip (``type: beam``): K rigid segments of length L/K,
  mass rho A L/K and I_zz = m (L/K)^2 / 12 about each centre, consecutive
  segments joined by a revolute z joint with a rotational spring
  k = E I / (L/K); the strip is axially rigid.

Each grasp closes a loop: the relative twist of the arm's grasp frame and the
object's grasp frame along vx, vy, wz is zero.  The constrained dynamics is the
KKT system of :mod:`coopctl.testing.closed_chain`,

    [M  Jc^T] [qdd ]   [S tau - nle - K q]
    [Jc   0 ] [-lam] = [     -gamma      ],

with ``lam`` the wrench the object applies on the arm (world axes, about the
grasp point), so the arm applies ``-lam`` on the object.  Linearised at rest
with gravity off and no preload (zero deflection, zero multipliers), the
closed chain's small motions live in ``null(Jc)`` and its natural frequencies
are the generalised eigenvalues of ``(Z^T K Z, Z^T M Z)``, ``Z = null(Jc)``,
the three rigid-mechanism ones being zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg as sla

from coopctl.testing.closed_chain import append_arms, loop_closure_rows, rpy_rotation

LWA = pin.LOCAL_WORLD_ALIGNED
PLANAR_ROWS = [0, 1, 5]  # vx, vy, wz of a [v; w] twist


def _inertia(mass: float, com: np.ndarray, izz: float) -> pin.Inertia:
    # Only I_zz plays a part in planar motion; izz * I keeps the tensor physical.
    return pin.Inertia(float(mass), np.asarray(com, float), float(izz) * np.eye(3))


@dataclass
class ReferenceDynamics:
    """Constrained direct dynamics of the reference at one state.

    Attributes
    ----------
    com_acceleration
        Acceleration of the object's total centre of mass, world (ax, ay) [m/s^2].
    grasp_wrenches
        Per arm, (fx, fy, nz) applied by the arm on the object, world axes,
        about the grasp point [N, N m].
    joint_accelerations
        Per arm, joint accelerations [rad/s^2].
    position_residual
        Largest loop-closure error (position and angle) at the state.
    """

    com_acceleration: np.ndarray
    grasp_wrenches: list[np.ndarray]
    joint_accelerations: list[np.ndarray]
    position_residual: float


class DeformableReference:
    """A planar coopctl config with an articulated object or a beam as a Pinocchio tree.

    Parameters
    ----------
    cfg
        The raw YAML mapping of a planar config.
    segments
        Number of rigid segments of a ``beam`` object (ignored otherwise).
    """

    def __init__(self, cfg: dict[str, Any], segments: int = 20) -> None:
        if cfg["task"] != "planar":
            raise ValueError("the deformable reference handles planar cells only")
        model, self.arm_grasp, self.arm_nv, self.actuated = append_arms(pin.Model(),
                                                                        cfg["arms"])
        self.n_arm = sum(self.arm_nv)
        # Object base: PX-PY-RZ from the world, last frame = R_p.
        j = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "obj_x")
        j = model.addJoint(j, pin.JointModelPY(), pin.SE3.Identity(), "obj_y")
        j = model.addJoint(j, pin.JointModelRZ(), pin.SE3.Identity(), "obj_th")
        self.base_joint = j
        # Spring joints: (index in v, stiffness).
        self.springs: list[tuple[int, float]] = []
        # Per body: (joint id, its joint frame's origin in R_p, mass, COM frame, COM in R_p).
        self.bodies: list[tuple[int, np.ndarray, float, str, np.ndarray]] = []
        obj = cfg["object"]
        kind = obj["type"]
        self.model = model
        if kind == "articulated":
            self._articulated(obj)
        elif kind == "beam":
            self._beam(obj, segments)
        else:
            raise ValueError(f"object type {kind!r} is not deformable")
        by_arm = {a["name"]: k for k, a in enumerate(cfg["arms"])}
        self.obj_grasp = [""] * len(cfg["arms"])
        for g in cfg["grasps"]:
            if g["type"] != "planar":
                raise ValueError("the deformable reference handles planar grasps only")
            k = by_arm[g["arm"]]
            pos = np.array(g["position"], float)
            jid, origin = self._body_at(pos)
            place = pin.SE3(rpy_rotation(g.get("rpy", [0, 0, 0])), pos - origin)
            name = f"obj_grasp{k}"
            self.model.addFrame(pin.Frame(name, jid, 0, place, pin.FrameType.OP_FRAME))
            self.obj_grasp[k] = name
        self.model.gravity = pin.Motion(np.array(cfg.get("gravity", [0, 0, -9.81]), float),
                                        np.zeros(3))
        self.data = self.model.createData()
        self.stiffness = np.zeros((self.model.nv, self.model.nv))
        for idx, k_s in self.springs:
            self.stiffness[idx, idx] = k_s

    # ------------------------------------------------------------- building
    def _add_body(self, jid: int, origin: np.ndarray, mass: float, com: np.ndarray,
                  izz: float) -> None:
        """Add a rigid body on joint ``jid`` (frame origin at ``origin`` in R_p), COM in R_p."""
        self.model.appendBodyToJoint(jid, _inertia(mass, com - origin, izz), pin.SE3.Identity())
        name = f"obj_com{len(self.bodies)}"
        self.model.addFrame(pin.Frame(name, jid, 0, pin.SE3(np.eye(3), com - origin),
                                      pin.FrameType.OP_FRAME))
        self.bodies.append((jid, origin, mass, name, com))

    def _spring_joint(self, parent: int, place: pin.SE3, name: str,
                      models: list[Any], stiffness: list[float]) -> int:
        jid = parent
        for n, (jm, k_s) in enumerate(zip(models, stiffness, strict=True)):
            idx_v = self.model.nv  # the new 1-DOF joint's velocity index
            jid = self.model.addJoint(jid, jm, place if n == 0 else pin.SE3.Identity(),
                                      f"{name}_{n}")
            self.springs.append((idx_v, float(k_s)))
        return jid

    def _articulated(self, obj: dict[str, Any]) -> None:
        parts = obj["parts"]
        names = [p["name"] for p in parts]
        self.part_joint: dict[str, tuple[int, np.ndarray]] = {
            names[0]: (self.base_joint, np.zeros(3))}
        pending = list(obj["joints"])
        while pending:  # attach parts as a tree, parent first
            jt = next(t for t in pending if t["parts"][0] in self.part_joint
                      or t["parts"][1] in self.part_joint)
            pending.remove(jt)
            a, b = jt["parts"]
            parent, child = (a, b) if a in self.part_joint else (b, a)
            pj, porigin = self.part_joint[parent]
            at = np.array(jt["position"], float)
            jid = self._spring_joint(
                pj, pin.SE3(np.eye(3), at - porigin), f"obj_{parent}_{child}",
                [pin.JointModelPX(), pin.JointModelPY(), pin.JointModelRZ()],
                list(jt["stiffness"]))
            self.part_joint[child] = (jid, at)
        self._parts: list[tuple[str, np.ndarray]] = []
        for p in parts:
            jid, origin = self.part_joint[p["name"]]
            inertia = np.asarray(p["inertia"], dtype=float)  # scalar or 3 x 3, about the COM
            izz = float(inertia) if inertia.ndim == 0 else float(inertia[2, 2])
            self._add_body(jid, origin, float(p["mass"]), np.array(p["com"], float), izz)
            self._parts.append((p["name"], np.array(p.get("node", p["com"]), float)))

    def _beam(self, obj: dict[str, Any], segments: int) -> None:
        sec, mat = obj["section"], obj["material"]
        if sec["type"] != "rectangle":
            raise ValueError("only rectangular sections")
        length, h, w = float(obj["length"]), float(sec["height"]), float(sec["width"])
        area = h * w
        ei = float(mat["E"]) * w * h**3 / 12.0  # bending in the x-y plane: height in-plane
        seg = length / segments
        m = float(mat["density"]) * area * seg
        izz = m * seg**2 / 12.0
        self.segment_length, self.half_length = seg, 0.5 * length
        self._segments: list[tuple[int, np.ndarray]] = []
        jid, origin = self.base_joint, np.zeros(3)
        for s in range(segments):
            start = np.array([-0.5 * length + s * seg, 0.0, 0.0])
            if s > 0:
                jid = self._spring_joint(jid, pin.SE3(np.eye(3), start - origin),
                                         f"obj_seg{s}", [pin.JointModelRZ()], [ei / seg])
                origin = start
            self._add_body(jid, origin, m, start + np.array([0.5 * seg, 0.0, 0.0]), izz)
            self._segments.append((jid, origin))

    def _body_at(self, pos: np.ndarray) -> tuple[int, np.ndarray]:
        """Joint and joint-frame origin (in R_p) of the body holding object point ``pos``."""
        if hasattr(self, "_segments"):
            s = int(np.clip(np.floor((pos[0] + self.half_length) / self.segment_length),
                            0, len(self._segments) - 1))
            return self._segments[s]
        # Articulated: the part whose node is the grasp point (else the nearest COM).
        for name, node in self._parts:
            if np.allclose(node, pos):
                return self.part_joint[name]
        best = min(self.bodies, key=lambda b: float(np.linalg.norm(b[4] - pos)))
        return best[0], best[1]

    # ---------------------------------------------------------------- state
    def configuration(self, arm_q: list[np.ndarray], pose: np.ndarray,
                      deflection: np.ndarray | None = None) -> np.ndarray:
        """Return q from the arms' joints, R_p's pose (x, y, theta) and the spring joints."""
        n_spring = len(self.springs)
        d = np.zeros(n_spring) if deflection is None else np.asarray(deflection, float)
        return np.concatenate([*arm_q, np.asarray(pose, float), d])

    def _closure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Loop-closure Jacobian, -(its drift acceleration) source and position residual."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        rows_j, rows_g, res = [], [], 0.0
        for fa_name, fo_name in zip(self.arm_grasp, self.obj_grasp, strict=True):
            jk, gk, rk = loop_closure_rows(model, data, fa_name, fo_name, np.array(PLANAR_ROWS))
            rows_j.append(jk)
            rows_g.append(gk)
            res = max(res, rk)
        return np.vstack(rows_j), np.concatenate(rows_g), res

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space mass matrix (crba, symmetrised)."""
        m = pin.crba(self.model, self.data, q)
        return np.triu(m) + np.triu(m, 1).T

    # ------------------------------------------------------------- dynamics
    def solve(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> ReferenceDynamics:
        """Constrained forward dynamics for actuated torques ``tau`` (arm order)."""
        model, data = self.model, self.data
        mass = self.mass_matrix(q)
        nle = pin.rnea(model, data, q, v, np.zeros(model.nv))
        spring = self.stiffness @ q  # -k q on the spring joints only (nq = nv here)
        jc, gamma, res = self._closure(q, v)
        gen = np.zeros(model.nv)
        gen[np.flatnonzero(np.array(self.actuated + [False] * (model.nv - self.n_arm)))] = tau
        nc = jc.shape[0]
        kkt = np.block([[mass, jc.T], [jc, np.zeros((nc, nc))]])
        sol = np.linalg.solve(kkt, np.concatenate([gen - nle - spring, -gamma]))
        qdd, lam = sol[: model.nv], -sol[model.nv:]
        pin.forwardKinematics(model, data, q, v, qdd)
        pin.updateFramePlacements(model, data)
        total, acc = 0.0, np.zeros(3)
        for _, _, m, fname, _ in self.bodies:
            a = pin.getFrameClassicalAcceleration(model, data, model.getFrameId(fname), LWA)
            acc += m * a.linear
            total += m
        wrenches = [-lam[3 * k: 3 * k + 3] for k in range(len(self.arm_grasp))]
        offs = np.cumsum([0, *self.arm_nv])
        qdds = [qdd[offs[k]: offs[k + 1]] for k in range(len(self.arm_nv))]
        return ReferenceDynamics(acc[:2] / total, wrenches, qdds, res)

    def natural_frequencies(self, q: np.ndarray) -> np.ndarray:
        """Closed-chain natural frequencies [Hz] at rest, gravity off, every joint free.

        The three rigid-mechanism (zero) frequencies are left out; ascending.
        """
        jc, _, _ = self._closure(q, np.zeros(self.model.nv))
        z = sla.null_space(jc)
        m_r = z.T @ self.mass_matrix(q) @ z
        k_r = z.T @ self.stiffness @ z
        lam = np.sort(sla.eigh(0.5 * (k_r + k_r.T), 0.5 * (m_r + m_r.T), eigvals_only=True))
        return np.sqrt(np.clip(lam[3:], 0.0, None)) / (2.0 * np.pi)

    def free_frequencies(self, q: np.ndarray) -> np.ndarray:
        """Free-free natural frequencies [Hz] of the object alone (no arms, no grasps).

        The three rigid-body (zero) frequencies are left out; ascending.
        """
        n = self.n_arm
        m_o = self.mass_matrix(q)[n:, n:]
        lam = np.sort(sla.eigh(self.stiffness[n:, n:], m_o, eigvals_only=True))
        return np.sqrt(np.clip(lam[3:], 0.0, None)) / (2.0 * np.pi)
