"""The closed loop around a plant: the tick, its time series and their metrics.

:func:`close_loop` steps a :class:`~coopctl.sim.plant.Plant` under a controller at
the control period (the torque held over it, zero-order hold) and keeps every tick in
a :class:`ClosedLoopResult`, whose :meth:`ClosedLoopResult.metrics` summarise a run.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from coopctl.control.controller import Controller, ModalProjection, Reference, TickStatus
from coopctl.control.trajectory import pose_error
from coopctl.errors import (
    ConfigError,
    SimulationDivergedError,
)
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.spatial import Array
from coopctl.sim.plant import Plant


@dataclass(frozen=True)
class TickRecord:
    """Everything :func:`close_loop` keeps of one tick, sampled before the tick's step.

    Built complete, then appended to a :class:`ClosedLoopResult` in one
    :meth:`ClosedLoopResult.append`: a tick interrupted half way leaves no row.  ``d`` is
    the task dimension (3 planar, 6 spatial), ``a`` the number of actuated joints, ``k``
    of internal-wrench directions, ``N`` of elastic coordinates, ``m_i`` the joints and
    ``c_i`` the grasp-wrench components of arm i.

    Attributes
    ----------
    t
        Simulated time of the tick [s].
    pose_error
        Pose error of the object frame R_p against the reference, (d,) [m, rad]
        (:func:`coopctl.control.trajectory.pose_error`: world axes).
    tau
        Actuated joint torques held over the tick, (a,) [N m], arm by arm.
    internal_wrench, internal_demand
        The internal wrench the torques produce and the demanded one, (k,) [N, N m], in
        the system's named internal basis ((0,) outside the rigid class).
    status
        How the torques were obtained (:class:`~coopctl.control.controller.TickStatus`).
    qp_failure
        Why the tick's QP was not optimal: '' when it was, else the failed attempts'
        names joined by ``+`` (:attr:`coopctl.control.distribution.DistributionResult.failure`).
    solve_time, solve_cpu_time
        Wall time of the controller's computation [s], CPU time of its QP [s] (what
        ``distribution.time_limit`` caps; 0 where no QP runs).
    tick_time
        Wall time of the whole tick's control (sensing, projection, update) [s].
    active_torque_limits, active_wrench_bounds
        Indices into ``tau`` at a limit, and into the stacked grasp wrenches at a bound.
    q_e, qd_e
        The plant's elastic coordinates and their rates, (N,) (mass-normalised modes).
    rotation, position
        Pose of the object frame R_p in the world: (3, 3) rotation, (3,) position [m].
    twist
        The object's twist, (d,) [m/s, rad/s], world axes.
    arm_q
        Joint positions of each arm, a tuple of (m_i,) [rad], in arm order.
    grasp_wrenches
        Wrench of each arm on the object, a tuple of (c_i,) [N, N m], world axes, about
        the grasp point.
    elastic_energy
        Vibration energy about the rest shape the controller holds [J]
        (:class:`ClosedLoopResult`).
    energy
        The plant's total mechanical energy [J].
    """

    t: float
    pose_error: Array
    tau: Array
    internal_wrench: Array
    internal_demand: Array
    status: TickStatus
    qp_failure: str
    solve_time: float
    solve_cpu_time: float
    tick_time: float
    active_torque_limits: tuple[int, ...]
    active_wrench_bounds: tuple[int, ...]
    q_e: Array
    qd_e: Array
    rotation: Array
    position: Array
    twist: Array
    arm_q: tuple[Array, ...]
    grasp_wrenches: tuple[Array, ...]
    elastic_energy: float
    energy: float


def _series(name: str, doc: str) -> property:
    """Return a read-only property: the column ``name`` of every record, as a tuple."""
    def get(self: ClosedLoopResult) -> tuple[Any, ...]:
        return tuple(getattr(r, name) for r in self.records)
    return property(get, doc=f"{doc}, one a tick (a new tuple each access: bind it once; "
                    "append a TickRecord to add a tick).")


@dataclass
class ClosedLoopResult:
    """Time series and summary metrics of a closed-loop run.

    ``records`` holds one :class:`TickRecord` a tick, sampled before the tick's step,
    each appended complete (:meth:`append`), so every series has the same length.  The
    series are read as read-only lists, one entry a tick (``result.t``, ``result.tau``,
    ...: one property per field of :class:`TickRecord`, same name; each access builds
    a new list).  ``q_e``,
    ``qd_e``, the pose (``rotation`` (3, 3), ``position`` (3,) of R_p in the world),
    ``twist`` (d,), ``arm_q`` and the
    ``grasp_wrenches`` (per arm (c_i,), world axes, about the grasp point, by the
    arm on the object) are the plant's; ``energy`` [J] too.  ``elastic_energy`` [J] is
    the vibration energy ``(q_e - q_s)^T K_ee (q_e - q_s) / 2 + qd_e^T qd_e / 2``
    (modes are mass-normalised) about the rest shape the controller holds: the
    static deflection ``q_s`` at the reference's initial pose for a flexible object
    (its deflection can only be damped), the undeformed shape ``q_s = 0`` for an
    articulated one (its controller cancels the deflection).

    ``dt`` [s] is the tick, ``wall_time`` [s] the wall-clock time of the loop,
    ``tau_min``/``tau_max`` [N m] the controller's torque limits (None: none).
    ``qp_failure`` names why a tick's QP was not optimal ('' when it was;
    :attr:`coopctl.control.distribution.DistributionResult.failure`).  A run stopped early
    (Ctrl-C or SIGTERM, a diverging plant, a non-finite QP) keeps its rows up to the
    stop, with ``complete=False`` and ``stop_reason`` starting with ``"interrupted"``,
    ``"diverged"`` or ``"failed"``.  :meth:`arrays` gives every series as arrays (the run
    folder's ``timeseries.npz``), :meth:`metrics` the summary computed from them.
    """

    records: list[TickRecord] = field(default_factory=list)
    dt: float = 0.0
    wall_time: float = 0.0
    tau_min: Array | None = None
    tau_max: Array | None = None
    complete: bool = True
    stop_reason: str | None = None

    def append(self, record: TickRecord) -> None:
        """Add one tick's record (complete: the series never differ in length)."""
        self.records.append(record)

    t = _series("t", "Simulated time [s]")
    pose_error = _series("pose_error", "Pose error (d,) [m, rad]")
    tau = _series("tau", "Actuated joint torques (a,) [N m]")
    internal_wrench = _series("internal_wrench", "Internal wrench (k,) [N, N m]")
    internal_demand = _series("internal_demand", "Demanded internal wrench (k,) [N, N m]")
    status = _series("status", "Tick status (TickStatus)")
    qp_failure = _series("qp_failure", "Failed QP attempts ('' when optimal)")
    solve_time = _series("solve_time", "Controller wall time [s]")
    solve_cpu_time = _series("solve_cpu_time", "QP CPU time [s]")
    tick_time = _series("tick_time", "Tick wall time [s]")
    active_torque_limits = _series("active_torque_limits", "Indices of torques at a limit")
    active_wrench_bounds = _series("active_wrench_bounds",
                                   "Indices of grasp-wrench components at a bound")
    q_e = _series("q_e", "Elastic coordinates (N,)")
    qd_e = _series("qd_e", "Elastic rates (N,)")
    rotation = _series("rotation", "Rotation of R_p in the world (3, 3)")
    position = _series("position", "Position of R_p in the world (3,) [m]")
    twist = _series("twist", "Object twist (d,)")
    arm_q = _series("arm_q", "Joint positions per arm, tuple of (m_i,) [rad]")
    grasp_wrenches = _series("grasp_wrenches", "Wrench per arm on the object, tuple of (c_i,)")
    elastic_energy = _series("elastic_energy", "Vibration energy [J]")
    energy = _series("energy", "Total mechanical energy [J]")

    def arrays(self) -> dict[str, Array]:
        """Every series as an array, one row a tick (T ticks).

        Keys: ``t`` (T,) [s]; ``pose_error`` (T, d) [m, rad]; ``tau`` (T, a) [N m];
        ``internal_wrench``, ``internal_demand`` (T, k) [N, N m]; ``status`` (T,) str;
        ``qp_failure`` (T,) str ('' when the QP was optimal, else the failed attempts'
        names joined by ``+``); ``solve_time``, ``tick_time`` (T,) [s] (wall time);
        ``solve_cpu_time`` (T,) [s] (the thread's CPU time in the QP, what
        ``distribution.time_limit`` caps);
        ``active_torque_limits`` (T, a) and
        ``active_wrench_bounds`` (T, c) bool; ``q_e``, ``qd_e`` (T, N); ``rotation``
        (T, 3, 3); ``position`` (T, 3) [m]; ``twist`` (T, d); ``arm_q_<i>`` (T, m_i)
        [rad] and ``grasp_wrench_<i>`` (T, c_i) per arm i (in arm order);
        ``elastic_energy``, ``energy`` (T,) [J]; scalars ``dt``, ``wall_time`` [s],
        ``complete`` (bool), ``stop_reason`` (str, '' when complete); ``tau_min``,
        ``tau_max`` (a,) [N m] when the controller has limits.
        """
        n = len(self.t)

        def rows(values: Sequence[Array], width: int | None = None) -> Array:
            if not n:
                return np.zeros((0, width or 0))
            return np.asarray(values, dtype=float).reshape(n, -1)

        tau = rows(self.tau)
        arms = len(self.arm_q[0]) if n else 0
        widths = [np.asarray(w).size for w in self.grasp_wrenches[0]] if n else []
        out: dict[str, Array] = {
            "t": np.asarray(self.t, dtype=float),
            "pose_error": rows(self.pose_error),
            "tau": tau,
            "internal_wrench": rows(self.internal_wrench),
            "internal_demand": rows(self.internal_demand),
            "status": np.asarray(self.status, dtype=str),
            "qp_failure": np.asarray(self.qp_failure, dtype=str),
            "solve_time": np.asarray(self.solve_time, dtype=float),
            "solve_cpu_time": np.asarray(self.solve_cpu_time, dtype=float),
            "tick_time": np.asarray(self.tick_time, dtype=float),
            "active_torque_limits": _mask(self.active_torque_limits, tau.shape[1]),
            "active_wrench_bounds": _mask(self.active_wrench_bounds, sum(widths)),
            "q_e": rows(self.q_e),
            "qd_e": rows(self.qd_e),
            "rotation": np.asarray(self.rotation, dtype=float).reshape(n, 3, 3),
            "position": rows(self.position, 3),
            "twist": rows(self.twist),
            "elastic_energy": np.asarray(self.elastic_energy, dtype=float),
            "energy": np.asarray(self.energy, dtype=float),
        }
        for i in range(arms):
            out[f"arm_q_{i}"] = rows([q[i] for q in self.arm_q])
            out[f"grasp_wrench_{i}"] = rows([w[i] for w in self.grasp_wrenches])
        out["dt"] = np.asarray(self.dt, dtype=float)
        out["wall_time"] = np.asarray(self.wall_time, dtype=float)
        out["complete"] = np.asarray(self.complete)
        out["stop_reason"] = np.asarray(self.stop_reason or "")
        if self.tau_min is not None:
            out["tau_min"] = np.asarray(self.tau_min, dtype=float)
        if self.tau_max is not None:
            out["tau_max"] = np.asarray(self.tau_max, dtype=float)
        return out

    def metrics(self) -> RunMetrics:
        """Return the summary of :func:`metrics_from_arrays` on :meth:`arrays`."""
        return metrics_from_arrays(self.arrays())


#: Statuses of a tick that went as designed; any other counts as a QP failure.
NOMINAL_STATUSES = ("optimal", "square", "pd", "lqr")


def _mask(active: list[tuple[int, ...]], width: int) -> Array:
    out = np.zeros((len(active), width), dtype=bool)
    for row, idx in enumerate(active):
        out[row, list(idx)] = True
    return out


def _stat(values: Array, kind: str) -> float | None:
    if not values.size:
        return None
    return float(np.median(values) if kind == "median" else np.percentile(values, 95))


def _usage(tau: Array, limit: Array) -> Array:
    """Peak over the rows of tau / limit per joint.

    For tau on the limit's side (T, a); inf where the limit is 0 and tau is not.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(limit != 0, tau / np.where(limit != 0, limit, 1.0),
                     np.where(tau != 0, np.inf, 0.0))
    return np.asarray(r.max(axis=0))


def _list(values: Array) -> list[float] | None:
    return [float(v) for v in values] if values.size else None


@dataclass(frozen=True, eq=False)
class RunMetrics(Mapping[str, object]):
    """Summary metrics of a run (:func:`metrics_from_arrays`), read as a mapping too.

    A read-only ``Mapping`` of the field names (in this order, then the ``extra``
    keys) to their values: ``metrics["pose_rms"]``, ``metrics.get(...)``, ``keys()``,
    ``items()``, ``dict(metrics)``; equal to a dict of the same items.
    :meth:`to_dict` is the JSON-ready content (a run folder's ``metrics.json``).  None
    where a metric does not apply (no ticks, no internal wrench, no elastic mode, no
    limits); "per direction" lists have the task dimension d's entries, "per joint"
    the a actuated joints'.

    Attributes
    ----------
    ticks
        Number of ticks T.
    sim_time
        T x dt [s].
    wall_time
        Wall-clock time of the loop [s].
    real_time_factor
        sim_time / wall_time (> 1 is faster than real time); None for no wall time.
    complete
        False if the run stopped early (or, in a run folder, a file is missing).
    stop_reason
        Why it stopped early (see :class:`ClosedLoopResult`), None when complete.
    pose_rms, pose_max
        RMS and peak |pose error| per direction, (d,) [m, rad].
    internal_error_rms, internal_error_final
        RMS and last internal wrench minus its demand per internal direction, (k,)
        [N, N m]; None for k = 0.
    elastic_energy_initial, elastic_energy_peak
        First and largest vibration energy [J]; None without elastic coordinates.
    elastic_decay_time
        From when on the vibration energy stays at most 1 % of its initial value [s]
        (:func:`settling_time`); None if above at the end or starting at 0.
    tau_max
        Peak |tau| per joint, (a,) [N m].
    tau_limit_ratio, tau_limit_ratio_max
        Peak of tau / tau_max for tau > 0 and tau / tau_min for tau < 0 per joint (a,)
        (1 is at the limit; inf for a zero limit exceeded), and its maximum; None
        without limits.
    active_torque_limits, active_wrench_bounds
        Indices of the torques, of the stacked grasp-wrench components, ever at a
        limit / bound.
    qp_status
        Ticks per status string (sorted by status; plain ``str`` keys).
    qp_failures
        Ticks whose status is not in :data:`NOMINAL_STATUSES`.
    qp_relaxed, qp_fallback
        Ticks with the ``relaxed``, ``fallback`` status.
    qp_failure_reasons
        Failed solve attempts per name of :data:`coopctl.control.distribution.FAILURES`
        (``non_finite``, ``iteration_limit``, ``time_limit``, ...), sorted by name.
    solve_time_median, solve_time_p95
        Median and 95th percentile of the controller's wall time a tick [s].
    solve_cpu_time_max
        The longest tick's QP in CPU time [s] (against ``distribution.time_limit``).
    tick_time_median, tick_time_p95
        Median and 95th percentile of the whole tick's wall time [s].
    extra
        Keys a layer above adds after the fields (a run folder's ``model_range`` and
        ``missing_files``, :func:`coopctl.app.experiment.write_run_folder`); set with
        :meth:`extended`, never a field's name.
    """

    ticks: int
    sim_time: float
    wall_time: float
    real_time_factor: float | None
    complete: bool
    stop_reason: str | None
    pose_rms: list[float] | None
    pose_max: list[float] | None
    internal_error_rms: list[float] | None
    internal_error_final: list[float] | None
    elastic_energy_initial: float | None
    elastic_energy_peak: float | None
    elastic_decay_time: float | None
    tau_max: list[float] | None
    tau_limit_ratio: list[float] | None
    tau_limit_ratio_max: float | None
    active_torque_limits: list[int]
    active_wrench_bounds: list[int]
    qp_status: dict[str, int]
    qp_failures: int
    qp_relaxed: int
    qp_fallback: int
    qp_failure_reasons: dict[str, int]
    solve_time_median: float | None
    solve_time_p95: float | None
    solve_cpu_time_max: float | None
    tick_time_median: float | None
    tick_time_p95: float | None
    extra: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check that ``extra`` names no field."""
        clash = set(self.extra) & set(_METRIC_FIELDS)
        if clash:
            raise ConfigError("metrics.extra", f"names fields of RunMetrics: {sorted(clash)} "
                              "(set those with extended(), which replaces them)")

    def __getitem__(self, key: str) -> object:
        """Return a field's or an extra key's value (KeyError for another name)."""
        if key in _METRIC_FIELDS:
            return getattr(self, key)
        return self.extra[key]

    def __iter__(self) -> Iterator[str]:
        """Iterate over the field names in order, then the extra keys."""
        yield from _METRIC_FIELDS
        yield from self.extra

    def __len__(self) -> int:
        """Return the number of fields plus extra keys."""
        return len(_METRIC_FIELDS) + len(self.extra)

    def __contains__(self, key: object) -> bool:
        """Return whether ``key`` is a field or an extra key."""
        return key in _METRIC_FIELDS or key in self.extra

    def extended(self, **values: object) -> RunMetrics:
        """Return a copy with ``values`` set.

        A field's name replaces the field (in its place, e.g. ``complete``); any other
        name is an ``extra`` key, added after the fields (or replaced in place).
        """
        fields_ = {k: v for k, v in values.items() if k in _METRIC_FIELDS}
        extra = dict(self.extra)
        extra.update((k, v) for k, v in values.items() if k not in _METRIC_FIELDS)
        return replace(self, **fields_, extra=extra)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        """Return the items as a plain dict (deep copied), in order: what ``metrics.json`` holds.

        JSON-ready but for non-finite floats (``tau_limit_ratio`` can be inf), which
        :func:`coopctl.app.experiment.json_ready` writes as null.
        """
        return copy.deepcopy(dict(self.items()))

    @classmethod
    def from_dict(cls, values: Mapping[str, object]) -> RunMetrics:
        """Return the metrics of a dict (a loaded ``metrics.json``): fields, then extras.

        Raises
        ------
        ConfigError
            If a field is missing.
        """
        missing = [k for k in _METRIC_FIELDS if k not in values]
        if missing:
            raise ConfigError("metrics", f"missing keys {missing}")
        return cls(**{k: values[k] for k in _METRIC_FIELDS},  # type: ignore[arg-type]
                   extra={k: v for k, v in values.items() if k not in _METRIC_FIELDS})


#: The metric names of :class:`RunMetrics`, in the order of ``metrics.json``.
_METRIC_FIELDS: tuple[str, ...] = tuple(
    f.name for f in fields(RunMetrics) if f.name != "extra")


def metrics_from_arrays(arrays: Mapping[str, Array]) -> RunMetrics:
    """Summary metrics of a run from its arrays (:class:`RunMetrics`).

    From :meth:`ClosedLoopResult.arrays`, or a loaded ``timeseries.npz``; the items
    are :func:`_metrics_dict`'s.
    """
    return RunMetrics(**_metrics_dict(arrays))  # type: ignore[arg-type]


def _metrics_dict(arrays: Mapping[str, Array]) -> dict[str, object]:
    """Summary metrics of a run from its arrays, as a dict (:func:`metrics_from_arrays`).

    From :meth:`ClosedLoopResult.arrays`, or a loaded ``timeseries.npz``.  JSON-ready:
    lists per direction or joint, None where a metric does not apply (no ticks, no
    internal wrench, no elastic mode, no limits).

    Keys: ``ticks``; ``sim_time`` (ticks x dt) and ``wall_time`` [s];
    ``real_time_factor`` (sim_time / wall_time, > 1 is faster than real time);
    ``complete``, ``stop_reason``; ``pose_rms``, ``pose_max`` [m, rad] per direction;
    ``internal_error_rms``, ``internal_error_final`` [N, N m] per internal direction
    (actual minus demand); ``elastic_energy_initial``, ``elastic_energy_peak`` [J] and
    ``elastic_decay_time`` [s] (from when on the vibration energy stays at most 1 % of
    its initial value, :func:`settling_time`; None if it is above at the end or
    starts at 0); ``tau_max`` [N m] per joint
    (peak |tau|), ``tau_limit_ratio`` per joint (peak of tau / tau_max for tau > 0 and
    tau / tau_min for tau < 0; 1 is at the limit) and its maximum
    ``tau_limit_ratio_max``; ``active_torque_limits``, ``active_wrench_bounds`` (indices
    ever active); ``qp_status`` (count per status), ``qp_failures`` (ticks whose status
    is not in :data:`NOMINAL_STATUSES`), ``qp_relaxed``, ``qp_fallback``,
    ``qp_failure_reasons`` (failed solve attempts per name of
    :data:`coopctl.control.distribution.FAILURES`: ``non_finite``, ``iteration_limit``,
    ``time_limit``, ...); ``solve_time_median``/``_p95``, ``tick_time_median``/``_p95`` [s];
    ``solve_cpu_time_max`` [s] (the longest tick's QP in CPU time, against the cap).
    """
    t = np.asarray(arrays["t"], dtype=float)
    n = t.size
    dt = float(arrays["dt"])
    e = np.asarray(arrays["pose_error"], dtype=float)
    tau = np.asarray(arrays["tau"], dtype=float)
    status = [str(s) for s in np.asarray(arrays["status"]).tolist()]
    wall = float(arrays["wall_time"])
    sim_time = n * dt
    out: dict[str, object] = {
        "ticks": n,
        "sim_time": sim_time,
        "wall_time": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "complete": bool(arrays["complete"]),
        "stop_reason": str(arrays["stop_reason"]) or None,
        "pose_rms": _list(np.sqrt(np.mean(e**2, axis=0))) if n else None,
        "pose_max": _list(np.abs(e).max(axis=0)) if n else None,
    }
    iw = np.asarray(arrays["internal_wrench"], dtype=float)
    if n and iw.shape[1]:
        err = iw - np.asarray(arrays["internal_demand"], dtype=float)
        out["internal_error_rms"] = _list(np.sqrt(np.mean(err**2, axis=0)))
        out["internal_error_final"] = _list(err[-1])
    else:
        out["internal_error_rms"] = out["internal_error_final"] = None
    energy = np.asarray(arrays["elastic_energy"], dtype=float)
    has_modes = bool(n and np.asarray(arrays["q_e"]).shape[1])
    decay = None
    if has_modes and energy[0] > 0:
        decay = settling_time(t, energy, 0.01)
    out["elastic_energy_initial"] = float(energy[0]) if has_modes else None
    out["elastic_energy_peak"] = float(energy.max()) if has_modes else None
    out["elastic_decay_time"] = decay
    out["tau_max"] = _list(np.abs(tau).max(axis=0)) if n else None
    lo = arrays["tau_min"] if "tau_min" in arrays else None
    hi = arrays["tau_max"] if "tau_max" in arrays else None
    ratio = None
    if n and (lo is not None or hi is not None):
        ratio = np.zeros(tau.shape[1])
        if hi is not None:
            ratio = np.maximum(ratio, _usage(np.maximum(tau, 0.0), np.asarray(hi, float)))
        if lo is not None:
            ratio = np.maximum(ratio, _usage(np.minimum(tau, 0.0), np.asarray(lo, float)))
    out["tau_limit_ratio"] = _list(ratio) if ratio is not None else None
    out["tau_limit_ratio_max"] = float(ratio.max()) if ratio is not None and ratio.size \
        else None
    out["active_torque_limits"] = np.flatnonzero(
        np.asarray(arrays["active_torque_limits"]).any(axis=0)).tolist() if n else []
    out["active_wrench_bounds"] = np.flatnonzero(
        np.asarray(arrays["active_wrench_bounds"]).any(axis=0)).tolist() if n else []
    out["qp_status"] = {s: status.count(s) for s in sorted(set(status))}
    out["qp_failures"] = sum(s not in NOMINAL_STATUSES for s in status)
    out["qp_relaxed"] = status.count("relaxed")
    out["qp_fallback"] = status.count("fallback")
    reasons: dict[str, int] = {}
    for text in np.asarray(arrays.get("qp_failure", np.zeros(0, str))).tolist():
        for name in str(text).split("+") if text else ():
            reasons[name] = reasons.get(name, 0) + 1
    out["qp_failure_reasons"] = dict(sorted(reasons.items()))
    solve = np.asarray(arrays["solve_time"], dtype=float)
    tick = np.asarray(arrays["tick_time"], dtype=float)
    out["solve_time_median"] = _stat(solve, "median")
    out["solve_time_p95"] = _stat(solve, "p95")
    cpu = np.asarray(arrays.get("solve_cpu_time", np.zeros(0)), dtype=float)
    out["solve_cpu_time_max"] = float(cpu.max()) if cpu.size else None
    out["tick_time_median"] = _stat(tick, "median")
    out["tick_time_p95"] = _stat(tick, "p95")
    return out


def settling_time(t: Array, energy: Array, fraction: float) -> float | None:
    """Return the time from which ``energy`` stays at or below a fraction of its start.

    The first sample time ``t[k]`` [s] from which ``energy`` stays at most
    ``fraction`` of ``energy[0]`` to the end of the series; None if the last sample is
    above it.  (Not the first crossing: a slow closed-chain mode can carry the energy
    below and back above the level.)
    """
    above = np.flatnonzero(np.asarray(energy) > fraction * energy[0])
    if not above.size:
        return float(t[0])
    k = int(above[-1]) + 1
    return float(t[k]) if k < len(t) else None


class _RunFailedError(Exception):
    """A tick that must stop the run (a non-finite QP): its message is the reason."""


class _StopRequestError(Exception):
    """A stop asked for between two ticks (a signal): its message is the stop reason."""


def close_loop(plant: Plant, controller: Controller, reference: Reference,
               duration: float, dt: float, on_tick: Callable[[float], None] | None = None,
               stop: Callable[[], str | None] | None = None, substeps: int = 1
               ) -> ClosedLoopResult:
    """Close the loop around ``plant`` under ``controller`` and record every tick.

    Each tick the controller reads the plant's state (projected on its own modes
    when the plant's model differs), the torque is held for ``dt`` [s] (zero-order
    hold), over which the plant takes ``substeps`` steps of ``dt / substeps``.

    ``on_tick(t)`` is called after each tick with the simulated time [s]; ``stop()``
    too, and a text it returns (e.g. ``"SIGTERM"``) ends the run there with
    ``stop_reason`` ``"interrupted: <text> at t = ..."``.  A ``KeyboardInterrupt``
    (``"interrupted: Ctrl-C ..."``), a :class:`~coopctl.errors.SimulationDivergedError`
    (``"diverged: ..."``) or a QP whose input is not finite (``"failed: ..."``; the
    tick is kept, with the ``fallback`` status and the failure ``non_finite``) end it
    early too: the result keeps the ticks so far, with ``complete=False``.

    Raises
    ------
    ConfigError
        For a ``dt`` that is not finite and > 0, a ``duration`` that is not finite and
        >= 0, or ``substeps`` < 1.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError("dt", f"the control period must be finite and > 0 s, got {dt}")
    if not (math.isfinite(duration) and duration >= 0):
        raise ConfigError("duration", f"must be finite and >= 0 s, got {duration}")
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError("substeps", f"must be a whole number >= 1, got {substeps}")
    settings = getattr(controller, "settings", None)
    lo, hi = getattr(settings, "tau_min", None), getattr(settings, "tau_max", None)
    out = ClosedLoopResult(dt=dt, tau_min=None if lo is None else np.array(lo, dtype=float),
                           tau_max=None if hi is None else np.array(hi, dtype=float))
    same = plant.system is controller.system
    project = None if same else ModalProjection(controller.system, plant.system)
    n = plant.system.n_elastic
    stiffness = getattr(plant.system.obj, "stiffness", np.zeros((0, 0))) if n \
        else np.zeros((0, 0))
    q_static = static_equilibrium(plant.system, reference.at(0.0).pose)[1].q_e \
        if n and plant.system.object_class == "flexible" else np.zeros(n)
    start = time.perf_counter()
    try:
        _ticks(out, plant, controller, reference, int(round(duration / dt)), dt, project,
               stiffness, q_static, on_tick, stop, int(substeps))
    except KeyboardInterrupt:
        out.complete = False
        out.stop_reason = f"interrupted: Ctrl-C at t = {plant.t:.6g} s"
    except SimulationDivergedError as exc:
        out.complete = False
        out.stop_reason = f"diverged: {exc}"
    except _RunFailedError as exc:
        out.complete = False
        out.stop_reason = f"failed: {exc}"
    except _StopRequestError as exc:
        out.complete = False
        out.stop_reason = str(exc)
    out.wall_time = time.perf_counter() - start
    return out


def _ticks(out: ClosedLoopResult, plant: Plant, controller: Controller, reference: Reference,
           ticks: int, dt: float, project: ModalProjection | None, stiffness: Array,
           q_static: Array, on_tick: Callable[[float], None] | None,
           stop: Callable[[], str | None] | None = None, substeps: int = 1) -> None:
    """Run the ticks of :func:`close_loop`, appended to ``out``."""
    for _ in range(ticks):
        t = plant.t
        ref = reference.at(t)
        t0 = time.perf_counter()
        # What the sensors give (plant.sensing: delay, noise), on the controller's modes.
        seen = plant.observed_state(controller.reads_joints and project is None)
        if project is not None:
            seen = project(seen, controller.reads_joints)
        res = controller.update(t, seen, ref)
        tau = res.tau
        tick_time = time.perf_counter() - t0
        st = plant.state
        dq = st.q_e - q_static
        # Built complete, then appended once: an interrupt leaves no half-written row.
        out.append(TickRecord(
            t=t, pose_error=pose_error(ref.pose, st.pose), tau=tau.copy(),
            internal_wrench=res.internal_wrench, internal_demand=res.demand,
            status=TickStatus(res.status), qp_failure=res.failure,
            solve_time=res.solve_time, solve_cpu_time=res.solve_cpu_time,
            tick_time=tick_time, active_torque_limits=res.active_torque_limits,
            active_wrench_bounds=res.active_wrench_bounds, q_e=st.q_e.copy(),
            qd_e=st.qd_e.copy(), rotation=st.rotation.copy(), position=st.position.copy(),
            twist=st.twist.copy(), arm_q=tuple(q.copy() for q in st.arm_q),
            grasp_wrenches=plant.system.direct_dynamics(st, tau).grasp_wrenches,
            elastic_energy=0.5 * float(dq @ stiffness @ dq + st.qd_e @ st.qd_e),
            energy=plant.system.energy(st)))
        if "non_finite" in res.failure.split("+"):
            raise _RunFailedError(f"at t = {t:.6g} s {res.detail}; the run stopped there (the "
                          "tick is kept, with the fallback status)")
        for _ in range(substeps):
            plant.step(tau, dt / substeps)
        if on_tick is not None:
            on_tick(plant.t)
        why = stop() if stop is not None else None
        if why:
            raise _StopRequestError(f"interrupted: {why} at t = {plant.t:.6g} s")
