"""The object in a rerun recording's scene (:mod:`coopctl.app.recording`), world frame, metres.

Its shape with the vibration magnified about the rest shape, its nodes, the rest
shape, its frame (:func:`log_object`) and the ghost of the object at the reference
pose (:func:`log_ghost`).  The scene's frames are a :class:`SceneFrames`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

__all__ = ["DEFORMATION_SHARE", "MAX_MAGNIFICATION", "AXIS_SHARE", "Deformation",
           "SceneFrames", "log_ghost", "log_object", "object_size"]

DEFORMATION_SHARE = 0.05
"""The automatic magnification shows the largest drawn vibration displacement as this
share of the object's size."""

MAX_MAGNIFICATION = 1000.0
"""The automatic magnification's ceiling: a vibration smaller than 1/1000 of the share
above (round-off, or none) is not blown up into a visible one."""

AXIS_SHARE = 0.1
"""Axis length of the drawn frames / the object's size."""

_GHOST = [120, 190, 255, 90]  # faint blue, translucent: the reference pose
_SHAPE = [230, 160, 40]


@dataclass(frozen=True)
class SceneFrames:
    """The ticks drawn in the scene and the object frame R_p at each.

    ``idx`` (F,) are the tick indices, ``times`` their timeline index, ``rot`` (F, 3, 3)
    the rotations of R_p and ``pos`` (F, 3) its origin [m], both in the world frame;
    ``size`` is the object's size [m] (:func:`object_size`), the scale of every mark.
    """

    idx: NDArray[np.intp]
    times: list[rr.TimeColumn]
    rot: Array
    pos: Array
    size: float


@dataclass(frozen=True)
class Deformation:
    """The drawn deformation of a deformable object, at the scene's frames.

    ``drawn`` (F, N): the elastic coordinates drawn (the plant's, low-passed for the
    scene's rate); ``rest`` (F, N): the rest shape they vibrate about; ``magnify``:
    the caller's magnification or None (automatic).
    """

    drawn: Array
    rest: Array
    magnify: float | None


def object_size(system: CooperativeSystem) -> float:
    """Return the characteristic size of the object [m].

    It is the diagonal of its rest nodes' (or grasp points') bounding box; 1 m when that
    is zero.
    """
    obj = system.obj
    pts = np.asarray(obj.rest_nodes, dtype=float) if isinstance(obj, FlexibleBody) \
        else np.array([g.position for g in system.grasps], dtype=float)
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else 0.0
    return size if size > 1e-9 else 1.0


def _rigid_outline(system: CooperativeSystem) -> Array:
    """Return the rigid object's outline in R_p [m]: its grasp points, closed for 3 or more."""
    gp = np.array([g.position for g in system.grasps], dtype=float)
    return np.vstack([gp, gp[:1]]) if len(gp) > 2 else gp


def _place(rot: Array, pos: Array, local: Array) -> Array:
    """Points ``local`` (F, n, 3) or (n, 3) in R_p placed at (rot, pos) (F, 3, 3), (F, 3)."""
    if local.ndim == 2:
        return pos[:, None, :] + np.einsum("fab,kb->fka", rot, local)
    return pos[:, None, :] + np.einsum("fab,fkb->fka", rot, local)


def _magnification(u: Array, size: float, magnify: float | None) -> tuple[float, float]:
    """Return (magnification, peak drawn vibration displacement [m]) of ``u`` (F, n, 3).

    The peak is the largest finite displacement (a diverged tick's NaN or inf is left
    out, so it cannot set the magnification).
    """
    norms = np.linalg.norm(u, axis=2) if u.size else np.zeros(0)
    finite = norms[np.isfinite(norms)]
    peak = float(finite.max()) if finite.size else 0.0
    if magnify is not None:
        return float(magnify), peak
    if peak <= 0.0:
        return 1.0, peak
    return float(np.clip(DEFORMATION_SHARE * size / peak, 1.0, MAX_MAGNIFICATION)), peak


