"""The time series of a rerun recording (:mod:`coopctl.app.recording`), one row a tick.

Internal wrench and demand, modal coordinates, the vibration energy (linear and as
``log10`` per mode: rerun-sdk 0.41's plots have no log axis), total energy, torques
with their limits, pose errors, the QP's times and statuses
(:func:`log_time_series`); the entity paths are listed in
:mod:`coopctl.app.recording`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from coopctl.app.modal_energy import ModalEnergies, modal_energies, mode_name
from coopctl.app.names import internal_directions, pose_components
from coopctl.app.recording_paths import entity_part, log_series, time_columns
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim.result import ClosedLoopResult

__all__ = ["ENERGY_MODES", "STATUS_CODES", "ModalEnergies", "actuated_joints",
           "internal_names", "log_time_series", "modal_energies", "pose_error_names"]

STATUS_CODES: dict[str, int] = {"optimal": 0, "square": 1, "relaxed": 2, "fallback": 3,
                                "pd": 4, "lqr": 5, "lqg": 6}
"""Scalar code of each known controller status (``/qp/status``)."""

ENERGY_MODES = 5
"""How many modes (those with the most energy over the run) get a log10 energy series.

The modes and their names are :mod:`coopctl.app.modal_energy`'s (``q_<j>``, from 0), as
in ``elastic.png``."""

_STATUS_LEVEL = {"relaxed": rr.TextLogLevel.WARN, "fallback": rr.TextLogLevel.ERROR}


def pose_error_names(dim: int) -> tuple[str, ...]:
    """Return the path parts of the pose error's components (planar or spatial)."""
    return pose_components(dim)


def internal_names(system: CooperativeSystem, k: int) -> list[str]:
    """Return the path parts of the k internal-wrench directions (the system's basis names)."""
    return [entity_part(n) for n in internal_directions(system, k, "y_{j}")]


def actuated_joints(system: CooperativeSystem) -> list[tuple[str, str]]:
    """Return (arm part, joint part) of every entry of ``tau``, in order."""
    out = []
    for arm in system.arms:
        for name, act in zip(arm.joint_names, arm.actuated, strict=True):
            if act:
                out.append((entity_part(arm.name), entity_part(name)))
    return out


def _log10(values: Array) -> Array:
    """``log10`` of energies [J]; NaN (a gap in the plot) where the energy is not above 0."""
    out = np.full(values.shape, np.nan)
    positive = values > 0
    out[positive] = np.log10(values[positive])
    return out


def _log_energies(rec: rr.RecordingStream, system: CooperativeSystem, t: Array,
                  result: ClosedLoopResult, series: dict[str, Array]) -> None:
    """Log the vibration energy [J], and ``log10(E / 1 J)`` of it, its 1 % line and modes."""
    total = np.asarray(result.elastic_energy, float)
    log_series(rec, "/modes/elastic_energy", t, total)
    base = "/modes/log10_energy"
    rec.log(f"{base}/total", rr.SeriesLines(names="log10(vibration energy / 1 J)", widths=2.0),
            static=True)
    log_series(rec, f"{base}/total", t, _log10(total))
    if total.size and total[0] > 0:
        rec.log(f"{base}/one_percent", rr.SeriesLines(
            names="1 % of the initial energy", colors=[150, 150, 150], widths=1.0), static=True)
        log_series(rec, f"{base}/one_percent", t, np.full(t.size, np.log10(0.01 * total[0])))
    rest = series.get("q_e_static", np.zeros_like(series["q_e"]))
    modes = modal_energies(system, series["q_e"], series["qd_e"], rest)
    if not modes.energy.size:
        return
    largest = np.argsort(modes.energy.sum(axis=0))[::-1][:ENERGY_MODES]
    for j in sorted(largest):
        path = f"{base}/{mode_name(j)}"
        rec.log(path, rr.SeriesLines(names=f"{mode_name(j)} ({modes.frequency[j]:.4g} Hz)",
                                     widths=1.0), static=True)
        log_series(rec, path, t, _log10(modes.energy[:, j]))


