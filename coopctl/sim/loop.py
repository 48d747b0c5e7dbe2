"""The closed loop around a plant: the tick, run for a duration.

:func:`close_loop` steps a :class:`~coopctl.sim.plant.Plant` under a controller at
the control period (the torque held over it, zero-order hold) and keeps every tick in
a :class:`~coopctl.sim.result.ClosedLoopResult` (one
:class:`~coopctl.sim.result.TickRecord` a tick), whose
:meth:`~coopctl.sim.result.ClosedLoopResult.metrics` summarise a run
(:mod:`coopctl.sim.metrics`).  Those names are importable from here too, where the
layers above have always imported them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from coopctl.control.controller import Controller, Reference
from coopctl.control.modal_projection import ModalProjection
from coopctl.control.tick import TickResult, TickStatus
from coopctl.control.trajectory import ReferencePoint, pose_error
from coopctl.errors import ConfigError, SimulationDivergedError
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.spatial import Array
from coopctl.sim.plant import Plant
from coopctl.sim.result import ClosedLoopResult, TickRecord

#: Default vibration-energy bound of a run, as a multiple of its first tick's vibration
#: energy (at least :data:`ELASTIC_ENERGY_FLOOR`): a loop that multiplies the energy it
#: should damp a hundredfold is unstable (paper_flexible with a 2 ms sensing delay
#: goes from 0.17 J to 163 J in 0.2 s).
ELASTIC_ENERGY_GROWTH = 100.0
#: [J]: the smallest first-tick energy the default bound scales (a run from rest).
ELASTIC_ENERGY_FLOOR = 0.01
#: Relative excess over a torque limit that ends a run (the QP's own tolerance is 1e-9).
TORQUE_LIMIT_TOLERANCE = 1e-6
#: [m, rad]: how far (largest pose-error component) the reference may move from the
#: pose of the last rest shape before the plant's static deflection is solved again,
#: for a controller without a design point of its own (one with a ``design_point``,
#: the flexible controller, re-solves on the ticks it re-designs instead) and without a
#: ``redesign_distance``.
REST_SHAPE_DISTANCE = 1e-3


class _RestShape:
    """The rest shape the vibration energy is measured about (``q_e_static``).

    The shape the controller holds where its model is the plant's.

    Flexible object: the plant's static deflection (:func:`static_equilibrium`) at the
    reference pose, solved at the first tick and solved again at the reference pose of
    the tick on which the controller's design point moves (``controller.design_point.pose``
    changes: it re-designed at that reference, so the two coincide), or, for a
    controller without a design point, whenever the reference is more than its
    ``redesign_distance`` (else :data:`REST_SHAPE_DISTANCE`; largest component of
    :func:`pose_error`, [m] or [rad]) from the pose it was last solved at.  Articulated
    object: the undeformed shape (its controller cancels the deflection); rigid: no
    coordinate.

    Parameters
    ----------
    plant
        The plant whose deflection is solved.
    controller
        The controller whose ``design_point`` (or ``redesign_distance``) sets the
        re-solve ticks.
    """

    def __init__(self, plant: Plant, controller: Controller) -> None:
        """Keep the plant's model; nothing is solved before the first tick."""
        self.system = plant.system
        n = self.system.n_elastic
        self.solves = bool(n) and self.system.object_class == "flexible"
        self.controller = controller
        self.distance = float(getattr(controller, "redesign_distance", REST_SHAPE_DISTANCE))
        self.pose: Array | None = None
        self.design_pose: Array | None = self._design_pose()
        self.q_static = np.zeros(n)

    def _design_pose(self) -> Array | None:
        """Return the controller's design point pose (a copy), or None if it has none."""
        pose = getattr(getattr(self.controller, "design_point", None), "pose", None)
        return None if pose is None else np.array(pose, dtype=float)

    def _moved(self, pose: Array) -> bool:
        """Whether the rest shape must be solved again at the reference ``pose``."""
        if self.pose is None:
            return True
        if self.design_pose is None:
            return bool(np.abs(pose_error(pose, self.pose)).max() > self.distance)
        now = self._design_pose()
        if now is None or np.array_equal(now, self.design_pose):
            return False
        self.design_pose = now
        return True

    def at(self, t: float, pose: Array) -> Array:
        """Return the rest shape (N,) for the reference ``pose`` of the tick at ``t`` [s].

        Called after the controller's tick (its re-design, if any, already made).

        Raises
        ------
        SimulationDivergedError
            If the plant has no static equilibrium at a pose it must be solved at.
        """
        if not self.solves or not self._moved(pose):
            return self.q_static
        try:
            self.q_static = static_equilibrium(self.system, pose)[1].q_e
        except SimulationDivergedError as exc:
            raise SimulationDivergedError(
                f"the plant's rest shape at the reference pose of t = {t:.6g} s: {exc}",
                t) from exc
        self.pose = np.array(pose, dtype=float)
        return self.q_static


