"""The internal wrench the wrist force/torque sensors measure, and its integral feedback.

Each wrist sensor reads the wrench its arm applies on the object in its own frame (the
arm's grasp frame, about the grasp point;
:attr:`Readings.wrist_wrenches <coopctl.control.readings.Readings.wrist_wrenches>`).
Turned into world axes with the grasp frame's rotation at the estimated state
(:func:`~coopctl.control.readings.wrench_to_world`) and restricted to the grasp's
transmitted rows ``L_i``, the stacked readings are the grasp wrenches ``f`` (c,) of
the model; ``Y f`` (``Y = E^+ (I - G^# G)``,
:func:`~coopctl.model.internal.internal_projector`) is the measured internal wrench in
the named basis.  :class:`InternalWrenchIntegral` integrates the error between the
demand and that measurement and corrects the demand the QP is given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from coopctl.control.readings import wrench_to_world
from coopctl.control.tick import TickResult, TickStatus
from coopctl.errors import ConfigError, DimensionError
from coopctl.model.compiled_tick import compiled_measured_internal
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, SystemState
from coopctl.model.system import CooperativeSystem


def measured_joints(state: SystemState, joints: Sequence[Array | None] | None,
                    arm: int) -> Array:
    """Return arm ``arm``'s encoder readings (m_i,) [rad] where it has them all.

    Else the (estimated) state's joints, which are re-solved on the model's grasp
    geometry: the encoders are where the arm is, a grasp offset included.
    """
    q = None if joints is None else joints[arm]
    if q is None or not np.all(np.isfinite(q)):
        return state.arm_q[arm]
    return np.asarray(q, dtype=float)


def _checked(system: CooperativeSystem, wrist_wrenches: Sequence[Array | None]
             ) -> list[Array] | None:
    """Return the readings as float arrays (d,) each, None when a grasp has none."""
    if len(wrist_wrenches) != len(system.grasps):
        raise DimensionError("wrist_wrenches", (len(system.grasps),), (len(wrist_wrenches),))
    out = []
    for k, reading in enumerate(wrist_wrenches):
        if reading is None:
            return None
        w = np.asarray(reading, dtype=float)
        if w.shape != (system.dim,):
            raise DimensionError(f"wrist_wrenches[{k}]", (system.dim,), w.shape)
        out.append(w)
    return out


def measured_grasp_wrenches(system: CooperativeSystem, state: SystemState,
                            wrist_wrenches: Sequence[Array | None],
                            arm_data: Sequence[pin.Data] | None = None,
                            joints: Sequence[Array | None] | None = None) -> Array | None:
    """Return the grasp wrenches the wrist sensors read, as the model stacks them.

    Parameters
    ----------
    system
        The controller's model.
    state
        The (estimated) state: its arms' joints give each sensor frame's rotation.
    wrist_wrenches
        Per grasp, the sensor's reading in its own frame, planar (3,) or spatial (6,)
        [N, N m], or None for a grasp without a sensor.
    arm_data
        Per arm, a Pinocchio workspace (:meth:`Arm.create_data
        <coopctl.model.arms.Arm.create_data>`); default new ones.
    joints
        Per arm, the encoder readings (m_i,) [rad] that give the sensor frames'
        rotations (:func:`measured_joints`); None: the state's joints.

    Returns
    -------
    numpy.ndarray or None
        The components along each ``L_i``, world axes, about the grasp points [N, N m],
        grasp by grasp (c,); None when a grasp has no reading.
    """
    readings = _checked(system, wrist_wrenches)
    if readings is None:
        return None
    parts = []
    for k, (g, w) in enumerate(zip(system.grasps, readings, strict=True)):
        data = None if arm_data is None else arm_data[g.arm]
        q = measured_joints(state, joints, g.arm)
        rot = system.arms[g.arm].grasp_placement(q, data).rotation
        parts.append(system.selections[k].T @ wrench_to_world(w, rot))
    return np.concatenate(parts)


def measured_internal_wrench(system: CooperativeSystem, state: SystemState,
                             wrist_wrenches: Sequence[Array | None],
                             terms: ClosedChainTerms | None = None,
                             arm_data: Sequence[pin.Data] | None = None,
                             joints: Sequence[Array | None] | None = None) -> Array | None:
    """Return the internal wrench (k,) [N, N m] the wrist sensors measure, named basis.

    ``Y f`` for the :func:`measured_grasp_wrenches` ``f`` (``Y``:
    :meth:`CooperativeSystem.internal_projector
    <coopctl.model.system.CooperativeSystem.internal_projector>` at ``state``, with
    its ``terms`` when given, evaluated at the grasp points the arms' forward
    kinematics give, from ``joints`` (per arm, the encoder readings (m_i,), None or a
    NaN: that arm's joints in ``state``)); None when a grasp has no reading.
    """
    if system.uses_compiled and terms is None:   # one call to the core
        readings = _checked(system, wrist_wrenches)
        if readings is None:
            return None
        system.check_state(state)   # where the Python path's terms check it
        q = [measured_joints(state, joints, g.arm) for g in system.grasps]
        fast = compiled_measured_internal(system, state, q, readings)
        if fast is not None:
            return fast
    f = measured_grasp_wrenches(system, state, wrist_wrenches, arm_data, joints)
    if f is None:
        return None
    tm = system.terms(state) if terms is None else terms
    # The grasp points where the arms' encoders put them (forward kinematics), not where
    # the model holds them: a grasp offset the model lacks would turn the basis.
    points = [system.arms[g.arm].grasp_placement(
        measured_joints(state, joints, g.arm),
        None if arm_data is None else arm_data[g.arm]).translation for g in system.grasps]
    return np.asarray(system.internal_projector(state, tm, points) @ f, dtype=float)


class InternalWrenchIntegral:
    """Integral action on the internal wrench: ``y_cmd = y* + k_i int (y* - y_meas) dt``.

    Anti-windup: a tick whose QP was not optimal or held a grasp-wrench component at
    a bound adds nothing (the demand it was given was not met for a reason the
    integral cannot remove).

    Parameters
    ----------
    gain
        ``k_i`` [1/s], >= 0 (0: no integral; :attr:`Gains.internal_ki
        <coopctl.control.controller.Gains.internal_ki>`).
    size
        Number of internal directions k.
    """

    def __init__(self, gain: float, size: int) -> None:
        if not np.isfinite(gain) or gain < 0:
            raise ConfigError("controller.gains.internal_ki",
                              f"must be finite and >= 0, got {gain}")
        self.gain = float(gain)
        #: ``int (y* - y_meas) dt`` [N s, N m s], named basis (k,).
        self.integral = np.zeros(size)
        self._t_last: float | None = None

    def reset(self) -> None:
        """Zero the integral and forget the last tick's time."""
        self.integral = np.zeros_like(self.integral)
        self._t_last = None

    def core_state(self) -> Array:
        """Return ``[integral (k); t_last; 1.0 if a tick was seen else 0.0]`` for the core.

        The core's tick (:meth:`RigidController.sense
        <coopctl.control.rigid_controller.RigidController.sense>`) runs :meth:`commanded` and
        :meth:`advance` on it in place; :meth:`adopt_core_state` takes it back.  One
        array kept from tick to tick, the integral copied in where it is not the one
        the last :meth:`adopt_core_state` gave.
        """
        kept = self.__dict__.get("_core_kept")
        if kept is None:
            kept = self.__dict__["_core_kept"] = [np.empty(len(self.integral) + 2), None]
        buf = kept[0]
        if self.integral is not kept[1]:
            buf[:-2] = self.integral
        t_last = self._t_last
        if t_last is None:
            buf[-2] = buf[-1] = 0.0
        else:
            buf[-2], buf[-1] = t_last, 1.0
        return buf

    def adopt_core_state(self, state: Array) -> None:
        """Take the integral and the tick time of a :meth:`core_state` the core updated.

        The integral is a new array (the core changes its buffer in place).
        """
        self.integral = state[:-2].copy()
        kept = self.__dict__.get("_core_kept")
        if kept is not None and state is kept[0]:
            kept[1] = self.integral
        self._t_last = float(state[-2]) if state[-1] else None

    def __getstate__(self) -> dict[str, object]:
        """Copy or pickle without the core's buffer (a copy makes its own)."""
        out = dict(self.__dict__)
        out.pop("_core_kept", None)
        return out

    def commanded(self, demand: Array) -> Array:
        """Return the demand handed to the QP (k,) [N, N m]: ``y* + k_i int e dt``."""
        return np.asarray(demand, dtype=float) + self.gain * self.integral

    def advance(self, t: float, error: Array, result: TickResult) -> bool:
        """Integrate ``error`` (k,) [N, N m] over the time since the last tick.

        Parameters
        ----------
        t
            This tick's time [s].
        error
            ``y* - y_meas`` at this tick, named basis.
        result
            This tick's QP result (its status and active wrench bounds).

        Returns
        -------
        bool
            Whether the tick integrated (False on the first tick and under anti-windup).
        """
        t_last, self._t_last = self._t_last, t
        if t_last is None or self.gain == 0.0:
            return False
        if result.status != TickStatus.OPTIMAL or result.active_wrench_bounds:
            return False
        self.integral = self.integral + (t - t_last) * np.asarray(error, dtype=float)
        return True
