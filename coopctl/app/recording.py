"""A closed-loop run as a rerun recording file (``.rrd``).

:func:`write_recording` turns a :class:`~coopctl.sim.result.ClosedLoopResult`
into a rerun recording written straight to a file: no viewer, no server, no
network.  Open it with ``rerun recording.rrd``: it opens with its own layout (a
blueprint, :mod:`coopctl.app.recording_blueprint`), the 3-D scene beside the time
series.  The recording is built in memory, then written under a temporary name
beside the target and renamed when complete, so a reader never sees a half-written
recording and a failed write (a full disk) raises ``OSError``.

Every time-varying entity is on one timeline, ``time``: the simulated time
[s] (a *duration* timeline, stored in nanoseconds).  The time series are
logged at every tick (with ``send_columns``, so 10 000 ticks stay fast); the
3-D scene at its own rate (:mod:`coopctl.app.recording_rate`: by default eight times
the frequency under which 99 % of the vibration's displacement variance lies, at
least 100 Hz, at most the tick rate; the drawn deformation low-pass filtered at a
quarter of it, and the recording says how much of the vibration lies above).
Scalars are stored as float64 (the result's values exactly); the scene's positions
as float32.  What the caller may choose (scene rate, magnification, force scale,
URDF files) is a :class:`~coopctl.app.recording_options.RecordingOptions`.

Entity paths
------------
Path parts made from user names (arms, joints, links, internal-wrench directions)
keep ``A-Z a-z 0-9 _ - .``; any other character becomes ``_``.

Static
    ``/info``
        Markdown summary: system, object class, ticks, whether the run is complete
        (a partial recording says so, with the stop reason), the scene's rate and
        filter, the magnification and force scale and how each was chosen, how each
        arm is drawn, the internal-wrench directions.
    ``/run/status``, ``/run/complete``
        Markdown: ``complete: true`` or ``complete: false`` and the stop reason
        (``interrupted: ...``, ``diverged: ...``, ``failed: ...``) with the time the
        run stopped ("partial recording"); and the same as a scalar, 1 or 0.
    ``/qp/status_codes``
        Markdown table of the codes used by ``/qp/status``.
    ``/scene``
        View coordinates (y up when gravity is along -y, else z up).
    ``/scene/scales``
        Markdown: the scene's rate, cutoff, magnification and force scale.
    ``/scene/scales/deformation``, ``/scene/scales/force``, ``/scene/scales/rate``,
    ``/scene/scales/cutoff``
        The same as scalars: magnification [-], arrow length per newton [m/N],
        frames per second [Hz], the deformation's low-pass cutoff [Hz].

Time series (every tick)
    ``/internal/<name>/actual``, ``/internal/<name>/demand``
        Internal wrench achieved and demanded along each named basis direction
        (e.g. ``squeeze``, ``shear``, ``bending``) [N or N m].  Only when the
        result holds internal wrenches (rigid objects held redundantly).
    ``/modes/q_<j>``
        Modal coordinate ``q_e[j]`` of the plant, ``j = 0 .. N-1``
        [sqrt(kg) m: modes are mass-normalised].  Only for N > 0.
    ``/modes/elastic_energy``
        Vibration energy about the rest shape (the plant's static deflection at the
        reference pose, ``q_e_static``) [J].  Only for
        N > 0.
    ``/modes/log10_energy/total``, ``/modes/log10_energy/one_percent``,
    ``/modes/log10_energy/q_<j>``
        ``log10`` of the vibration energy / 1 J (rerun's plots have no log axis),
        of 1 % of its initial value (when above 0), and of the energy of each of
        the :data:`~coopctl.app.recording_series.ENERGY_MODES` object modes with the
        most energy over the run (mode ``j`` is coordinate ``q_e[j]``, from 0, as in
        ``/modes/q_<j>`` and ``elastic.png``: :mod:`coopctl.app.modal_energy`; the
        series' names give the mode's own frequency); a gap where an energy is 0.  Only for
        N > 0.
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
        (articulated: no QP), 2 relaxed, 3 fallback, 4 pd, 5 lqr, 6 lqg (flexible), 7+
        any other status in order of appearance).
    ``/qp/events``
        Text log: one line at the first tick and at each tick the status
        changes (warning for ``relaxed``, error for ``fallback``).

3-D scene (at the scene's rate), world frame, metres
    ``/scene/arms/<arm>/links``
        Line strip base -> joint origins -> grasp frame origin (Pinocchio
        forward kinematics of the arm model at the logged ``arm_q``).  The
        base is the last fixed frame on the arm's root (a URDF's base link),
        or joint 1's origin when the model has none (MDH arms).
    ``/scene/arms/<arm>/joints``
        Points at the base, the joint origins and the grasp frame origin.
    ``/scene/arms/<arm>/meshes/<link>_<k>``
        The arm's URDF meshes, where the recording has its URDF file
        (:mod:`coopctl.app.recording_meshes`): a static :class:`rerun.Asset3D` and its
        world placement at each frame.
    ``/scene/object/shape``
        Deformable object (flexible or articulated, an FE model): line strip
        through the FE nodes in node order, ``p + R (X_k + Phi_d(k) (q_s + s (q_e -
        q_s)))``: the vibration about the rest shape ``q_s`` magnified by ``s``
        (``/scene/scales/deformation``, also in the strip's label), ``q_e`` low-pass
        filtered at ``/scene/scales/cutoff``; the arms' grasp frames follow the
        true, unscaled deformation.  Rigid object: line strip through its grasp
        points (closed for 3 or more).
    ``/scene/object/nodes``
        Points at the same (scaled) FE nodes, or at the rigid grasp points.
    ``/scene/object/rest``
        The rest shape ``q_s`` (unmagnified) at the current pose (deformable objects).
    ``/scene/object/frame``
        The object frame R_p: a transform (translation ``p``, rotation ``R``)
        with axes drawn.
    ``/scene/reference/ghost``, ``/scene/reference/frame``
        The ghost: the object's rest shape (rigid: its outline) at the reference
        pose, faint and translucent; and the reference frame, axes drawn.
    ``/scene/grasps/<arm>/frame``
        Grasp frame of each arm on the (deformed, unscaled) object: transform
        with axes drawn.
    ``/scene/grasps/<arm>/force``
        Arrow at the grasp point: force part of the wrench the arm applies on
        the object (world axes) times ``/scene/scales/force`` [m/N].
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from coopctl.app.recording_blueprint import recording_blueprint
from coopctl.app.recording_info import log_info
from coopctl.app.recording_options import RecordingOptions
from coopctl.app.recording_scene import log_scene
from coopctl.app.recording_series import STATUS_CODES, log_time_series
from coopctl.errors import DimensionError, ModelError
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim.result import ClosedLoopResult

__all__ = ["STATUS_CODES", "write_recording"]


def _stack(rows: Sequence[Array], width: int, name: str) -> Array:
    """Rows as a (K, width) float array; a zero width gives (K, 0)."""
    if width == 0 or not rows:
        return np.zeros((len(rows), width))
    arr = np.asarray(rows, dtype=float)
    if arr.shape != (len(rows), width):
        raise DimensionError(f"result.{name}", (len(rows), width), arr.shape)
    return arr


def write_recording(result: ClosedLoopResult, system: CooperativeSystem, path: Path,
                    tau_limits: tuple[Array | None, Array | None] = (None, None), *,
                    options: RecordingOptions | None = None) -> Path:
    """Write a closed-loop run to a rerun recording file.

    The entity paths are listed in the module docstring (and in docs/run-folder.md,
    "Recording entity paths").  Time series are logged at every tick, the 3-D
    scene at the scene's rate; the blueprint is saved with them.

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
    options
        Scene rate, magnification, force scale and URDF files
        (:class:`~coopctl.app.recording_options.RecordingOptions`); None: every
        automatic choice, no URDF meshes.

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
    opts = RecordingOptions() if options is None else options
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    rec = rr.RecordingStream("coopctl", recording_id=str(uuid.uuid4()))
    rec.set_log_time_enabled(False)
    try:
        # In memory first: rerun's own file sink reports a failed write (a full disk)
        # only in its log; written here, the OSError reaches the caller.
        memory = rec.memory_recording()
        _log_all(rec, result, system, tau_limits, opts)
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