class _Guard:
    """The bounds a run must stay within; a tick beyond one ends it as diverged.

    Parameters
    ----------
    tau_min, tau_max
        The controller's torque limits (a,) [N m], or None.
    max_elastic_energy
        The vibration-energy bound [J]; None: :data:`ELASTIC_ENERGY_GROWTH` times the
        first tick's vibration energy (at least :data:`ELASTIC_ENERGY_FLOOR`).
    """

    def __init__(self, tau_min: Array | None, tau_max: Array | None,
                 max_elastic_energy: float | None) -> None:
        """Keep the limits; the default energy bound is set at the first tick."""
        self.tau_min, self.tau_max = tau_min, tau_max
        self.bound = max_elastic_energy
        self.default = max_elastic_energy is None

    def check(self, record: TickRecord) -> None:
        """Raise SimulationDivergedError if ``record`` is beyond a bound."""
        e, t = record.elastic_energy, record.t
        if self.bound is None:
            self.bound = ELASTIC_ENERGY_GROWTH * max(e, ELASTIC_ENERGY_FLOOR)
        if e > self.bound:
            how = (f"{ELASTIC_ENERGY_GROWTH:g} times the first tick's" if self.default
                   else "run.max_elastic_energy")
            raise SimulationDivergedError(
                f"the vibration energy {e:.4g} J passed its bound {self.bound:.4g} J ({how}) "
                f"at t = {t:.6g} s: the loop is unstable", t)
        for name, lim, sign in (("upper", self.tau_max, 1.0), ("lower", self.tau_min, -1.0)):
            if lim is None:
                continue
            excess = sign * (record.tau - lim) - TORQUE_LIMIT_TOLERANCE * np.abs(lim)
            if np.any(excess > 0):
                j = int(np.argmax(excess))
                raise SimulationDivergedError(
                    f"torque {j} = {record.tau[j]:.6g} N m is beyond its {name} limit "
                    f"{lim[j]:.6g} N m at t = {t:.6g} s: the controller does not hold the "
                    "limits (controller.distribution.tau_limit)", t)


class _RunFailedError(Exception):
    """A tick that must stop the run (a non-finite QP): its message is the reason."""


class _StopRequestError(Exception):
    """A stop asked for between two ticks (a signal): its message is the stop reason."""


def close_loop(plant: Plant, controller: Controller, reference: Reference,
               duration: float, dt: float, on_tick: Callable[[float], None] | None = None,
               stop: Callable[[], str | None] | None = None, substeps: int = 1,
               max_elastic_energy: float | None = None) -> ClosedLoopResult:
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
    early too: the result keeps the ticks so far, with ``complete=False``.  So does a tick
    whose vibration energy passes ``max_elastic_energy`` [J] (default
    :data:`ELASTIC_ENERGY_GROWTH` times the first tick's, at least
    :data:`ELASTIC_ENERGY_FLOOR`) or whose torque is beyond the controller's limits
    (``"diverged: ..."``; the tick is kept).

    The vibration energy of each tick is measured about a rest shape (``q_e_static``,
    :class:`_RestShape`): for a flexible object the plant's static deflection at the
    reference pose (the shape the controller holds when its model is the plant's),
    solved again at the reference pose on the tick the controller's design point
    moves (a controller without one: whenever the reference has moved more than its
    ``redesign_distance``, else :data:`REST_SHAPE_DISTANCE`, from where it was last
    solved), so a moving reference does not count the change of the held shape as
    vibration.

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
                           tau_max=None if hi is None else np.array(hi, dtype=float),
                           sensors=plant.sensors.kind)
    same = plant.system is controller.system
    project = None if same else ModalProjection(controller.system, plant.system)
    n = plant.system.n_elastic
    stiffness = getattr(plant.system.obj, "stiffness", np.zeros((0, 0))) if n \
        else np.zeros((0, 0))
    rest = _RestShape(plant, controller)
    start = time.perf_counter()
    try:
        guard = _Guard(out.tau_min, out.tau_max, max_elastic_energy)
        _ticks(out, plant, controller, reference, int(round(duration / dt)), dt, project,
               stiffness, rest, on_tick, stop, int(substeps), guard)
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


