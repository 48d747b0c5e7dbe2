"""Peer of bench_dynamics: ``pinocchio.constraintDynamics`` on the closed chain.

The tree is :class:`coopctl.testing.closed_chain.ReferenceChain`'s (the arms and
the object as a free body: PX-PY-RZ joints for a planar cell, a free-flyer for
a spatial one), each grasp closed by a ``CONTACT_6D`` rigid constraint between
the arm's grasp frame and the object's grasp frame (``LOCAL``), as
bench_flexible's LumpedPeer does.  For a planar cell the three out-of-plane
directions of each constraint are structurally zero rows (every joint axis is
normal to the plane); the proximal solver's regularisation makes the
Delassus factorisation well posed there and those rows act on nothing, so the
accelerations equal those of the planar closure (checked by the benchmark).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import coopctl
from coopctl.testing.closed_chain import ReferenceChain


def loop_constraints(model: pin.Model, arm_frames: list[str], obj_frames: list[str]
                     ) -> tuple[Any, pin.Data, Any, pin.ProximalSettings]:
    """One ``CONTACT_6D`` (``LOCAL``) constraint per grasp between each arm's grasp frame
    and the object's, set up for ``pinocchio.constraintDynamics``.

    Returns
    -------
    tuple
        The constraint models, the tree's data, the constraint datas (initialised with
        ``initConstraintDynamics``) and the proximal settings (1e-12, 1e-10, 10).
    """
    models = pin.StdVec_RigidConstraintModel()
    for fa_name, fo_name in zip(arm_frames, obj_frames, strict=True):
        fa = model.frames[model.getFrameId(fa_name)]
        fo = model.frames[model.getFrameId(fo_name)]
        models.append(pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, model, fa.parentJoint, fa.placement,
            fo.parentJoint, fo.placement, pin.LOCAL))
    data = model.createData()
    datas = pin.StdVec_RigidConstraintData()
    for cm in models:
        datas.append(cm.createData())
    pin.initConstraintDynamics(model, data, models, datas)
    return models, data, datas, pin.ProximalSettings(1e-12, 1e-10, 10)


class ConstrainedPeer:
    """``pinocchio.constraintDynamics`` (C++, proximal) on a config's closed chain.

    Parameters
    ----------
    cfg
        The raw YAML mapping of the config.
    base_dir
        The config's directory (for relative paths).
    gravity
        The coopctl system's gravity [m/s^2], shape (3,); the tree must use the same.
    """

    def __init__(self, cfg: dict[str, Any], base_dir: Path, gravity: np.ndarray) -> None:
        ref = ReferenceChain(cfg, base_dir)
        self.ref = ref
        model = ref.model
        tree_gravity = np.asarray(model.gravity.linear, dtype=float)
        if not np.allclose(tree_gravity, gravity, rtol=0.0, atol=1e-14):
            raise SystemExit(f"peer tree gravity {tree_gravity.tolist()} differs from the "
                             f"system's {np.asarray(gravity).tolist()}")
        self.models, self.data, self.datas, self.prox = loop_constraints(
            model, ref.arm_grasp, ref.obj_grasp)
        self.act = np.flatnonzero(np.array(ref.actuated))
        self.arm_offsets = np.cumsum([0, *ref.arm_nv])
        # A second workspace for the conversion to coopctl's object acceleration,
        # so the timed call's data stays untouched by it.
        self._post = model.createData()
        self._origin = model.getFrameId("obj_origin")

    def inputs(self, state: coopctl.SystemState, tau: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the tree's ``q``, ``v`` and generalised force at a coopctl state.

        ``tau`` (a,) goes on the actuated arm joints, zero elsewhere (the object's
        joints and any passive arm joint).
        """
        q, v = self.ref._q_v(state.rotation, state.position, state.twist,
                             list(state.arm_q), list(state.arm_qd))
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.act.size,):
            raise SystemExit(f"tau has shape {tau.shape}, the tree {self.act.size} "
                             "actuated joints")
        gen = np.zeros(self.ref.model.nv)
        gen[self.act] = tau
        return q, v, gen

    def ddq(self, q: np.ndarray, v: np.ndarray, gen: np.ndarray) -> np.ndarray:
        """The timed call: ``pinocchio.constraintDynamics`` -> the tree's ddq (nv,)."""
        return np.asarray(pin.constraintDynamics(self.ref.model, self.data, q, v, gen,
                                                 self.models, self.datas, self.prox))

    def object_acceleration(self, q: np.ndarray, v: np.ndarray, ddq: np.ndarray
                            ) -> np.ndarray:
        """Return coopctl's ``Vdot_p`` (d,) from the tree's ddq.

        As :meth:`ReferenceChain.solve`: the classical acceleration of the object's
        origin (R_p's origin) in world axes, in the task's directions.
        """
        model, data = self.ref.model, self._post
        pin.forwardKinematics(model, data, q, v, ddq)
        acc = pin.getFrameClassicalAcceleration(model, data, self._origin,
                                                pin.LOCAL_WORLD_ALIGNED).vector
        return np.asarray(acc[self.ref.rows], dtype=float)

    def arm_accelerations(self, ddq: np.ndarray) -> list[np.ndarray]:
        """Return each arm's joint accelerations, slices of the tree's ddq."""
        o = self.arm_offsets
        return [ddq[o[k]:o[k + 1]] for k in range(len(self.ref.arm_nv))]
