"""The 3-D scene of a rerun recording (:mod:`coopctl.app.recording`), world frame, metres.

The arms (links and joints, and their URDF meshes where the model has them), the
object (its shape with the vibration magnified about the rest shape, its nodes, the
rest shape and its frame), the ghost of the object at the reference pose, and the
grasps (frames and force arrows), at the scene's rate (:func:`log_scene`,
:mod:`coopctl.app.recording_rate`); the entity paths are listed in
:mod:`coopctl.app.recording`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr

from coopctl.app.recording_meshes import link_names, log_arm_meshes, urdf_meshes
from coopctl.app.recording_object import (
    AXIS_SHARE,
    Deformation,
    SceneFrames,
    log_ghost,
    log_object,
    object_size,
)
from coopctl.app.recording_options import RecordingOptions
from coopctl.app.recording_paths import entity_part, time_columns
from coopctl.app.recording_rate import SceneSampling, finite_prefix, lowpass, scene_sampling
from coopctl.model.arms import Arm
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.spatial import Array, task_selection
from coopctl.model.system import CooperativeSystem
from coopctl.sim.result import ClosedLoopResult

__all__ = ["FORCE_PERCENTILE", "FORCE_SHARE", "SceneSummary", "log_scene", "reference_pose"]

FORCE_SHARE = 0.25
"""The automatic force scale draws the :data:`FORCE_PERCENTILE` grasp force as this share
of the object's size."""

FORCE_PERCENTILE = 95.0
"""Percentile of the drawn grasp-force norms the automatic force scale is set from."""


@dataclass(frozen=True)
class SceneSummary:
    """What the scene drew, for the recording's info and ``/scene/scales``.

    Attributes
    ----------
    sampling
        The scene's ticks, rate [Hz] and low-pass cutoff [Hz].
    size
        The object's size [m].
    magnification, peak, magnify_given
        The vibration's magnification about the rest shape [-], the largest drawn
        vibration displacement [m] (before magnification) and whether the caller
        gave the magnification.
    rest
        What the rest shape is: ``"q_e_static"`` (the result's), ``"undeformed"``
        (the result has none) or ``"rigid"``.
    force_scale, force_reference, force_given
        Arrow length per newton [m/N], the grasp-force norm it was set from [N] (the
        :data:`FORCE_PERCENTILE` percentile) and whether the caller gave the scale.
    arms
        One line per arm: how it is drawn (meshes or lines, and why).
    unfiltered_from
        The time [s] of the first tick with a non-finite elastic coordinate, from which
        on the deformation is drawn unfiltered (:func:`~coopctl.app.recording_rate.lowpass`);
        None when every tick is finite.
    """

    sampling: SceneSampling
    size: float
    magnification: float
    peak: float
    magnify_given: bool
    rest: str
    force_scale: float
    force_reference: float
    force_given: bool
    arms: dict[str, str]
    unfiltered_from: float | None = None


def reference_pose(system: CooperativeSystem, rot: Array, pos: Array, error: Array
                   ) -> tuple[Array, Array]:
    """Return the reference pose of R_p from the pose and the pose error.

    ``rot`` (F, 3, 3), ``pos`` (F, 3) [m]: the object's pose in the world; ``error``
    (F, d): reference minus pose (world axes; planar (x, y, theta), spatial (p; the
    rotation vector of ``R_ref R^T``)).  Returns ``R_ref = exp(e_w) R`` (F, 3, 3) and
    ``p_ref = p + e_p`` (F, 3) [m].
    """
    six = error @ task_selection(system.dim)  # (F, 6): planar rows in place
    ref_rot = np.array([pin.exp3(w) @ r for w, r in zip(six[:, 3:], rot, strict=True)])
    return ref_rot.reshape(rot.shape), pos + six[:, :3]


def _link_placements(arm: Arm, data: pin.Data, links: Sequence[str]) -> dict[str, Array]:
    """World placements (4, 4) of the named link frames after the arm's FK [m]."""
    out = {}
    for name in links:
        if arm.model.existFrame(name):
            out[name] = np.array(data.oMf[arm.model.getFrameId(name)].homogeneous)
    return out


def _arm_points(arm: Arm, q: Array, data: pin.Data) -> Array:
    """World positions [m] of the base, the joint origins and the grasp frame, (m+2, 3).

    Runs the arm's forward kinematics (frames too) into ``data``.
    """
    model = arm.model
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    base_frames = [k for k, f in enumerate(model.frames)
                   if f.parentJoint == 0 and f.name != "universe"
                   and f.type in (pin.FrameType.BODY, pin.FrameType.FIXED_JOINT)]
    base = np.array(data.oMf[base_frames[-1]].translation) if base_frames \
        else np.array(data.oMi[1].translation)
    joints = [np.array(data.oMi[j].translation) for j in range(1, model.njoints)]
    tip = np.array(data.oMf[arm.model.getFrameId(arm.grasp_frame)].translation)
    return np.vstack([base, *joints, tip])