def _tick(plant: Plant, controller: Controller, project: ModalProjection | None, t: float,
          ref: ReferencePoint) -> tuple[TickResult, float]:
    """Return the controller's tick on what the plant's sensors give, and its time [s].

    A cell's sensors: their readings (:meth:`Plant.read`) to
    :meth:`Controller.sense`; the ``oracle`` set: the plant's state (delayed, noisy,
    on the controller's modes when the models differ) to :meth:`Controller.update`.
    The time is the controller's wall time (projection included), not the simulated
    sensors'.
    """
    if plant.sensors.kind != "oracle":
        readings = plant.read()
        t0 = time.perf_counter()
        return controller.sense(t, readings, ref), time.perf_counter() - t0
    seen = plant.observed_state(controller.reads_joints and project is None)
    t0 = time.perf_counter()
    if project is not None:
        seen = project(seen, controller.reads_joints)
    return controller.update(t, seen, ref), time.perf_counter() - t0


def _estimates(res: TickResult) -> dict[str, Array]:
    """Return a tick's observer estimates as :class:`TickRecord` fields (empty: none)."""
    est = res.estimate
    if est is None:
        return {}
    return {"q_e_estimate": est.q_e, "qd_e_estimate": est.qd_e,
            "disturbance_estimate": est.disturbance}


def _ticks(out: ClosedLoopResult, plant: Plant, controller: Controller, reference: Reference,
           ticks: int, dt: float, project: ModalProjection | None, stiffness: Array,
           rest: _RestShape, on_tick: Callable[[float], None] | None,
           stop: Callable[[], str | None] | None = None, substeps: int = 1,
           guard: _Guard | None = None) -> None:
    """Run the ticks of :func:`close_loop`, appended to ``out``."""
    for _ in range(ticks):
        t = plant.t
        ref = reference.at(t)
        res, tick_time = _tick(plant, controller, project, t, ref)
        tau = res.tau
        st = plant.state
        q_static = rest.at(t, ref.pose)
        dq = st.q_e - q_static
        tm = plant.system.terms(st)
        # The plant's grasp wrenches under the torque and the pushes acting now (the
        # commanded torque: torque noise, when configured, is drawn inside the step).
        wrenches = plant.system.direct_dynamics(st, tau, tm,
                                                plant.external_wrench(t)).grasp_wrenches
        internal = (plant.system.internal_projector(st, tm) @ np.concatenate(wrenches)
                    if res.internal_wrench.size else res.internal_wrench)
        # Built complete, then appended once: an interrupt leaves no half-written row.
        out.append(TickRecord(
            t=t, pose_error=pose_error(ref.pose, st.pose), tau=tau.copy(),
            internal_wrench=internal, internal_demand=res.demand,
            internal_wrench_estimate=res.internal_wrench,
            status=TickStatus(res.status), qp_failure=res.failure,
            solve_time=res.solve_time, solve_cpu_time=res.solve_cpu_time,
            tick_time=tick_time, active_torque_limits=res.active_torque_limits,
            active_wrench_bounds=res.active_wrench_bounds, q_e=st.q_e.copy(),
            qd_e=st.qd_e.copy(), rotation=st.rotation.copy(), position=st.position.copy(),
            twist=st.twist.copy(), arm_q=tuple(q.copy() for q in st.arm_q),
            grasp_wrenches=wrenches,
            elastic_energy=0.5 * float(dq @ stiffness @ dq + st.qd_e @ st.qd_e),
            q_e_static=q_static.copy(), energy=plant.system.energy(st), **_estimates(res)))
        if guard is not None:
            guard.check(out.records[-1])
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
