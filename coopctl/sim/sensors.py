"""The sensors of a simulated cell: :class:`SensorBank` turns the plant's steps into readings.

The plant records every state it reaches (:meth:`SensorBank.record`, at t = 0 and
after every step, with the torque held over the step that ended there and the
external wrench on the object over it); the controller gets :meth:`SensorBank.read`,
a :class:`~coopctl.control.readings.Readings`, and nothing else.

Each channel (encoders, wrist force/torque, joint torques, strain gauges) samples on
its own grid,
``k / rate`` for k = 0, 1, ...: a reading at t is the latest sample at least
``delay`` old (before the first one is, the sample at t = 0).  A sample at time s
holds the plant's latest recorded state at or before s (the plant's time step is
the finest the bank resolves).  Its value is the true one plus ``bias`` plus white
Gaussian noise, rounded to a multiple of ``resolution``; the noise of sample k of a
channel comes from a generator seeded by ``(seed, channel, k)``, so equal seeds give
bit-identical readings whatever the times they are read at, and a sample read twice
reads the same.

The wrist F/T sensor of grasp i reads the wrench the arm applies on the object,
about the grasp point: ``M_sys nudot = W_s tau - b_sys + f_ext`` at the sample's
state, then :func:`~coopctl.model.direct_dynamics.grasp_solution`'s ``f_i`` (world
axes, along ``L_i``), expanded to the full wrench ``L_i f_i`` and rotated into the
sensor's frame, the arm's grasp frame ``R`` (``Arm.grasp_placement`` of the plant's
joints): ``R^T f, R^T m`` (:func:`~coopctl.control.readings.wrench_to_sensor`;
planar, the in-plane force and the moment about z).  It is computed once per sample
read, not at every step.  :func:`coopctl.control.readings.wrench_to_world` is the
inverse.

A strain gauge reads the plant object's top-fibre strain at its FE node,
``S q_e`` with ``S`` from the plant's own FE and modal basis (all its modes;
:func:`coopctl.model.objects.strain.strain_rows`), at the sample's state.

The specifications and the sets of them live in :mod:`coopctl.sim.sensor_specs`
(imported here too).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopctl.control.readings import Readings, wrench_to_sensor
from coopctl.errors import (
    ConfigError,
    SimulationDivergedError,
    SingularConfigurationError,
    UnreachableGraspError,
)
from coopctl.model.objects.strain import object_strain_rows
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem
from coopctl.sim.sensor_specs import (
    ORACLE,
    EncoderSpec,
    ForceTorqueSpec,
    JointTorqueSpec,
    SensorSet,
    StrainGaugeSpec,
    cell_sensors,
    oracle_sensors,
)

__all__ = ["ORACLE", "EncoderSpec", "ForceTorqueSpec", "JointTorqueSpec", "SensorBank",
           "SensorSet", "StrainGaugeSpec", "cell_sensors", "oracle_sensors"]

#: Channel numbers in the noise generators' seeds.
_ENCODERS, _WRENCHES, _TORQUES, _ORACLE, _STRAINS = 1, 2, 3, 4, 5
#: Slack on sample times [s]: plant times are sums of steps, grid times k / rate.
_EPS = 1e-9
#: How many samples (of every channel together) the cache keeps.
_CACHED = 32


@dataclass(frozen=True)
class _Record:
    """One recorded plant state: its number, time [s], torque (a,) and wrench (d + N,)."""

    index: int
    t: float
    state: SystemState
    tau: Array
    f_ext: Array


class SensorBank:
    """The sensors of a simulated cell (module docstring).

    Parameters
    ----------
    system
        The plant's system (its arms, grasps and dynamics).
    sensors
        Which sensors and what they are.
    seed
        Seed of the sensor noise: equal seeds give bit-identical readings.

    Raises
    ------
    ConfigError
        Naming ``plant.sensors.encoders.off``, ``plant.sensors.force_torque.grasps`` or
        ``plant.sensors.force_torque.bias`` for masks or a bias that do not fit the
        system, ``plant.sensors.strain_gauges.nodes`` for gauges on an object that is
        not a beam with a section height, or at a node it does not have.
    """

    def __init__(self, system: CooperativeSystem, sensors: SensorSet, seed: int = 0) -> None:
        self.system = system
        self.sensors = sensors
        self.seed = int(seed)
        self._enc_on = sensors.encoders_on(system)
        self._ft_on = sensors.ft_on(system)
        ft = sensors.force_torque
        # Per component (d,): bias, resolution; the noise std for every grasp (n d,).
        self._ft_axes = None if ft is None else self._ft_figures(ft)
        # The gauges' rows on the plant's own q_e (n_gauges, N), None without gauges.
        sg = sensors.strain_gauges
        self._strain_rows = None if sg is None else object_strain_rows(system.obj, sg.nodes)
        starts = np.cumsum([0] + [arm.n_actuated for arm in system.arms])
        self._tau_slices = tuple(slice(int(starts[i]), int(starts[i + 1]))
                                 for i in range(len(system.arms)))
        self._n_nu = system.dim + system.n_elastic
        self._data = system.create_data()
        self._records: list[_Record] = []
        self._cache: OrderedDict[tuple[int, int, int], Any] = OrderedDict()
        specs: list[EncoderSpec | ForceTorqueSpec | JointTorqueSpec | StrainGaugeSpec] = [
            sensors.encoders]
        specs += [s for s in (ft, sensors.joint_torque, sensors.strain_gauges) if s is not None]
        self._horizon = max([s.delay + (1.0 / s.rate if math.isfinite(s.rate) else 0.0)
                             for s in specs] + [sensors.oracle.delay])

    def _ft_figures(self, ft: ForceTorqueSpec) -> tuple[Array, Array, Array]:
        """Return the wrist sensors' bias (d,), noise std (n d,) and resolution (d,)."""
        bias, std, res = ft.per_axis(self.system.dim)
        return (np.array(bias), np.tile(np.array(std), len(self.system.grasps)),
                np.array(res))

    # ------------------------------------------------------------------ input
    def record(self, t: float, state: SystemState, tau: Array, f_ext: Array) -> None:
        """Keep the plant's state at time ``t`` [s] for the samples to come.

        Parameters
        ----------
        t
            The plant's time [s], not before the last recorded one.
        state
            The plant's state at ``t``.
        tau
            The torque the actuators applied over the step that ended at ``t`` (a,)
            [N m, N prismatic], torque noise included (at t = 0: the torque held before
            the run, zeros if none).
        f_ext
            The external wrench on the object over that step (d + N,) [N, N m],
            R_p's origin, world axes (the plant's pushes).

        Raises
        ------
        ConfigError
            (``t``, ``tau``, ``f_ext``) for a time before the last or a wrong shape.
        """
        if self._records and not t >= self._records[-1].t - _EPS:
            raise ConfigError("t", f"recorded at t = {t} s after t = {self._records[-1].t} s; "
                              "record the plant's states in time order")
        tau_a = np.array(tau, dtype=float)
        f_a = np.array(f_ext, dtype=float)
        if tau_a.shape != (self.system.n_actuated,):
            raise ConfigError("tau", f"shape {tau_a.shape}, expected ({self.system.n_actuated},)")
        if f_a.shape != (self._n_nu,):
            raise ConfigError("f_ext", f"shape {f_a.shape}, expected ({self._n_nu},)")
        index = self._records[-1].index + 1 if self._records else 0
        self._records.append(_Record(index, float(t), state, tau_a, f_a))
        # Keep the latest record at least the horizon old, and every later one.
        old = float(t) - self._horizon - _EPS
        while len(self._records) > 1 and self._records[1].t <= old:
            del self._records[0]

    # ----------------------------------------------------------------- output
    def read(self, t: float) -> Readings:
        """Return every sensor's reading at time ``t`` [s] (module docstring).

        Raises
        ------
        ConfigError
            (``t``) before anything is recorded, or for a sample older than the kept
            history (reading far in the past).
        SimulationDivergedError
            For an ``oracle`` state whose noise puts the object out of the arms' reach.
        """
        if not self._records:
            raise ConfigError("t", "nothing recorded yet: record the initial state first")
        sn = self.sensors
        q, q_time = self._encoders(t)
        wrenches, w_time = self._wrenches(t)
        torques = self._torques(t)
        strains, s_time = self._strains(t)
        oracle = self._oracle(t) if sn.kind == "oracle" else None
        return Readings(t=float(t), joint_positions=q, joint_time=q_time,
                        wrist_wrenches=wrenches, wrench_time=w_time,
                        joint_torques=torques, oracle=oracle, strains=strains,
                        strain_time=s_time)

    # -------------------------------------------------------------- sampling
    def _sample(self, t: float, delay: float, rate: float) -> tuple[int, float, _Record]:
        """Return the key, time [s] and record of a channel's latest sample ``delay`` old.

        On a finite ``rate`` the key is the grid index k (time k / rate); at an
        infinite one the record's number (time: the record's).
        """
        target = t - delay
        if math.isfinite(rate):
            k = max(0, math.floor(target * rate + _EPS))
            s = k / rate
        else:
            k, s = -1, target
        rec = None
        for r in self._records:
            if r.t <= s + _EPS:
                rec = r
            else:
                break
        if rec is None:
            if self._records[0].index != 0:
                raise ConfigError("t", f"the sample at {s:.6g} s is older than the kept "
                                  "history; read at the plant's current time")
            rec = self._records[0]
        if not math.isfinite(rate):
            return rec.index, rec.t, rec
        return k, s, rec

    def _noise(self, channel: int, key: int, std: Array | float, size: int) -> Array | float:
        """White Gaussian noise (size,) of sample ``key`` of ``channel`` (0.0 if std is 0)."""
        if isinstance(std, float | int):
            if std <= 0:
                return 0.0
        elif not np.any(std > 0):
            return 0.0
        rng = np.random.default_rng([self.seed, channel, key + 1])
        return np.asarray(rng.standard_normal(size) * std, dtype=float)

    def _cached(self, channel: int, key: int, rec: _Record) -> Any:
        """Return a channel's reading of sample ``key`` taken from ``rec``, or None."""
        return self._cache.get((channel, key, rec.index))

    def _keep(self, channel: int, key: int, rec: _Record, value: Any) -> None:
        """Keep a channel's reading of sample ``key`` from ``rec`` (the latest few)."""
        self._cache[(channel, key, rec.index)] = value
        if len(self._cache) > _CACHED:
            self._cache.popitem(last=False)

    # -------------------------------------------------------------- channels
    def _encoders(self, t: float) -> tuple[tuple[Array | None, ...], float]:
        """Per arm, the encoder readings (m_i,) [rad, m] (NaN: off; None: all off), time [s]."""
        spec = self.sensors.encoders
        if not any(any(m) for m in self._enc_on):
            return (None,) * len(self.system.arms), math.nan
        key, s, rec = self._sample(t, spec.delay, spec.rate)
        hit = self._cached(_ENCODERS, key, rec)
        if hit is None:
            q_all = np.concatenate(rec.state.arm_q)
            noisy = _quantise(q_all + spec.bias + self._noise(_ENCODERS, key, spec.noise,
                                                              q_all.size), spec.resolution)
            out: list[Array | None] = []
            start = 0
            for on in self._enc_on:
                vals = noisy[start:start + len(on)].copy()
                start += len(on)
                vals[~np.array(on, dtype=bool)] = np.nan
                out.append(vals if any(on) else None)
            hit = tuple(out)
            self._keep(_ENCODERS, key, rec, hit)
        return hit, s

    def _wrenches(self, t: float) -> tuple[tuple[Array | None, ...], float]:
        """Per grasp, the wrist F/T reading (d,) [N, N m] in its frame (None: none), time [s]."""
        spec, axes = self.sensors.force_torque, self._ft_axes
        if spec is None or axes is None or not any(self._ft_on):
            return (None,) * len(self.system.grasps), math.nan
        key, s, rec = self._sample(t, spec.delay, spec.rate)
        hit = self._cached(_WRENCHES, key, rec)
        if hit is None:
            bias, std, res = axes
            d = self.system.dim
            true = self._sensor_wrenches(rec)
            noise = np.broadcast_to(self._noise(_WRENCHES, key, std, std.size), std.shape)
            out: list[Array | None] = []
            for k, (w, on) in enumerate(zip(true, self._ft_on, strict=True)):
                out.append(_quantise(w + bias + noise[k * d:(k + 1) * d], res) if on else None)
            hit = tuple(out)
            self._keep(_WRENCHES, key, rec, hit)
        return hit, s

    def _sensor_wrenches(self, rec: _Record) -> tuple[Array, ...]:
        """Return the true wrist wrenches at a record, each in its sensor's frame (d,).

        ``M_sys nudot = W_s tau - b_sys + f_ext`` at the record's state, then the grasp
        wrenches ``L_i f_i`` [N, N m] about the grasp points, turned into the arms'
        grasp frames (module docstring).
        """
        system, st = self.system, rec.state
        tm = system.terms(st, self._data)
        sol = system.direct_dynamics(st, rec.tau, tm, rec.f_ext)
        out = []
        for k, g in enumerate(system.grasps):
            arm = system.arms[g.arm]
            rot = np.asarray(arm.grasp_placement(st.arm_q[g.arm],
                                                 self._data.arm_data[g.arm]).rotation)
            world = system.selections[k] @ sol.grasp_wrenches[k]
            out.append(wrench_to_sensor(world, rot))
        return tuple(out)

    def _torques(self, t: float) -> tuple[Array | None, ...]:
        """Per arm, the joint torque readings of its actuated joints (a_i,) [N m] or None."""
        spec = self.sensors.joint_torque
        arms = self.system.arms
        if spec is None:
            return (None,) * len(arms)
        key, _, rec = self._sample(t, spec.delay, spec.rate)
        hit = self._cached(_TORQUES, key, rec)
        if hit is None:
            noisy = _quantise(rec.tau + self._noise(_TORQUES, key, spec.noise, rec.tau.size),
                              spec.resolution)
            hit = tuple(noisy[sl].copy() if arm.n_actuated else None
                        for arm, sl in zip(arms, self._tau_slices, strict=True))
            self._keep(_TORQUES, key, rec, hit)
        return hit

    def _strains(self, t: float) -> tuple[Array | None, float]:
        """Return the gauges' readings (n_gauges,) [m/m] in their spec's order, and their time [s].

        (None, NaN) without gauges.
        """
        spec, rows = self.sensors.strain_gauges, self._strain_rows
        if spec is None or rows is None:
            return None, math.nan
        key, s, rec = self._sample(t, spec.delay, spec.rate)
        hit = self._cached(_STRAINS, key, rec)
        if hit is None:
            true = rows @ rec.state.q_e
            hit = _quantise(true + spec.bias + self._noise(_STRAINS, key, spec.noise, true.size),
                            spec.resolution)
            self._keep(_STRAINS, key, rec, hit)
        return hit, s

    def _oracle(self, t: float) -> SystemState:
        """Return the plant's state ``sensing.delay`` old, with ``sensing``'s noise."""
        sn = self.sensors.oracle
        key, _, rec = self._sample(t, sn.delay, math.inf)
        if not (sn.pose_noise > 0 or sn.twist_noise > 0 or sn.q_e_noise > 0
                or sn.qd_e_noise > 0):
            return rec.state
        hit = self._cached(_ORACLE, key, rec)
        if hit is None:
            hit = self._noisy_state(rec, key)
            self._keep(_ORACLE, key, rec, hit)
        return hit

    def _noisy_state(self, rec: _Record, key: int) -> SystemState:
        """Return a record's state with the oracle's noise, its joints re-solved on it.

        Pose noise: a world-axes twist retraction (planar: added to (x, y, theta)).
        """
        sn, system, st = self.sensors.oracle, self.system, rec.state
        d, n = system.dim, system.n_elastic
        stds = np.concatenate([np.full(d, sn.pose_noise), np.full(d, sn.twist_noise),
                               np.full(n, sn.q_e_noise), np.full(n, sn.qd_e_noise)])
        e = np.broadcast_to(self._noise(_ORACLE, key, stds, stds.size), stds.shape)
        pose = Pose.of(st.pose, d).retract(e[:d]).value()
        twist = st.twist + e[d:2 * d]
        q_e, qd_e = st.q_e + e[2 * d:2 * d + n], st.qd_e + e[2 * d + n:]
        try:
            return system.state_at(pose, twist, q_e if n else None, qd_e if n else None,
                                   warm_start=st.arm_q, data=self._data)
        except (UnreachableGraspError, SingularConfigurationError) as exc:
            raise SimulationDivergedError(
                f"the oracle state at t = {rec.t:.6g} s is out of the arms' reach: {exc}; "
                "lower plant.sensing.pose_noise", rec.t) from exc


def _quantise(x: Array, resolution: Array | float) -> Array:
    """Round ``x`` to multiples of ``resolution`` (a number, or one per entry; 0: unchanged)."""
    if isinstance(resolution, float | int):
        return x if resolution <= 0 else np.round(x / resolution) * resolution
    if np.all(resolution > 0):
        return np.asarray(np.round(x / resolution) * resolution, dtype=float)
    safe = np.where(resolution > 0, resolution, 1.0)
    return np.asarray(np.where(resolution > 0, np.round(x / safe) * safe, x), dtype=float)
