"""A closed-loop run as a rerun recording file (``.rrd``).

:func:`write_recording` turns a :class:`~coopctl.sim.loop.ClosedLoopResult`
into a rerun recording written straight to a file: no viewer, no server, no
network.  Open it with ``rerun recording.rrd``.  The recording is built in
memory, then written under a temporary name beside the target and renamed when
complete, so a reader never sees a half-written recording and a failed write (a
full disk) raises ``OSError``.

Every time-varying entity is on one timeline, ``time``: the simulated time
[s] (a *duration* timeline, stored in nanoseconds).  The time series are
logged at every tick (with ``send_columns``, so 10 000 ticks stay fast); the
3-D scene is decimated to one frame every ``scene_period`` of simulated time
(10 ms by default, the first and the last tick always included) to keep the
file small.  Scalars are stored as float64 (the result's values exactly); the
scene's positions as float32.

Entity paths
------------
Path parts made from user names (arms, joints, internal-wrench directions)
keep ``A-Z a-z 0-9 _ - .``; any other character becomes ``_``.

Static
    ``/info``
        Markdown summary (system, object class, ticks, scene period, scales,
        internal-wrench directions, whether the run is complete).
    ``/run/status``
        Markdown: ``complete: true`` or ``complete: false`` and the stop reason
        (``interrupted: ...``, ``diverged: ...``, ``failed: ...``) of a run that
        stopped early: a partial recording says so.
    ``/qp/status_codes``
        Markdown table of the codes used by ``/qp/status``.
    ``/scene``
        View coordinates (y up when gravity is along -y, else z up).
    ``/scene/scales``
        Markdown: the deformation and force scales of the scene.
    ``/scene/scales/deformation``, ``/scene/scales/force``
        The same two scales as scalars: deformation magnification [-] and
        arrow length per newton [m/N].

Time series (every tick)
    ``/internal/<name>/actual``, ``/internal/<name>/demand``
        Internal wrench achieved and demanded along each named basis direction
        (e.g. ``squeeze``, ``shear``, ``bending``) [N or N m].  Only when the
        result holds internal wrenches (rigid objects held redundantly).
    ``/modes/q_<j>``
        Modal coordinate ``q_e[j]`` of the plant, ``j = 0 .. N-1``
        [sqrt(kg) m: modes are mass-normalised].  Only for N > 0.
    ``/modes/elastic_energy``
        Vibration energy about the static deflection [J].  Only for N > 0.
    ``/energy/total``
        Total energy of the plant [J].
    ``/torque/<arm>/<joint>``
        Torque (force for a prismatic joint) of each actuated joint [N m or N].
    ``/torque/<arm>/<joint>/min``, ``/torque/<arm>/<joint>/max``
        The torque limits, as constant series, when ``tau_limits`` gives them.
    ``/pose_error/x``, ``/pose_error/y``, ``/pose_error/theta`` (planar) or
    ``/pose_error/x`` ... ``/pose_error/z``, ``/pose_error/rx`` ... ``/pose_error/rz``
    (spatial)
        Reference minus actual pose of R_p, world axes [m, rad] (rotations as
        the rotation vector of ``R_ref R^T``).
    ``/qp/solve_time``
        Time the torque distribution took at the tick [s] (wall clock).
    ``/qp/status``
        Status code of the tick (see ``/qp/status_codes``: 0 optimal, 1 square
        (articulated: no QP), 2 relaxed, 3 fallback, 4 pd, 5 lqr (flexible), 6+
        any other status in order of appearance).
    ``/qp/events``
        Text log: one line at the first tick and at each tick the status
        changes (warning for ``relaxed``, error for ``fallback``).

3-D scene (every ``scene_period``), world frame, metres
    ``/scene/arms/<arm>/links``
        Line strip base -> joint origins -> grasp frame origin (Pinocchio
        forward kinematics of the arm model at the logged ``arm_q``).  The
        base is the last fixed frame on the arm's root (a URDF's base link),
        or joint 1's origin when the model has none (MDH arms).
    ``/scene/arms/<arm>/joints``
        Points at the base, the joint origins and the grasp frame origin.
    ``/scene/object/shape``
        Deformable object (flexible or articulated, an FE model): line strip
        through the FE nodes in node order, ``p + R (X_k + s Phi_d(k) q_e)``
        with the deformation scaled by ``s`` (``/scene/scales/deformation``);
        the arms' grasp frames follow the true, unscaled deformation.  Rigid
        object: line strip through its grasp points (closed for 3 or more).
    ``/scene/object/nodes``
        Points at the same (scaled) FE nodes, or at the rigid grasp points.
    ``/scene/object/rest``
        The undeformed shape at the current pose (deformable objects only).
    ``/scene/object/frame``
        The object frame R_p: a transform (translation ``p``, rotation ``R``)
        with axes drawn.
    ``/scene/grasps/<arm>/frame``
        Grasp frame of each arm on the (deformed, unscaled) object: transform
        with axes drawn.
    ``/scene/grasps/<arm>/force``
        Arrow at the grasp point: force part of the wrench the arm applies on
        the object (world axes) times ``/scene/scales/force`` [m/N].
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr
from numpy.typing import NDArray

from coopctl.errors import DimensionError, ModelError
from coopctl.model.arms import Arm
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.spatial import Array, task_selection
from coopctl.model.system import CooperativeSystem
from coopctl.sim.loop import ClosedLoopResult

__all__ = ["DEFAULT_SCENE_PERIOD", "STATUS_CODES", "write_recording"]

TIMELINE = "time"
"""Name of the simulated-time timeline."""

DEFAULT_SCENE_PERIOD = 0.01
"""Simulated time between two scene frames [s]."""

STATUS_CODES: dict[str, int] = {"optimal": 0, "square": 1, "relaxed": 2, "fallback": 3,
                                "pd": 4, "lqr": 5}
"""Scalar code of each known controller status (``/qp/status``)."""

_STATUS_MEANING = {
    "optimal": "the QP solved with every constraint",
    "square": "articulated object: W_s is square, torques from the inverse dynamics (no QP)",
    "relaxed": "the QP was infeasible; the motion constraint was relaxed into a weighted term",
    "fallback": "the QP failed; the last safe torque was applied",
    "pd": "flexible object: joint PD hold on the feedforward (no elastic LQR)",
    "lqr": "flexible object: joint PD hold plus the elastic LQR",
}
_STATUS_LEVEL = {"relaxed": rr.TextLogLevel.WARN, "fallback": rr.TextLogLevel.ERROR}

_DEFORMATION_SHARE = 0.05  # largest displayed displacement / object size
_FORCE_SHARE = 0.25  # longest force arrow / object size
_AXIS_SHARE = 0.1  # axis length of drawn frames / object size
_PART = re.compile(r"[^A-Za-z0-9_.\-]")


def _part(name: str) -> str:
    """Return an entity-path part from a user name (see the module docstring)."""
    return _PART.sub("_", str(name)) or "_"


def _pose_error_names(dim: int) -> tuple[str, ...]:
    return ("x", "y", "theta") if dim == 3 else ("x", "y", "z", "rx", "ry", "rz")


def _stack(rows: Sequence[Array], width: int, name: str) -> Array:
    """Rows as a (K, width) float array; a zero width gives (K, 0)."""
    if width == 0 or not rows:
        return np.zeros((len(rows), width))
    arr = np.asarray(rows, dtype=float)
    if arr.shape != (len(rows), width):
        raise DimensionError(f"result.{name}", (len(rows), width), arr.shape)
    return arr


def _status_codes(status: Sequence[str]) -> tuple[Array, dict[str, int]]:
    codes = dict(STATUS_CODES)
    for s in status:
        if s not in codes:
            codes[s] = max(codes.values()) + 1
    return np.array([codes[s] for s in status], dtype=float), codes


def _scene_ticks(t: Array, period: float) -> NDArray[np.intp]:
    """Return the indices of the ticks drawn in the scene.

    One every ``period`` [s], plus the last.
    """
    if t.size == 0:
        return np.zeros(0, dtype=np.intp)
    if period <= 0:
        return np.arange(t.size)
    grid = t[0] + period * np.arange(int(np.floor((t[-1] - t[0]) / period + 1e-9)) + 1)
    idx = np.searchsorted(t, grid - 1e-9 * period, side="left")
    idx = np.unique(np.clip(idx, 0, t.size - 1))
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    return np.asarray(idx, dtype=np.intp)


def _arm_points(arm: Arm, q: Array, data: pin.Data) -> Array:
    """World positions [m] of the base, the joint origins and the grasp frame, (m+2, 3)."""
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


def _times(t: Array) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, duration=t)]


def _series(rec: rr.RecordingStream, path: str, t: Array, values: Array) -> None:
    rec.send_columns(path, indexes=_times(t), columns=rr.Scalars.columns(scalars=values))


def _object_size(system: CooperativeSystem) -> float:
    """Return the characteristic size of the object [m].

    It is the diagonal of its rest nodes' (or grasp points') bounding box; 1 m when that
    is zero.
    """
    obj = system.obj
    pts = np.asarray(obj.rest_nodes, dtype=float) if isinstance(obj, FlexibleBody) \
        else np.array([g.position for g in system.grasps], dtype=float)
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else 0.0
    return size if size > 1e-9 else 1.0


def write_recording(result: ClosedLoopResult, system: CooperativeSystem, path: Path,
                    tau_limits: tuple[Array | None, Array | None] = (None, None),
                    deformation_scale: float | None = None, *,
                    scene_period: float = DEFAULT_SCENE_PERIOD,
                    force_scale: float | None = None) -> Path:
    """Write a closed-loop run to a rerun recording file.

    The entity paths are listed in the module docstring (and in docs/run-folder.md,
    "Recording entity paths").  Time series are logged at every tick, the 3-D
    scene every ``scene_period`` of simulated time.

    Parameters
    ----------
    result
        The run (:func:`coopctl.config.loop_builder.run_closed_loop`), or any result
        with the same per-tick lists.
    system
        The plant's model: the one whose ``q_e``, ``arm_q`` and grasps the
        result holds (the arms, grasps and FE nodes drawn come from it).
    path
        Target file [usually ``*.rrd``]; its folder must exist.  Written
        under a temporary name and renamed when complete.
    tau_limits
        Lower and upper joint torque limits (a,) [N m or N], in ``tau``'s
        order (actuated joints, arm by arm), or None each; a scalar is applied
        to every joint.  Logged as constant series beside each torque.
    deformation_scale
        Magnification of the elastic displacement in the scene.  Default: the
        largest nodal displacement of the drawn frames shows as 5 % of the
        object's size (never below 1, i.e. never shrunk).
    scene_period
        Simulated time between two scene frames [s]; 0 or less draws every tick.
    force_scale
        Arrow length per newton of grasp force [m/N].  Default: the largest
        force drawn is 25 % of the object's size.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    DimensionError
        If the result's arrays do not match ``system`` (elastic coordinates,
        arms, actuators, task dimension).
    ModelError
        If the result's lists have different lengths.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    rec = rr.RecordingStream("coopctl", recording_id=str(uuid.uuid4()))
    rec.set_log_time_enabled(False)
    try:
        # In memory first: rerun's own file sink reports a failed write (a full disk)
        # only in its log; written here, the OSError reaches the caller.
        memory = rec.memory_recording()
        _log_all(rec, result, system, tau_limits, deformation_scale, scene_period,
                 force_scale)
        rec.flush()
        data = memory.drain_as_bytes()
    finally:
        rec.disconnect()
    try:
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _log_all(rec: rr.RecordingStream, result: ClosedLoopResult, system: CooperativeSystem,
             tau_limits: tuple[Array | None, Array | None], deformation_scale: float | None,
             scene_period: float, force_scale: float | None) -> None:
    t = np.asarray(result.t, dtype=float)
    n_ticks = t.size
    lengths = {name: len(getattr(result, name)) for name in (
        "pose_error", "tau", "internal_wrench", "internal_demand", "status", "solve_time",
        "q_e", "rotation", "position", "arm_q", "grasp_wrenches", "elastic_energy", "energy")}
    bad = {k: v for k, v in lengths.items() if v != n_ticks}
    if bad:
        raise ModelError(f"the result's lists must all have {n_ticks} ticks (one per time); "
                         f"got {bad}")
    d, n_el, a = system.dim, system.n_elastic, system.n_actuated
    k_int = int(np.asarray(result.internal_wrench[0]).size) if n_ticks else 0
    tau = _stack(result.tau, a, "tau")
    err = _stack(result.pose_error, d, "pose_error")
    q_e = _stack(result.q_e, n_el, "q_e")
    y = _stack(result.internal_wrench, k_int, "internal_wrench")
    y_d = _stack(result.internal_demand, k_int, "internal_demand")
    for row in result.arm_q:
        if len(row) != len(system.arms):
            raise DimensionError("result.arm_q", (len(system.arms),), (len(row),))

    # ---------------------------------------------------------- time series
    if n_ticks:
        names = _internal_names(system, k_int)
        for j, nm in enumerate(names):
            _series(rec, f"/internal/{nm}/actual", t, y[:, j])
            _series(rec, f"/internal/{nm}/demand", t, y_d[:, j])
        for j in range(n_el):
            _series(rec, f"/modes/q_{j}", t, q_e[:, j])
        if n_el:
            _series(rec, "/modes/elastic_energy", t, np.asarray(result.elastic_energy, float))
        _series(rec, "/energy/total", t, np.asarray(result.energy, float))
        limits = [None if lim is None else np.broadcast_to(np.asarray(lim, float), (a,))
                  for lim in tau_limits]
        for col, (arm_name, joint) in enumerate(_actuated_joints(system)):
            base = f"/torque/{arm_name}/{joint}"
            _series(rec, base, t, tau[:, col])
            for lim, tag, color in ((limits[0], "min", [80, 120, 220]),
                                    (limits[1], "max", [220, 80, 80])):
                if lim is not None:
                    rec.log(f"{base}/{tag}", rr.SeriesLines(colors=color, widths=1.0,
                                                           names=f"{joint} {tag}"), static=True)
                    _series(rec, f"{base}/{tag}", t, np.full(n_ticks, lim[col]))
        for j, nm in enumerate(_pose_error_names(d)):
            _series(rec, f"/pose_error/{nm}", t, err[:, j])
        _series(rec, "/qp/solve_time", t, np.asarray(result.solve_time, float))
        status = result.status  # one list (each access of a series builds one)
        codes, table = _status_codes(status)
        rec.log("/qp/status", rr.SeriesPoints(markers="circle", marker_sizes=2.0), static=True)
        _series(rec, "/qp/status", t, codes)
        change = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
        rec.send_columns("/qp/events", indexes=_times(t[change]), columns=rr.TextLog.columns(
            text=[f"t = {t[i]:.4f} s: status '{status[i]}'" for i in change],
            level=[_STATUS_LEVEL.get(status[i], rr.TextLogLevel.INFO) for i in change]))
    else:
        names, table = [], dict(STATUS_CODES)
    rows = "\n".join(f"| {c} | `{s}` | {_STATUS_MEANING.get(s, 'reported by the controller')} |"
                     for s, c in sorted(table.items(), key=lambda kv: kv[1]))
    rec.log("/qp/status_codes", rr.TextDocument(
        "# QP status codes (`/qp/status`)\n\n| code | status | meaning |\n|---|---|---|\n"
        + rows, media_type=rr.MediaType.MARKDOWN), static=True)

    # ---------------------------------------------------------------- scene
    scales = _log_scene(rec, result, system, t, q_e, scene_period, deformation_scale,
                        force_scale)
    rec.log("/info", rr.TextDocument(_info(system, result, t, names, scene_period, scales),
                                     media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("/run/status", rr.TextDocument(_run_status(result), media_type=rr.MediaType.MARKDOWN),
            static=True)


def _run_status(result: ClosedLoopResult) -> str:
    """``/run/status``: whether the run is complete, and why not."""
    complete = bool(getattr(result, "complete", True))
    if complete:
        return "complete: true"
    reason = getattr(result, "stop_reason", None) or "stopped early"
    return f"complete: false\n\nstop reason: {reason} (the recording holds the ticks so far)"


def _internal_names(system: CooperativeSystem, k: int) -> list[str]:
    """Path parts of the k internal-wrench directions (the system's basis names)."""
    if k == 0:
        return []
    try:
        names = list(system.internal_basis(system.nominal_state).names)
    except (ModelError, ValueError, np.linalg.LinAlgError):
        names = []
    if len(names) != k:
        names = [f"y_{j}" for j in range(k)]
    return [_part(n) for n in names]


def _actuated_joints(system: CooperativeSystem) -> list[tuple[str, str]]:
    """(arm part, joint part) of every entry of ``tau``, in order."""
    out = []
    for arm in system.arms:
        for name, act in zip(arm.joint_names, arm.actuated, strict=True):
            if act:
                out.append((_part(arm.name), _part(name)))
    return out


def _log_scene(rec: rr.RecordingStream, result: ClosedLoopResult, system: CooperativeSystem,
               t: Array, q_e: Array, period: float, deformation_scale: float | None,
               force_scale: float | None) -> tuple[float, float]:
    """Log the decimated 3-D scene; return (deformation scale, force scale [m/N])."""
    idx = _scene_ticks(t, period)
    size = _object_size(system)
    up = rr.ViewCoordinates.RIGHT_HAND_Y_UP if abs(system.gravity[1]) > abs(system.gravity[2]) \
        else rr.ViewCoordinates.RIGHT_HAND_Z_UP
    rec.log("/scene", up, static=True)
    times = _times(t[idx])
    frames = idx.size
    # Each series read once (an access builds the list of every tick).
    rotation, position, arm_q = result.rotation, result.position, result.arm_q
    grasp_wrenches = result.grasp_wrenches
    rot = np.asarray([rotation[i] for i in idx], dtype=float).reshape(frames, 3, 3)
    pos = np.asarray([position[i] for i in idx], dtype=float).reshape(frames, 3)

    # Arms.
    for k, arm in enumerate(system.arms):
        data = arm.model.createData()
        pts = [_arm_points(arm, np.asarray(arm_q[i][k], float), data) for i in idx]
        base = f"/scene/arms/{_part(arm.name)}"
        if frames:
            rec.send_columns(f"{base}/links", indexes=times,
                             columns=rr.LineStrips3D.columns(strips=pts))
            rec.send_columns(f"{base}/joints", indexes=times, columns=rr.Points3D.columns(
                positions=np.concatenate(pts)).partition([len(p) for p in pts]))
        rec.log(f"{base}/links", rr.LineStrips3D.from_fields(radii=0.01 * size),
                static=True)
        rec.log(f"{base}/joints", rr.Points3D.from_fields(radii=0.015 * size), static=True)

    # Object.
    obj = system.obj
    scale = 1.0 if deformation_scale is None else float(deformation_scale)
    if isinstance(obj, FlexibleBody):
        x = np.asarray(obj.rest_nodes, dtype=float)
        pd = np.asarray(obj.node_translation_shapes, dtype=float)  # (n, 3, N), R_p axes
        u = np.einsum("kaj,fj->fka", pd, q_e[idx]) if q_e.shape[1] else \
            np.zeros((frames, x.shape[0], 3))
        if deformation_scale is None:
            peak = float(np.linalg.norm(u, axis=2).max()) if u.size else 0.0
            scale = max(1.0, _DEFORMATION_SHARE * size / peak) if peak > 0 else 1.0
        shape = pos[:, None, :] + np.einsum("fab,fkb->fka", rot, x[None] + scale * u)
        rest = pos[:, None, :] + np.einsum("fab,kb->fka", rot, x)
        if frames:
            rec.send_columns("/scene/object/rest", indexes=times,
                             columns=rr.LineStrips3D.columns(strips=list(rest)))
        rec.log("/scene/object/rest", rr.LineStrips3D.from_fields(
            radii=0.002 * size, colors=[150, 150, 150]), static=True)
    else:
        gp = np.array([g.position for g in system.grasps], dtype=float)
        shape = pos[:, None, :] + np.einsum("fab,kb->fka", rot, gp)
    strips = [np.vstack([s, s[:1]]) if len(s) > 2 and not isinstance(obj, FlexibleBody)
              else s for s in shape]
    if frames:
        rec.send_columns("/scene/object/shape", indexes=times,
                         columns=rr.LineStrips3D.columns(strips=strips))
        rec.send_columns("/scene/object/nodes", indexes=times, columns=rr.Points3D.columns(
            positions=shape.reshape(-1, 3)).partition([shape.shape[1]] * frames))
        rec.send_columns("/scene/object/frame", indexes=times, columns=rr.Transform3D.columns(
            translation=pos, mat3x3=rot))
    rec.log("/scene/object/shape", rr.LineStrips3D.from_fields(
        radii=0.006 * size, colors=[230, 160, 40]), static=True)
    rec.log("/scene/object/nodes", rr.Points3D.from_fields(
        radii=0.008 * size, colors=[230, 160, 40]), static=True)
    rec.log("/scene/object/frame", rr.TransformAxes3D(_AXIS_SHARE * size), static=True)

    # Grasp frames and forces.
    p_task = task_selection(system.dim)
    zero6 = np.zeros(6)
    points = np.zeros((len(system.grasps), frames, 3))
    grots = np.zeros((len(system.grasps), frames, 3, 3))
    forces = np.zeros((len(system.grasps), frames, 3))
    n_el = system.n_elastic
    for f, i in enumerate(idx):
        qe = q_e[i] if n_el else np.zeros(0)
        wrenches = grasp_wrenches[i]
        for g_k, g in enumerate(system.grasps):
            _, _, r = obj.grasp_map(rot[f], zero6, qe, np.zeros(n_el), g.position, g.node)
            points[g_k, f] = pos[f] + r
            grots[g_k, f] = system.obj_grasp_rotation(rot[f], qe, g)
            sel = system.selections[g_k]
            w6 = p_task.T @ (sel @ np.asarray(wrenches[g.arm], dtype=float))
            forces[g_k, f] = w6[:3]
    if force_scale is None:
        peak_f = float(np.linalg.norm(forces, axis=2).max()) if forces.size else 0.0
        force_scale = _FORCE_SHARE * size / peak_f if peak_f > 0 else 0.0
    for g_k, g in enumerate(system.grasps):
        base = f"/scene/grasps/{_part(system.arms[g.arm].name)}"
        if frames:
            rec.send_columns(f"{base}/frame", indexes=times, columns=rr.Transform3D.columns(
                translation=points[g_k], mat3x3=grots[g_k]))
            rec.send_columns(f"{base}/force", indexes=times, columns=rr.Arrows3D.columns(
                origins=points[g_k], vectors=force_scale * forces[g_k]))
        rec.log(f"{base}/frame", rr.TransformAxes3D(0.5 * _AXIS_SHARE * size), static=True)
        rec.log(f"{base}/force", rr.Arrows3D.from_fields(
            radii=0.004 * size, colors=[200, 40, 200]), static=True)

    rec.log("/scene/scales", rr.TextDocument(
        f"# Scene scales\n\n* deformation: displacements drawn x{scale:.4g} "
        f"(`/scene/object/shape`, `/scene/object/nodes`)\n"
        f"* force: {force_scale:.4g} m/N (`/scene/grasps/*/force`)\n"
        f"* object size: {size:.4g} m; scene every {period:g} s of simulated time",
        media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("/scene/scales/deformation", rr.Scalars(scale), static=True)
    rec.log("/scene/scales/force", rr.Scalars(force_scale), static=True)
    return scale, float(force_scale)


def _info(system: CooperativeSystem, result: ClosedLoopResult, t: Array,
          internal: Sequence[str], period: float, scales: tuple[float, float]) -> str:
    span = f"{t[0]:.4g} .. {t[-1]:.4g} s" if t.size else "empty"
    lines = [
        f"# coopctl run: `{system.name}`",
        "",
        f"* object class: {system.object_class}; task dimension {system.dim}; "
        f"{len(system.arms)} arms; {system.n_elastic} elastic coordinates",
        f"* {t.size} ticks ({span}), timeline `{TIMELINE}` (simulated seconds)",
        f"* scene every {period:g} s; deformation x{scales[0]:.4g}; force {scales[1]:.4g} m/N",
        f"* internal-wrench directions: {', '.join(internal) or 'none'}",
        "* " + _run_status(result).replace("\n\n", "; "),
        "",
        "Entity paths are documented in `coopctl.app.recording` and docs/run-folder.md "
        "(\"Recording entity paths\").",
    ]
    return "\n".join(lines)