def _log_flexible(rec: rr.RecordingStream, obj: FlexibleBody, fr: SceneFrames,
                  deformation: Deformation) -> tuple[Array, float, float]:
    """Log the rest shape; return the drawn shape (F, n, 3) [m], magnification, peak [m].

    The drawn shape is ``p + R (X + Phi_d (q_s + s (q - q_s)))``: the vibration ``q -
    q_s`` about the rest shape ``q_s`` magnified by ``s``.
    """
    x = np.asarray(obj.rest_nodes, dtype=float)
    pd = np.asarray(obj.node_translation_shapes, dtype=float)  # (n, 3, N), R_p axes
    rest_u = np.einsum("kaj,fj->fka", pd, deformation.rest)
    vib_u = np.einsum("kaj,fj->fka", pd, deformation.drawn - deformation.rest)
    scale, peak = _magnification(vib_u, fr.size, deformation.magnify)
    shape = _place(fr.rot, fr.pos, x[None] + rest_u + scale * vib_u)
    rest = _place(fr.rot, fr.pos, x[None] + rest_u)
    if fr.idx.size:
        rec.send_columns("/scene/object/rest", indexes=fr.times,
                         columns=rr.LineStrips3D.columns(strips=list(rest)))
    rec.log("/scene/object/rest", rr.LineStrips3D.from_fields(
        radii=0.002 * fr.size, colors=[150, 150, 150], labels="rest shape"), static=True)
    return shape, scale, peak


def log_object(rec: rr.RecordingStream, system: CooperativeSystem, fr: SceneFrames,
               deformation: Deformation) -> tuple[float, float]:
    """Log the object's shape, nodes and frame; return (magnification, peak [m]).

    A rigid object's shape is the line strip through its grasp points (closed for 3 or
    more), its nodes those points; its magnification is 1 and its peak 0.
    """
    obj = system.obj
    if isinstance(obj, FlexibleBody):
        shape, scale, peak = _log_flexible(rec, obj, fr, deformation)
        strips = list(shape)
        label = f"vibration x{scale:.4g} about the rest shape"
    else:
        scale, peak = 1.0, 0.0
        gp = np.array([g.position for g in system.grasps], dtype=float)
        shape = _place(fr.rot, fr.pos, gp)
        strips = list(_place(fr.rot, fr.pos, _rigid_outline(system)))
        label = "rigid object"
    if fr.idx.size:
        rec.send_columns("/scene/object/shape", indexes=fr.times,
                         columns=rr.LineStrips3D.columns(strips=strips))
        rec.send_columns("/scene/object/nodes", indexes=fr.times, columns=rr.Points3D.columns(
            positions=shape.reshape(-1, 3)).partition([shape.shape[1]] * fr.idx.size))
        rec.send_columns("/scene/object/frame", indexes=fr.times,
                         columns=rr.Transform3D.columns(translation=fr.pos, mat3x3=fr.rot))
    rec.log("/scene/object/shape", rr.LineStrips3D.from_fields(
        radii=0.006 * fr.size, colors=_SHAPE, labels=label), static=True)
    rec.log("/scene/object/nodes", rr.Points3D.from_fields(
        radii=0.008 * fr.size, colors=_SHAPE), static=True)
    rec.log("/scene/object/frame", rr.TransformAxes3D(AXIS_SHARE * fr.size), static=True)
    return scale, peak


def log_ghost(rec: rr.RecordingStream, system: CooperativeSystem, fr: SceneFrames,
              ref_rot: Array, ref_pos: Array, rest: Array) -> None:
    """Log the ghost: the object's rest shape (unmagnified) at the reference pose.

    ``ref_rot`` (F, 3, 3), ``ref_pos`` (F, 3) [m] are the reference pose of R_p in the
    world at each frame, ``rest`` (F, N) the rest shape's elastic coordinates (a
    rigid object: its outline through the grasp points).
    """
    obj = system.obj
    if isinstance(obj, FlexibleBody):
        x = np.asarray(obj.rest_nodes, dtype=float)
        pd = np.asarray(obj.node_translation_shapes, dtype=float)
        ghost = _place(ref_rot, ref_pos, x[None] + np.einsum("kaj,fj->fka", pd, rest))
    else:
        ghost = _place(ref_rot, ref_pos, _rigid_outline(system))
    if fr.idx.size:
        rec.send_columns("/scene/reference/ghost", indexes=fr.times,
                         columns=rr.LineStrips3D.columns(strips=list(ghost)))
        rec.send_columns("/scene/reference/frame", indexes=fr.times,
                         columns=rr.Transform3D.columns(translation=ref_pos, mat3x3=ref_rot))
    rec.log("/scene/reference/ghost", rr.LineStrips3D.from_fields(
        radii=0.004 * fr.size, colors=_GHOST, labels="reference pose"), static=True)
    rec.log("/scene/reference/frame", rr.TransformAxes3D(0.7 * AXIS_SHARE * fr.size),
            static=True)
