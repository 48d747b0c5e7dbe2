"""The closed loop's time series: one :class:`TickRecord` a tick, a :class:`ClosedLoopResult`.

:func:`coopctl.sim.loop.close_loop` builds each tick's record complete and appends it
(:class:`~coopctl.sim.series.Series`); :meth:`ClosedLoopResult.arrays` gives the
series as arrays (a run folder's ``timeseries.npz``) and :meth:`ClosedLoopResult.metrics`
their summary (:class:`~coopctl.sim.metrics.RunMetrics`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from coopctl.control.tick import TickStatus
from coopctl.model.spatial import Array
from coopctl.sim.metrics import RunMetrics, metrics_from_arrays
from coopctl.sim.series import Series, column


@dataclass(frozen=True)
class TickRecord:
    """Everything :func:`~coopctl.sim.loop.close_loop` keeps of a tick, sampled before its step.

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
        The plant's internal wrench (its grasp wrenches under the torques, at the tick's
        state, projected on the plant's named internal basis) and the demanded one,
        (k,) [N, N m] ((0,) outside the rigid class).
    internal_wrench_estimate
        The internal wrench the controller predicted for its torques on its own model
        (the QP's ``Y_tau tau + y0``), (k,) [N, N m]: equal to ``internal_wrench`` to
        round-off only when the model is the plant.
    status
        How the torques were obtained (:class:`~coopctl.control.tick.TickStatus`).
    qp_failure
        Why the tick's QP was not optimal: '' when it was, else the failed attempts'
        names joined by ``+``
        (:attr:`coopctl.control.distribution_types.DistributionResult.failure`).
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
        Vibration energy about the rest shape ``q_e_static`` [J]
        (:class:`ClosedLoopResult`).
    energy
        The plant's total mechanical energy [J].
    q_e_estimate, qd_e_estimate, disturbance_estimate
        The observer's elastic coordinates and rates (N_c,) and disturbance wrench
        (d,) [N, N m], in the controller's coordinates ((0,) without an observer).
    q_e_static
        The rest shape ``elastic_energy`` is measured about, (N,) in the plant's
        elastic coordinates: the plant's static deflection at the reference pose
        (re-solved at the reference pose on the tick the controller re-designs, or when
        the reference has moved by its re-design distance,
        :func:`~coopctl.sim.loop.close_loop`) for a flexible object, zeros for an
        articulated one, (0,) for a rigid one.
    """

    t: float
    pose_error: Array
    tau: Array
    internal_wrench: Array
    internal_demand: Array
    internal_wrench_estimate: Array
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
    q_e_estimate: Array = field(default_factory=lambda: np.zeros(0))
    qd_e_estimate: Array = field(default_factory=lambda: np.zeros(0))
    disturbance_estimate: Array = field(default_factory=lambda: np.zeros(0))
    q_e_static: Array = field(default_factory=lambda: np.zeros(0))


#: A column of :class:`ClosedLoopResult`: one field of every tick's record.
_tick_column = partial(column, per="tick", record="TickRecord")


@dataclass
class ClosedLoopResult(Series[TickRecord]):
    """Time series and summary metrics of a closed-loop run.

    ``records`` holds one :class:`TickRecord` a tick, sampled before the tick's step,
    each appended complete (:meth:`append`), so every series has the same length.  The
    series are read as tuples, one entry a tick (``result.t``, ``result.tau``,
    ...: one property per field of :class:`TickRecord`, same name; each access builds
    a new tuple).  ``q_e``,
    ``qd_e``, the pose (``rotation`` (3, 3), ``position`` (3,) of R_p in the world),
    ``twist`` (d,), ``arm_q`` and the
    ``grasp_wrenches`` (per arm (c_i,), world axes, about the grasp point, by the
    arm on the object) are the plant's; ``energy`` [J] too.  ``elastic_energy`` [J] is
    the vibration energy ``(q_e - q_s)^T K_ee (q_e - q_s) / 2 + qd_e^T qd_e / 2``
    (modes are mass-normalised) about the rest shape ``q_s`` (``q_e_static``, one row
    a tick): the plant's static deflection at the reference pose for a flexible object
    (its deflection can only be damped), solved at the first tick and again at the
    reference pose on the tick the controller's design point moves (a controller
    without one: whenever the reference has moved more than its re-design distance),
    so that a moving reference's change of the held shape is not counted as vibration;
    the undeformed shape ``q_s = 0`` for an articulated one (its controller cancels the
    deflection).

    ``dt`` [s] is the tick, ``wall_time`` [s] the wall-clock time of the loop,
    ``tau_min``/``tau_max`` [N m] the controller's torque limits (None: none).
    ``qp_failure`` names why a tick's QP was not optimal ('' when it was;
    :attr:`coopctl.control.distribution_types.DistributionResult.failure`).  A run stopped early
    (Ctrl-C or SIGTERM, a diverging plant, a non-finite QP) keeps its rows up to the
    stop, with ``complete=False`` and ``stop_reason`` starting with ``"interrupted"``,
    ``"diverged"`` or ``"failed"``.  :meth:`arrays` gives every series as arrays (the run
    folder's ``timeseries.npz``), :meth:`metrics` the summary computed from them.
    """

    dt: float = 0.0
    wall_time: float = 0.0
    tau_min: Array | None = None
    tau_max: Array | None = None
    complete: bool = True
    stop_reason: str | None = None

    t = _tick_column("t", "Simulated time [s]")
    pose_error = _tick_column("pose_error", "Pose error (d,) [m, rad]")
    tau = _tick_column("tau", "Actuated joint torques (a,) [N m]")
    internal_wrench = _tick_column("internal_wrench", "Internal wrench (k,) [N, N m]")
    internal_demand = _tick_column("internal_demand", "Demanded internal wrench (k,) [N, N m]")
    internal_wrench_estimate = _tick_column("internal_wrench_estimate",
                                            "Controller's predicted internal wrench (k,)")
    status = _tick_column("status", "Tick status (TickStatus)")
    qp_failure = _tick_column("qp_failure", "Failed QP attempts ('' when optimal)")
    solve_time = _tick_column("solve_time", "Controller wall time [s]")
    solve_cpu_time = _tick_column("solve_cpu_time", "QP CPU time [s]")
    tick_time = _tick_column("tick_time", "Tick wall time [s]")
    active_torque_limits = _tick_column("active_torque_limits", "Indices of torques at a limit")
    active_wrench_bounds = _tick_column("active_wrench_bounds",
                                        "Indices of grasp-wrench components at a bound")
    q_e = _tick_column("q_e", "Elastic coordinates (N,)")
    qd_e = _tick_column("qd_e", "Elastic rates (N,)")
    rotation = _tick_column("rotation", "Rotation of R_p in the world (3, 3)")
    position = _tick_column("position", "Position of R_p in the world (3,) [m]")
    twist = _tick_column("twist", "Object twist (d,)")
    arm_q = _tick_column("arm_q", "Joint positions per arm, tuple of (m_i,) [rad]")
    grasp_wrenches = _tick_column("grasp_wrenches",
                                  "Wrench per arm on the object, tuple of (c_i,)")
    elastic_energy = _tick_column("elastic_energy", "Vibration energy [J]")
    energy = _tick_column("energy", "Total mechanical energy [J]")
    q_e_estimate = _tick_column("q_e_estimate", "Observer's elastic coordinates (N_c,)")
    qd_e_estimate = _tick_column("qd_e_estimate", "Observer's elastic rates (N_c,)")
    disturbance_estimate = _tick_column("disturbance_estimate",
                                        "Observer's disturbance wrench (d,) [N, N m]")
    q_e_static = _tick_column("q_e_static", "Rest shape of the vibration energy (N,)")
    #: What the controller read: ``"cell"`` (the sensors) or ``"oracle"`` (the state).
    sensors: str = "oracle"

    def arrays(self) -> dict[str, Array]:
        """Every series as an array, one row a tick (T ticks).

        Keys: ``t`` (T,) [s]; ``pose_error`` (T, d) [m, rad]; ``tau`` (T, a) [N m];
        ``internal_wrench`` (the plant's), ``internal_demand``,
        ``internal_wrench_estimate`` (the controller's prediction) (T, k) [N, N m];
        ``status`` (T,) str;
        ``qp_failure`` (T,) str ('' when the QP was optimal, else the failed attempts'
        names joined by ``+``); ``solve_time``, ``tick_time`` (T,) [s] (wall time);
        ``solve_cpu_time`` (T,) [s] (the thread's CPU time in the QP, what
        ``distribution.time_limit`` caps);
        ``active_torque_limits`` (T, a) and
        ``active_wrench_bounds`` (T, c) bool; ``q_e``, ``qd_e`` (T, N); ``rotation``
        (T, 3, 3); ``position`` (T, 3) [m]; ``twist`` (T, d); ``arm_q_<i>`` (T, m_i)
        [rad] and ``grasp_wrench_<i>`` (T, c_i) per arm i (in arm order);
        ``elastic_energy``, ``energy`` (T,) [J]; ``q_e_estimate``, ``qd_e_estimate``
        (T, N_c) and ``disturbance_estimate`` (T, d) [N, N m] (the observer's, in the
        controller's coordinates; width 0 without an observer); ``q_e_static``
        (T, N) (the rest shape ``elastic_energy`` is measured about, the plant's static
        deflection at the reference pose; width 0 for a rigid object); scalars ``sensors``
        (``cell`` or ``oracle``), ``dt``, ``wall_time`` [s],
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
            "internal_wrench_estimate": rows(self.internal_wrench_estimate),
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
            "q_e_estimate": rows(self.q_e_estimate),
            "qd_e_estimate": rows(self.qd_e_estimate),
            "disturbance_estimate": rows(self.disturbance_estimate),
            "q_e_static": rows(self.q_e_static),
        }
        for i in range(arms):
            out[f"arm_q_{i}"] = rows([q[i] for q in self.arm_q])
            out[f"grasp_wrench_{i}"] = rows([w[i] for w in self.grasp_wrenches])
        out["dt"] = np.asarray(self.dt, dtype=float)
        out["wall_time"] = np.asarray(self.wall_time, dtype=float)
        out["complete"] = np.asarray(self.complete)
        out["stop_reason"] = np.asarray(self.stop_reason or "")
        out["sensors"] = np.asarray(self.sensors)
        if self.tau_min is not None:
            out["tau_min"] = np.asarray(self.tau_min, dtype=float)
        if self.tau_max is not None:
            out["tau_max"] = np.asarray(self.tau_max, dtype=float)
        return out

    def metrics(self) -> RunMetrics:
        """Return the summary of :func:`metrics_from_arrays` on :meth:`arrays`."""
        return metrics_from_arrays(self.arrays())


def _mask(active: list[tuple[int, ...]], width: int) -> Array:
    out = np.zeros((len(active), width), dtype=bool)
    for row, idx in enumerate(active):
        out[row, list(idx)] = True
    return out