def _log_arm(rec: rr.RecordingStream, arm: Arm, arm_q: Sequence[Array], fr: SceneFrames,
             urdf: Path | None) -> str:
    """Log an arm's links and joints (and its URDF meshes); return how it is drawn."""
    meshes = urdf_meshes(urdf) if urdf is not None else None
    links = link_names(meshes) if meshes is not None else ()
    data = arm.model.createData()
    pts, placements = [], []
    for q in arm_q:
        pts.append(_arm_points(arm, np.asarray(q, float), data))
        placements.append(_link_placements(arm, data, links))
    base = f"/scene/arms/{entity_part(arm.name)}"
    if fr.idx.size:
        rec.send_columns(f"{base}/links", indexes=fr.times,
                         columns=rr.LineStrips3D.columns(strips=pts))
        rec.send_columns(f"{base}/joints", indexes=fr.times, columns=rr.Points3D.columns(
            positions=np.concatenate(pts)).partition([len(p) for p in pts]))
    drawn = log_arm_meshes(rec, arm, meshes, placements, fr.times) \
        if meshes is not None and fr.idx.size else 0
    thin = 0.004 if drawn else 0.01
    rec.log(f"{base}/links", rr.LineStrips3D.from_fields(radii=thin * fr.size), static=True)
    rec.log(f"{base}/joints", rr.Points3D.from_fields(radii=1.5 * thin * fr.size),
            static=True)
    if meshes is None:
        return ("lines (base, joint origins, grasp frame): no URDF file for this arm (a DH "
                "arm, or none given to the recording)")
    if not drawn:
        return f"lines: {meshes.note}"
    return f"{meshes.note}; {drawn} meshes over a thin line of its joints"


def _grasp_frames(system: CooperativeSystem, grasp_wrenches: Sequence[Sequence[Array]],
                  q_e: Array, fr: SceneFrames) -> tuple[Array, Array, Array]:
    """Return each grasp's point, frame and force at the drawn ticks, world frame.

    Shapes (g, F, 3) [m], (g, F, 3, 3) and (g, F, 3) [N]: the grasp frames on the
    (deformed, unscaled) object and the force part of the wrench each arm applies on it.
    ``q_e`` (F, N) are the plant's elastic coordinates at the frames.
    """
    obj = system.obj
    frames = fr.idx.size
    p_task = task_selection(system.dim)
    zero6 = np.zeros(6)
    points = np.zeros((len(system.grasps), frames, 3))
    grots = np.zeros((len(system.grasps), frames, 3, 3))
    forces = np.zeros((len(system.grasps), frames, 3))
    n_el = system.n_elastic
    for f, i in enumerate(fr.idx):
        qe = q_e[f] if n_el else np.zeros(0)
        wrenches = grasp_wrenches[i]
        for g_k, g in enumerate(system.grasps):
            _, _, r = obj.grasp_map(fr.rot[f], zero6, qe, np.zeros(n_el), g.position, g.node)
            points[g_k, f] = fr.pos[f] + r
            grots[g_k, f] = system.obj_grasp_rotation(fr.rot[f], qe, g)
            sel = system.selections[g_k]
            with np.errstate(invalid="ignore"):   # a non-finite tick's wrench stays NaN
                w6 = p_task.T @ (sel @ np.asarray(wrenches[g.arm], dtype=float))
            forces[g_k, f] = w6[:3]
    return points, grots, forces


def _force_scale(forces: Array, size: float, given: float | None) -> tuple[float, float]:
    """Return (arrow length per newton [m/N], the force it was set from [N]).

    The :data:`FORCE_PERCENTILE` percentile of the finite force norms (their largest if
    that is zero) drawn as :data:`FORCE_SHARE` of ``size``; 0 without any finite force.
    """
    norms = np.linalg.norm(forces, axis=-1).ravel() if forces.size else np.zeros(0)
    norms = norms[np.isfinite(norms)]
    ref = float(np.percentile(norms, FORCE_PERCENTILE)) if norms.size else 0.0
    if ref <= 0.0 and norms.size:
        ref = float(norms.max())
    if given is not None:
        return float(given), ref
    return (FORCE_SHARE * size / ref if ref > 0.0 else 0.0), ref