def _checked_series(result: ClosedLoopResult, system: CooperativeSystem, n_ticks: int
                    ) -> dict[str, Array]:
    """Return the result's per-tick series as arrays, checked against ``system``.

    ``t`` (K,), ``tau`` (K, a), ``pose_error`` (K, d), ``q_e`` and ``qd_e`` (K, N),
    ``internal_wrench`` and ``internal_demand`` (K, k), and ``q_e_static`` (K, N) when
    the result holds the rest shape of every tick (a deformable object's run).

    Raises
    ------
    ModelError
        If the result's lists have different lengths.
    DimensionError
        If an array does not match ``system``.
    """
    lengths = {name: len(getattr(result, name)) for name in (
        "pose_error", "tau", "internal_wrench", "internal_demand", "status", "solve_time",
        "q_e", "qd_e", "rotation", "position", "arm_q", "grasp_wrenches", "elastic_energy",
        "energy")}
    bad = {k: v for k, v in lengths.items() if v != n_ticks}
    if bad:
        raise ModelError(f"the result's lists must all have {n_ticks} ticks (one per time); "
                         f"got {bad}")
    k_int = int(np.asarray(result.internal_wrench[0]).size) if n_ticks else 0
    n = system.n_elastic
    widths = {"tau": system.n_actuated, "pose_error": system.dim, "q_e": n, "qd_e": n,
              "internal_wrench": k_int, "internal_demand": k_int}
    series = {name: _stack(getattr(result, name), width, name)
              for name, width in widths.items()}
    rest = list(getattr(result, "q_e_static", ()))
    if n and len(rest) == n_ticks and all(np.size(r) == n for r in rest):
        series["q_e_static"] = np.asarray(rest, dtype=float).reshape(n_ticks, n)
    for row in result.arm_q:
        if len(row) != len(system.arms):
            raise DimensionError("result.arm_q", (len(system.arms),), (len(row),))
    series["t"] = np.asarray(result.t, dtype=float)
    return series


def _log_all(rec: rr.RecordingStream, result: ClosedLoopResult, system: CooperativeSystem,
             tau_limits: tuple[Array | None, Array | None], options: RecordingOptions) -> None:
    """Log every entity of the recording (module docstring) of ``result``, and its layout."""
    t = np.asarray(result.t, dtype=float)
    series = _checked_series(result, system, t.size)
    names, table = log_time_series(rec, result, system, t, series, tau_limits) if t.size \
        else ([], dict(STATUS_CODES))
    scene = log_scene(rec, result, system, series, options)
    log_info(rec, system, result, t, names, scene, scene.sampling.rate * scene.sampling.stride,
             table)
    limits = any(lim is not None for lim in tau_limits)
    rec.send_blueprint(recording_blueprint(system, names, limits))
