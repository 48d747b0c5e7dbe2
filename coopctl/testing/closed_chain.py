"""Independent reference: the closed chain as one Pinocchio tree plus loop closures.

Built from the raw YAML mapping, sharing no code with coopctl's model: the
arms (its own modified-DH conversion, or the URDF loaded by Pinocchio) and
the object (a free body: PX-PY-RZ joints for planar cells, a free-flyer for
spatial ones) form one kinematic tree.  Each grasp closes a loop: the relative
twist of the arm's grasp frame and the object's grasp frame, along the grasp's
directions, is zero.  The constrained dynamics is the KKT system

    [M  Jc^T] [qdd ]   [S tau - nle]
    [Jc   0 ] [-lam] = [  -gamma   ]

from crba, rnea and the frames' Jacobians and classical accelerations.  The
multiplier ``lam`` is the wrench the object applies on arm i (world axes, at
the grasp point), so the arm applies ``-lam`` on the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

DIRS = {"tx": 0, "ty": 1, "tz": 2, "rx": 3, "ry": 4, "rz": 5}
TYPES = {"weld": list(DIRS), "planar": ["tx", "ty", "rz"], "point": ["tx", "ty", "tz"]}


def rpy_rotation(rpy: list[float]) -> np.ndarray:
    """Return the rotation matrix of roll, pitch, yaw angles (Pinocchio's ``rpyToMatrix``).

    Parameters
    ----------
    rpy
        Roll, pitch, yaw [rad], the config's ``rpy`` entry.

    Returns
    -------
    numpy.ndarray
        ``Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3).
    """
    return np.asarray(pin.rpy.rpyToMatrix(*[float(v) for v in rpy]))


def _rz(a: float) -> np.ndarray:
    return np.asarray(pin.utils.rotate("z", a))


def _rx(a: float) -> np.ndarray:
    return np.asarray(pin.utils.rotate("x", a))


def khalil_placement(row: dict[str, float]) -> pin.SE3:
    """Return the placement of a modified-DH frame in its predecessor's (Khalil's convention).

    Parameters
    ----------
    row
        One MDH row of the config: ``gamma``, ``b``, ``alpha``, ``d``, ``theta``, ``r``
        [rad, m]; a missing entry is 0.

    Returns
    -------
    pinocchio.SE3
        ``Rz(gamma) Tz(b) Rx(alpha) Tx(d) Rz(theta) Tz(r)``, in the predecessor's axes
        [m].
    """
    g = row.get
    rot = _rz(g("gamma", 0.0)) @ _rx(g("alpha", 0.0)) @ _rz(g("theta", 0.0))
    # Rz(gamma) Tz(b) Rx(alpha) Tx(d) Rz(theta) Tz(r)
    p = np.array([0.0, 0.0, g("b", 0.0)])
    p = p + _rz(g("gamma", 0.0)) @ _rx(g("alpha", 0.0)) @ np.array([g("d", 0.0), 0.0, 0.0])
    p = p + rot @ np.array([0.0, 0.0, g("r", 0.0)])
    return pin.SE3(rot, p)


def mdh_arm_model(rows: list[dict[str, float]], prefix: str) -> tuple[pin.Model, str]:
    """Build an arm's Pinocchio model from its modified-DH table (Khalil's convention).

    Parameters
    ----------
    rows
        The config's MDH rows: ``sigma`` (0 revolute about z, 1 prismatic along z, 2
        fixed), the geometry of :func:`khalil_placement` and the inertial parameters
        about the joint frame's origin, in its axes (``M`` [kg], ``MX``, ``MY``, ``MZ``
        [kg m], ``XX`` ... ``ZZ`` [kg m^2]).
    prefix
        Prefix of the joint and frame names.

    Returns
    -------
    model : pinocchio.Model
        The arm, rooted at its frame 0 (the world).
    grasp : str
        The name of its grasp frame, ``<prefix>grasp`` (the placement of a trailing
        fixed row).
    """
    model = pin.Model()
    parent, pending = 0, pin.SE3.Identity()
    for k, row in enumerate(rows):
        m = row.get("M", 0.0)
        first = np.array([row.get("MX", 0.0), row.get("MY", 0.0), row.get("MZ", 0.0)])
        jo = np.array([[row.get("XX", 0.0), row.get("XY", 0.0), row.get("XZ", 0.0)],
                       [row.get("XY", 0.0), row.get("YY", 0.0), row.get("YZ", 0.0)],
                       [row.get("XZ", 0.0), row.get("YZ", 0.0), row.get("ZZ", 0.0)]])
        place = pending * khalil_placement(row)
        if row["sigma"] == 2:
            pending = place
            if k == len(rows) - 1:
                model.addFrame(pin.Frame(f"{prefix}grasp", parent, 0, place,
                                         pin.FrameType.OP_FRAME))
            continue
        jm = pin.JointModelRZ() if row["sigma"] == 0 else pin.JointModelPZ()
        parent = model.addJoint(parent, jm, place, f"{prefix}j{k}")
        if m > 0:
            c = first / m
            model.appendBodyToJoint(parent, pin.Inertia(m, c, jo - m * (c @ c * np.eye(3)
                                                                         - np.outer(c, c))),
                                    pin.SE3.Identity())
        pending = pin.SE3.Identity()
    return model, f"{prefix}grasp"

def append_arms(model: pin.Model, arms: list[dict[str, Any]]
                ) -> tuple[pin.Model, list[str], list[int], list[bool]]:
    """Append the config's arms (MDH tables or URDFs) to ``model`` at their bases.

    Names are prefixed ``a<k>_``; returns the model, each arm's grasp frame name and
    joint count, and the actuated flags of all joints in order.
    """
    grasps: list[str] = []
    nvs: list[int] = []
    actuated: list[bool] = []
    for k, arm in enumerate(arms):
        prefix = f"a{k}_"
        base = pin.SE3(rpy_rotation(arm.get("base", {}).get("rpy", [0, 0, 0])),
                       np.array(arm.get("base", {}).get("position", [0, 0, 0]), float))
        if "mdh" in arm:
            sub, gname = mdh_arm_model(arm["mdh"], prefix)
        else:
            u = arm["urdf"]
            path = metadata.distribution(u["package"]).locate_file(
                f"cmeel.prefix/share/{u['package']}/{u['path']}")
            sub = pin.buildModelFromUrdf(str(path))
            for j in range(1, sub.njoints):
                sub.names[j] = prefix + sub.names[j]
            for f in sub.frames:
                f.name = prefix + f.name
            gname = prefix + arm["grasp_frame"]
        model = pin.appendModel(model, sub, 0, base)
        grasps.append(gname)
        nvs.append(sub.nv)
        actuated += list(arm.get("actuated", [True] * sub.nv))
    return model, grasps, nvs, actuated


def tree_terms(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return the tree's mass matrix and nonlinear effects at ``(q, v)``.

    Pinocchio's crba (symmetrised: it fills the upper triangle) and rnea at zero
    acceleration, shapes (nv, nv) and (nv,); then the forward kinematics, frame
    placements and joint Jacobians are left computed in ``data`` for the loop rows.
    """
    nv = model.nv
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    nle = pin.rnea(model, data, q, v, np.zeros(nv))
    pin.forwardKinematics(model, data, q, v, np.zeros(nv))
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    return mass, nle