def _log_torques(rec: rr.RecordingStream, system: CooperativeSystem, t: Array, tau: Array,
                 tau_limits: tuple[Array | None, Array | None]) -> None:
    """Log each actuated joint's torque (K,) [N m or N] and its finite limits, if given.

    An infinite (or NaN) limit is no limit: not logged, as ``torques.png`` leaves it out.
    """
    a = system.n_actuated
    limits = [None if lim is None else np.broadcast_to(np.asarray(lim, float), (a,))
              for lim in tau_limits]
    for col, (arm_name, joint) in enumerate(actuated_joints(system)):
        base = f"/torque/{arm_name}/{joint}"
        log_series(rec, base, t, tau[:, col])
        for lim, tag, color in ((limits[0], "min", [80, 120, 220]),
                                (limits[1], "max", [220, 80, 80])):
            if lim is not None and np.isfinite(lim[col]):
                rec.log(f"{base}/{tag}", rr.SeriesLines(colors=color, widths=1.0,
                                                       names=f"{joint} {tag}"), static=True)
                log_series(rec, f"{base}/{tag}", t, np.full(t.size, lim[col]))


def _status_codes(status: Sequence[str]) -> tuple[Array, dict[str, int]]:
    codes = dict(STATUS_CODES)
    for s in status:
        if s not in codes:
            codes[s] = max(codes.values()) + 1
    return np.array([codes[s] for s in status], dtype=float), codes


def _log_status(rec: rr.RecordingStream, t: Array, status: list[str]) -> dict[str, int]:
    """Log ``/qp/status`` and the ``/qp/events`` of its changes; return the code table."""
    codes, table = _status_codes(status)
    rec.log("/qp/status", rr.SeriesPoints(markers="circle", marker_sizes=2.0), static=True)
    log_series(rec, "/qp/status", t, codes)
    change = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    rec.send_columns("/qp/events", indexes=time_columns(t[change]), columns=rr.TextLog.columns(
        text=[f"t = {t[i]:.4f} s: status '{status[i]}'" for i in change],
        level=[_STATUS_LEVEL.get(status[i], rr.TextLogLevel.INFO) for i in change]))
    return table


def log_time_series(rec: rr.RecordingStream, result: ClosedLoopResult,
                    system: CooperativeSystem, t: Array, series: dict[str, Array],
                    tau_limits: tuple[Array | None, Array | None]
                    ) -> tuple[list[str], dict[str, int]]:
    """Log every time series of a non-empty run (:mod:`coopctl.app.recording`).

    ``series`` holds the checked (K, width) arrays ``tau``, ``pose_error``, ``q_e``,
    ``qd_e``, ``internal_wrench``, ``internal_demand`` and (if the result holds it)
    ``q_e_static``.  Returns
    the internal-wrench direction names and the status code table.
    """
    y, y_d, q_e = series["internal_wrench"], series["internal_demand"], series["q_e"]
    names = internal_names(system, y.shape[1])
    for j, nm in enumerate(names):
        rec.log(f"/internal/{nm}/demand", rr.SeriesLines(names=f"{nm} demand", widths=1.0),
                static=True)
        log_series(rec, f"/internal/{nm}/actual", t, y[:, j])
        log_series(rec, f"/internal/{nm}/demand", t, y_d[:, j])
    for j in range(system.n_elastic):
        log_series(rec, f"/modes/{mode_name(j)}", t, q_e[:, j])
    if system.n_elastic:
        _log_energies(rec, system, t, result, series)
    log_series(rec, "/energy/total", t, np.asarray(result.energy, float))
    _log_torques(rec, system, t, series["tau"], tau_limits)
    for j, nm in enumerate(pose_error_names(system.dim)):
        log_series(rec, f"/pose_error/{nm}", t, series["pose_error"][:, j])
    log_series(rec, "/qp/solve_time", t, np.asarray(result.solve_time, float))
    # One list (each access of a series builds one).
    return names, _log_status(rec, t, result.status)