def _log_grasps(rec: rr.RecordingStream, system: CooperativeSystem,
                grasp_wrenches: Sequence[Sequence[Array]], q_e: Array, fr: SceneFrames,
                given: float | None) -> tuple[float, float]:
    """Log the grasp frames and force arrows; return (force scale [m/N], its force [N])."""
    points, grots, forces = _grasp_frames(system, grasp_wrenches, q_e, fr)
    scale, ref = _force_scale(forces, fr.size, given)
    for g_k, g in enumerate(system.grasps):
        base = f"/scene/grasps/{entity_part(system.arms[g.arm].name)}"
        if fr.idx.size:
            rec.send_columns(f"{base}/frame", indexes=fr.times, columns=rr.Transform3D.columns(
                translation=points[g_k], mat3x3=grots[g_k]))
            rec.send_columns(f"{base}/force", indexes=fr.times, columns=rr.Arrows3D.columns(
                origins=points[g_k], vectors=scale * forces[g_k]))
        rec.log(f"{base}/frame", rr.TransformAxes3D(0.5 * AXIS_SHARE * fr.size), static=True)
        rec.log(f"{base}/force", rr.Arrows3D.from_fields(
            radii=0.004 * fr.size, colors=[200, 40, 200]), static=True)
    return scale, ref


def _tick_rate(result: ClosedLoopResult, t: Array) -> float:
    """Ticks per second [Hz]: 1 / the result's tick, else from its times (1 if unknown)."""
    dt = float(getattr(result, "dt", 0.0) or 0.0)
    if dt <= 0.0 and t.size > 1:
        dt = float(np.median(np.diff(t)))
    return 1.0 / dt if dt > 0.0 else 1.0


def _rest_shape(series: Mapping[str, Array]) -> tuple[Array, str]:
    """Return the rest shape of every tick (K, N) and what it is (``SceneSummary.rest``)."""
    q_e = series["q_e"]
    if q_e.shape[1] == 0:
        return q_e, "rigid"
    if "q_e_static" in series:
        return series["q_e_static"], "q_e_static"
    return np.zeros_like(q_e), "undeformed"


def _gram(system: CooperativeSystem) -> Array:
    """``sum_k Phi_d(k)^T Phi_d(k)`` (N, N) over the FE nodes (zeros (0, 0) if rigid)."""
    obj = system.obj
    if not isinstance(obj, FlexibleBody):
        return np.zeros((0, 0))
    pd = np.asarray(obj.node_translation_shapes, dtype=float)
    return np.einsum("kai,kaj->ij", pd, pd)


def _frames(result: ClosedLoopResult, t: Array, idx: np.ndarray, size: float) -> SceneFrames:
    frames = idx.size
    # Each series read once (an access builds the list of every tick).
    rotation, position = result.rotation, result.position
    return SceneFrames(
        idx=idx, times=time_columns(t[idx]),
        rot=np.asarray([rotation[i] for i in idx], dtype=float).reshape(frames, 3, 3),
        pos=np.asarray([position[i] for i in idx], dtype=float).reshape(frames, 3), size=size)


def log_scene(rec: rr.RecordingStream, result: ClosedLoopResult, system: CooperativeSystem,
              series: Mapping[str, Array], options: RecordingOptions) -> SceneSummary:
    """Log the 3-D scene at its rate; return what it drew.

    ``series`` holds the checked arrays ``t`` (K,) [s], ``q_e`` (K, N), ``pose_error``
    (K, d) and, if the result has it, ``q_e_static`` (K, N); ``options`` the caller's rate,
    magnification, force scale and URDF files.
    """
    t, q_e = series["t"], series["q_e"]
    rest, rest_kind = _rest_shape(series)
    rate = _tick_rate(result, t)
    sampling = scene_sampling(t.size, rate, q_e - rest, _gram(system), options.scene_rate)
    fr = _frames(result, t, sampling.idx, object_size(system))
    up = rr.ViewCoordinates.RIGHT_HAND_Y_UP if abs(system.gravity[1]) > abs(system.gravity[2]) \
        else rr.ViewCoordinates.RIGHT_HAND_Z_UP
    rec.log("/scene", up, static=True)
    arm_q = result.arm_q
    arms = {arm.name: _log_arm(rec, arm, [arm_q[i][k] for i in fr.idx], fr,
                               options.arm_urdfs.get(arm.name))
            for k, arm in enumerate(system.arms)}
    drawn = lowpass(q_e, rate, sampling.cutoff)[fr.idx]
    magnification, peak = log_object(rec, system, fr, Deformation(
        drawn=drawn, rest=rest[fr.idx], magnify=options.magnify))
    ref_rot, ref_pos = reference_pose(system, fr.rot, fr.pos, series["pose_error"][fr.idx])
    log_ghost(rec, system, fr, ref_rot, ref_pos, rest[fr.idx])
    force_scale, force_ref = _log_grasps(rec, system, result.grasp_wrenches, q_e[fr.idx], fr,
                                         options.force_scale)
    finite = finite_prefix(q_e - rest)
    return SceneSummary(sampling=sampling, size=fr.size, magnification=magnification,
                        peak=peak, magnify_given=options.magnify is not None, rest=rest_kind,
                        force_scale=force_scale, force_reference=force_ref,
                        force_given=options.force_scale is not None, arms=arms,
                        unfiltered_from=float(t[finite]) if finite < t.size else None)