def loop_closure_rows(model: pin.Model, data: pin.Data, arm_frame: str, obj_frame: str,
                      rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Return one grasp's loop closure.

    Computed after forward kinematics with velocities, frame placements and joint
    Jacobians: the rows ``rows`` of the relative Jacobian (arm frame minus object frame,
    world axes), of the relative classical acceleration at zero joint acceleration, and
    the largest position/orientation residual [m, rad].
    """
    lwa = pin.LOCAL_WORLD_ALIGNED
    fa, fo = model.getFrameId(arm_frame), model.getFrameId(obj_frame)
    jac = pin.getFrameJacobian(model, data, fa, lwa) - pin.getFrameJacobian(model, data, fo, lwa)
    acc = pin.getFrameClassicalAcceleration(model, data, fa, lwa).vector \
        - pin.getFrameClassicalAcceleration(model, data, fo, lwa).vector
    dp = data.oMf[fa].translation - data.oMf[fo].translation
    dr = pin.log3(data.oMf[fo].rotation.T @ data.oMf[fa].rotation)
    return jac[rows], acc[rows], float(np.abs(np.concatenate([dp, dr])[rows]).max())



@dataclass
class ReferenceResult:
    """Object acceleration (task coords) and per-grasp wrench (arm on object)."""

    object_acceleration: np.ndarray
    grasp_wrenches: list[np.ndarray]
    position_residual: float
    velocity_residual: float


class ReferenceChain:
    """The closed chain of a coopctl YAML config as a constrained Pinocchio tree."""

    def __init__(self, cfg: dict[str, Any], base_dir: Path) -> None:
        self.planar = cfg["task"] == "planar"
        self.rows = [0, 1, 5] if self.planar else list(range(6))
        gravity = np.array(cfg.get("gravity", [0, 0, -9.81]), dtype=float)
        model, self.arm_grasp, self.arm_nv, self.actuated = append_arms(pin.Model(),
                                                                        cfg["arms"])
        obj = cfg["object"]
        mass = float(obj["mass"])
        com = np.array(obj.get("com", [0, 0, 0]), dtype=float)
        inertia = obj["inertia"]
        ic = (float(inertia) * np.eye(3) if isinstance(inertia, int | float)
              else np.array(inertia, float))
        body = pin.Inertia(mass, com, ic)
        if self.planar:
            j = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "obj_x")
            j = model.addJoint(j, pin.JointModelPY(), pin.SE3.Identity(), "obj_y")
            j = model.addJoint(j, pin.JointModelRZ(), pin.SE3.Identity(), "obj_th")
        else:
            j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "obj")
        model.appendBodyToJoint(j, body, pin.SE3.Identity())
        self.obj_joint = j
        model.addFrame(pin.Frame("obj_origin", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        self.obj_grasp: list[str] = []
        by_arm = {a["name"]: k for k, a in enumerate(cfg["arms"])}
        self.dirs: list[list[int]] = [[] for _ in cfg["arms"]]
        for g in cfg["grasps"]:
            k = by_arm[g["arm"]]
            place = pin.SE3(rpy_rotation(g.get("rpy", [0, 0, 0])), np.array(g["position"], float))
            model.addFrame(pin.Frame(f"obj_grasp{k}", j, 0, place, pin.FrameType.OP_FRAME))
            kind = g["type"]
            names = TYPES[kind] if isinstance(kind, str) and kind in TYPES else (
                [kind] if isinstance(kind, str) else kind)
            self.dirs[k] = [DIRS[n] for n in names]
            self.obj_grasp.append("")
        self.obj_grasp = [f"obj_grasp{k}" for k in range(len(cfg["arms"]))]
        model.gravity = pin.Motion(gravity, np.zeros(3))
        self.model = model
        self.data = model.createData()

    def _q_v(self, pose_rot: np.ndarray, pose_pos: np.ndarray, twist: np.ndarray,
             arm_q: list[np.ndarray], arm_qd: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        if self.planar:
            th = np.arctan2(pose_rot[1, 0], pose_rot[0, 0])
            qo, vo = np.array([pose_pos[0], pose_pos[1], th]), np.asarray(twist, float)
        else:
            quat = pin.Quaternion(pose_rot)
            qo = np.concatenate([pose_pos, quat.coeffs()])
            vo = np.concatenate([pose_rot.T @ twist[:3], pose_rot.T @ twist[3:]])
        return np.concatenate(arm_q + [qo]), np.concatenate(arm_qd + [vo])

    def solve(self, pose_rot: np.ndarray, pose_pos: np.ndarray, twist: np.ndarray,
              arm_q: list[np.ndarray], arm_qd: list[np.ndarray],
              tau: np.ndarray) -> ReferenceResult:
        """Constrained forward dynamics at a closed state for actuated torques ``tau``."""
        model, data = self.model, self.data
        q, v = self._q_v(pose_rot, pose_pos, twist, arm_q, arm_qd)
        lwa = pin.LOCAL_WORLD_ALIGNED
        mass, nle = tree_terms(model, data, q, v)
        rows_j, rows_g = [], []
        pos_res, vel_res = 0.0, 0.0
        for k in range(len(self.arm_grasp)):
            sel = [self.rows.index(r) for r in self.dirs[k]] if self.planar else self.dirs[k]
            rows = np.array(self.rows)[sel] if self.planar else np.array(sel)
            jk, gk, res = loop_closure_rows(model, data, self.arm_grasp[k], self.obj_grasp[k], rows)
            rows_j.append(jk)
            rows_g.append(gk)
            pos_res = max(pos_res, res)
            vel_res = max(vel_res, float(np.abs(jk @ v).max()))
        jc = np.vstack(rows_j)
        gamma = np.concatenate(rows_g)
        gen = np.zeros(model.nv)
        act = np.flatnonzero(np.array(self.actuated))
        gen[act] = tau
        nc = jc.shape[0]
        kkt = np.block([[mass, jc.T], [jc, np.zeros((nc, nc))]])
        sol = np.linalg.solve(kkt, np.concatenate([gen - nle, -gamma]))
        qdd, lam = sol[: model.nv], -sol[model.nv:]
        # Object acceleration: classical acceleration of the object's origin.
        pin.forwardKinematics(model, data, q, v, qdd)
        fid = model.getFrameId("obj_origin")
        acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
        out_acc = acc[self.rows]
        wrenches, off = [], 0
        for k in range(len(self.arm_grasp)):
            ck = len(self.dirs[k])
            # M qdd + nle = S tau + Jc^T lam: lam is the wrench the object
            # applies on the arm; the arm applies the opposite on the object.
            wrenches.append(-lam[off: off + ck])
            off += ck
        return ReferenceResult(out_acc, wrenches, pos_res, vel_res)
