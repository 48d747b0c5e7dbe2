"""The flexible class's closed loop on a cell's sensors, linearised
(coopctl.sim.sensed_linear_loop), against the simulated loop it stands for.

paper_flexible runs on ``plant.sensors.set: cell``.  Its controller (observer gain,
noise figures) is designed on the data-sheet sensors; for the runs compared here
the simulated sensors are then made exact (no noise, no quantisation), so that a
run is deterministic and the difference to the linear loop is the plant's
nonlinearity alone.  (The controller itself cannot be built on exact sensors: the
observer needs a noise figure > 0.)
"""

from __future__ import annotations

import copy
from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

import coopctl
from coopctl.config.loop_builder import (
    ClosedLoopSetup,
    build_closed_loop,
    linearize_sensed_loop,
)
from coopctl.config.parsing import parse_config
from coopctl.config.plant_builder import plant_from_plant_config
from coopctl.control.measurement_model import measure_model
from coopctl.control.modal_projection import ModalProjection
from coopctl.sim.loop import close_loop
from coopctl.sim.sensed_linear_loop import SensedLinearLoop, delay_ticks
from coopctl.sim.sensors import EncoderSpec, SensorBank, SensorSet
from tests.conftest import CONFIGS, config_dict, shipped

#: The simulated sensors made exact (their delay given apart).
EXACT_SENSORS: dict[str, dict[str, float]] = {
    "encoders": {"noise": 0.0, "resolution": 0.0},
    "force_torque": {"force_noise": 0.0, "torque_noise": 0.0, "force_resolution": 0.0,
                     "torque_resolution": 0.0}}
#: The tick the runs are compared from: the observer's time-varying start has
#: switched to the steady gain by then (measured: its gain within 1e-6 of the steady
#: one at the correction of the sample of tick 113, made at tick 113 + D, D the
#: delay in ticks: 113, 114, 115 at 0, 1, 2 ms).
SNAPSHOT = 150
#: The ticks compared from SNAPSHOT on.
COMPARED = 300
#: The first mode's initial peak deflection [m] of the runs compared: 0.01 mm.  The
#: residual is second order, mostly the encoders' nonlinearity (joint angles of the
#: closed chain's pose; measured at 1 ms from 0.1 mm: the run's per-tick errors put
#: into the linear loop give the run to 4e-12 N m, the encoders' alone the residual,
#: the plant step's alone a fifth of it at the shoulder, the F/T's 1e-4 of it).  The
#: observer's 10 N, 0.5 N m floors on the F/T readings make the loop lean on the
#: encoders: the same encoder errors (1.3e-7 rad at most) left 0.004, 0.015, 0.008 N m
#: in the three torques with 2 N, 0.1 N m floors, 0.036, 0.087, 0.039 N m with these
#: (10 to 32 % of the joints' peaks); from 0.01 mm a hundredth of that.
EXCITATION = 1e-5


def _data(delay: float | None = None, mismatch: tuple[float, float] | None = None,
          count: int | None = None, deflection: float | None = None,
          duration: float = 2.0, exact: bool = False) -> dict[str, Any]:
    """paper_flexible's mapping with the sensors' delay [s] (encoders and F/T together),
    the plant's mass and stiffness scales, the controller's coordinate count, the
    initial excitation [m] and the sensors made exact, each when given."""
    data: dict[str, Any] = copy.deepcopy(config_dict("paper_flexible"))
    data["run"] = {"duration": duration}
    sensors: dict[str, Any] = copy.deepcopy(EXACT_SENSORS) if exact else \
        {"encoders": {}, "force_torque": {}}
    if delay is not None:
        sensors["encoders"]["delay"] = sensors["force_torque"]["delay"] = delay
    data["plant"]["sensors"] = {"set": "cell", **sensors}
    if mismatch is not None:
        data["plant"]["mismatch"] = {"mass_scale": mismatch[0], "stiffness_scale": mismatch[1]}
    if count is not None:
        data["controller"]["modes"]["count"] = count
    if deflection is not None:
        data["plant"]["initial"] = {"equilibrium": True,
                                    "excite": {"mode": 1, "deflection": deflection}}
    return data


def _run_setup(delay: float, deflection: float, duration: float) -> ClosedLoopSetup:
    """The shipped controller (data-sheet sensors) on a plant with exact sensors."""
    kw: dict[str, Any] = {"delay": delay, "deflection": deflection, "duration": duration}
    setup = build_closed_loop(parse_config(_data(**kw)), CONFIGS)
    exact = parse_config(_data(**kw, exact=True))
    return replace(setup, plant=plant_from_plant_config(setup.plant.system, exact.plant))


@cache
def _setup(delay: float | None = None, mismatch: tuple[float, float] | None = None,
           count: int | None = None) -> ClosedLoopSetup:
    """A setup only linearised (never run), built once."""
    return build_closed_loop(parse_config(_data(delay, mismatch, count)), CONFIGS)


def _snapshot(lin: SensedLinearLoop, setup: ClosedLoopSetup, states: list[Any],
              taus: list[np.ndarray]) -> np.ndarray:
    """The linear loop's state at the run's tick SNAPSHOT: the plant's deviation, the
    readings the sensors hold (exact, the plant's own readings of the recorded states
    and torques), and the controller's own registers (observer, rates, LQR)."""
    c = setup.controller
    assert isinstance(c, coopctl.FlexibleController)
    assert c.sensed is not None and c.sensed.observer is not None and c.sensing is not None
    obs, lay, p = c.sensed.observer, lin.layout, lin.plant
    k, dl, a, ny = SNAPSHOT, p.delay, c.system.n_actuated, p.C_y.shape[0]
    assert obs.P is None and obs.k == k - dl - 1   # on the steady gain, at the last sample

    spec = c.sensing

    def reading(j: int) -> np.ndarray:   # the sample of tick j, less the equilibrium's
        return measure_model(setup.plant.system, spec, states[j], taus[j - 1],
                             np.zeros(3)) - p.y_p

    x = np.zeros(lay.size)
    x[lay.plant] = p.deviation(setup.plant.state)
    for i in range(dl):
        x[lay.slot(lay.readings, i, ny)] = reading(k - 1 - i)
    x[lay.encoders] = reading(k - dl - 1)[list(lin.law.encoder_rows)]
    x[lay.rates] = c.sensed.rates.rate
    x[lay.estimate] = obs.z
    for i in range(dl + 1):
        x[lay.slot(lay.inputs, i, a)] = obs.inputs[k - 1 - i]
    x[lay.integral], x[lay.lqr] = c.z, c.u
    return x


@cache
def _compare(delay: float, deflection: float) -> dict[str, Any]:
    """Run SNAPSHOT + COMPARED ticks from ``deflection`` and the linear loop (plant step
    midpoint) from the run's state at tick SNAPSHOT; return the residuals and the run's
    peaks."""
    setup = _run_setup(delay, deflection, (SNAPSHOT + COMPARED) * 1e-3)   # 1 ms ticks
    lin = linearize_sensed_loop(setup, "midpoint")
    states: list[Any] = []
    taus: list[np.ndarray] = []
    step, snap = setup.plant.step, {}

    def record(tau: np.ndarray, dt: float) -> Any:
        states.append(setup.plant.state)
        taus.append(np.array(tau))
        return step(tau, dt)

    def on_tick(t: float) -> None:
        if round(t / setup.period) == SNAPSHOT:
            snap["x"] = _snapshot(lin, setup, states, taus)

    setup.plant.step = record  # type: ignore[method-assign]
    res = close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                     setup.period, on_tick=on_tick)
    assert res.complete and not any(res.active_torque_limits)   # no limit: linear
    tau, pose = (np.asarray(v)[SNAPSHOT:] for v in (res.tau, res.pose_error))
    energy = np.asarray(res.elastic_energy)[SNAPSHOT:]
    ref = replace(lin, x0=snap["x"]).response(len(tau))
    return {"delay": lin.plant.delay, "tau": np.abs(ref.tau - tau), "tau_peak": np.abs(tau).max(0),
            "pose": np.abs(ref.pose_error - pose).max(0), "pose_peak": np.abs(pose).max(0),
            "energy": np.abs(ref.elastic_energy - energy).max(), "energy_peak": energy.max()}


@pytest.mark.parametrize("delay", [0.0, 1e-3, 2e-3])
def test_sensed_linear_loop_follows_the_simulated_loop(delay: float) -> None:
    """The shipped controller, its observer started as it is (time-varying, on the steady
    gain from tick 114 + D), on exact sensors D ticks late, 0.01 mm of the first mode:
    from the run's whole state at tick 150 (the plant's, the readings in the sensors,
    the observer's estimate and stored torques, the rates, the integral and the LQR's
    increment), the linear loop (plant step midpoint) gives the run's torques of the
    first D ticks to round-off (1e-9 N m; measured 5e-15 and 7e-14: the law and its
    registers are sense's), then the next 300 ticks' torques to 6 % of each joint's
    peak (measured 1.0 to 1.1, 1.1 to 1.2, 2.9 to 3.2 % at the shoulder, elbow and
    wrist over the delays; the wrist's peak is small, 0.012 N m: 6 % keeps a margin of
    almost 2 over 3.2, as 3 % did over the 1.5 % of the 2 N, 0.1 N m floors), the pose
    error to 0.1 % of its peak per component (measured at most 0.046 %, at 0 ms; 0.012
    to 0.014 % at 1 and 2 ms) and the vibration energy to 0.25 % of its peak (measured
    0.072 to 0.100 %).  The residual is the plant's and the sensors' nonlinearity
    (EXCITATION): it is second order in the excitation (next test)."""
    out = _compare(delay, EXCITATION)
    assert out["delay"] == round(delay / 1e-3)
    if out["delay"]:
        assert out["tau"][:out["delay"]].max() < 1e-9
    assert np.all(out["tau"].max(0) < 0.06 * out["tau_peak"])
    assert np.all(out["pose"] < 0.001 * out["pose_peak"])
    assert out["energy"] < 0.0025 * out["energy_peak"]


def test_the_residual_is_second_order_in_the_excitation() -> None:
    """At 1 ms, a ten times larger excitation (0.1 mm) leaves a hundred times larger
    residual in the torques (the 0.01 mm one measured 1.0007e-2 of it) against ten
    times larger torques (measured 0.1001): the linear loop is the run's linearisation,
    nothing of first order is amiss.  Asserted: between 0.005 and 0.02 (a first-order
    error would give 0.1), the torques' ratio to 1 %."""
    big, small = _compare(1e-3, 10 * EXCITATION), _compare(1e-3, EXCITATION)
    ratio = small["tau"].max() / big["tau"].max()
    assert 0.005 < ratio < 0.02
    assert small["tau_peak"].max() == pytest.approx(0.1 * big["tau_peak"].max(), rel=0.01)


def test_steady_start_from_x0_follows_the_run_without_delay() -> None:
    """No delay, the run's observer put on the steady gain from the start
    (StateObserver.P = None): the linear loop from its own x0 (zero estimate, the first
    rate zero) follows the run from tick 0 for 300 ticks: torques to 0.05 % of their
    peak (measured 0.017 %, the peak 9.50 N m at the wrist: the zero estimate on the
    steady gain kicks hard, the energy to 8.6 times its start), pose error to 0.3 % of
    its peak per component (measured 0.068, 0.077, 0.104 %), energy to 1 % of its start
    (measured 0.37 %): margins of about 3, as before.  From 0.01 mm (EXCITATION): the
    kick is linear in it, and from 0.1 mm its steps of up to 14.9 N m a tick at the
    wrist would meet the wrist's 10 N m rate limit (measured: active on ticks 2 to 11)."""
    setup = _run_setup(0.0, EXCITATION, 0.3)
    c = setup.controller
    assert isinstance(c, coopctl.FlexibleController)
    assert c.sensed is not None and c.sensed.observer is not None
    c.sensed.observer.P = None
    lin = linearize_sensed_loop(setup, "midpoint")
    res = close_loop(setup.plant, c, setup.reference, setup.duration, setup.period)
    assert res.complete and not any(res.active_torque_limits)
    tau, pose, energy = (np.asarray(v) for v in (res.tau, res.pose_error, res.elastic_energy))
    ref = lin.response(len(tau))
    assert ref.elastic_energy[0] == pytest.approx(energy[0], rel=1e-9)
    assert np.abs(ref.tau - tau).max() < 0.0005 * np.abs(tau).max()
    assert np.all(np.abs(ref.pose_error - pose).max(0) < 0.003 * np.abs(pose).max(0))
    assert np.abs(ref.elastic_energy - energy).max() < 0.01 * energy[0]


@pytest.mark.parametrize(("plant_step", "delay", "mismatch", "radius"), [
    ("exact", 0.0, None, 0.9995718),
    ("exact", 1e-3, None, 0.9995720),
    ("exact", 2e-3, None, 0.9995723),
    ("exact", 5e-3, None, 0.9995731),
    ("exact", 1e-3, (1.05, 0.95), 0.9995722),
    ("exact", 1e-3, (0.95, 1.05), 0.9995719),
    ("midpoint", 0.0, None, 0.9998353),
    ("midpoint", 1e-3, None, 0.9999231),
    ("midpoint", 2e-3, None, 0.9998353),
    ("midpoint", 5e-3, None, 0.9999097),
    ("midpoint", 1e-3, (1.05, 0.95), 0.9999190),
    ("midpoint", 1e-3, (0.95, 1.05), 0.9999268),
])
def test_the_sensed_loop_is_stable(plant_step: str, delay: float,
                                   mismatch: tuple[float, float] | None, radius: float) -> None:
    """The shipped paper_flexible (controller on its data-sheet sensors) with the sensors
    0, 1, 2, 5 ms late and, at 1 ms, +-5 % mass and stiffness mismatch: the spectral
    radius is below 1 on the physical plant (exact step) in every case; its largest
    pole is the pose integral's (0 Hz, 0.999572 to 0.999573), the next a 0.2 Hz pair
    (0.99942 to 0.99946; both move with controller.lqr.integral_weight) or, at -5 %
    mass and +5 % stiffness, the plant's 301.5 Hz mode (there at 309 Hz).  On the
    simulator's own midpoint step it is below 1 too, 5 ms included with the shipped
    joint kd of 20 (with kd 100 the 5 ms loop grew there, 1.0006738: the plant's
    301.5 Hz mode, which that step samples at 241.1 Hz); its largest poles there are
    the plant's kHz modes, which that step maps to 478-487 Hz, barely damped (at 1 ms
    the 4.99 kHz mode at 479.7 Hz).  Each radius to 1e-6 (the measured figure's 7
    digits)."""
    lin = linearize_sensed_loop(_setup(delay, mismatch), plant_step)
    assert lin.spectral_radius == pytest.approx(radius, abs=1e-6)
    assert lin.spectral_radius < 1.0


def _decay_time(energy: np.ndarray, period: float) -> float:
    """The time [s] from which the energy stays below 1 % of its start."""
    return float((np.flatnonzero(energy >= 0.01 * energy[0])[-1] + 1) * period)


@pytest.mark.parametrize(("count", "radius", "decay", "decay_estimated"), [
    (3, 0.9995722, 1.294, 1.222),
    (4, 0.9995722, 1.111, 0.402),
    (5, 0.9995722, 1.088, 0.402),
    (6, 0.9995722, 1.091, 0.412),
    (7, 0.9995722, 1.091, 0.412),
    (8, 0.9995721, 1.091, 0.422),
])
def test_controller_coordinates(count: int, radius: float, decay: float,
                                decay_estimated: float) -> None:
    """3 to 8 Craig-Bampton coordinates in the controller (exact plant step), from the
    config's 5 mm excitation: the spectral radius (to 1e-6; the largest pole the pose
    integral's at every count) and the time the vibration energy takes to stay under
    1 % of its start (to 10 ms; 1 ms ticks), from x0 (a zero estimate on the steady
    gain: its first ticks ask kN m of the wrist and pump the energy above its start)
    and from the plant's initial state projected on the controller's modes as the
    estimate (a start like a run's, whose time-varying gain corrects the estimate
    within a few ticks: the 4-coordinate run, limits and all, takes 0.436 s over 1 s,
    measured).  Joint gains as shipped (kp 2000, kd 20)."""
    setup = _setup(count=count)
    lin = linearize_sensed_loop(setup, "exact")
    assert lin.spectral_radius == pytest.approx(radius, abs=1e-6)
    assert lin.spectral_radius < 1.0
    assert _decay_time(lin.response(3000).elastic_energy, setup.period) == \
        pytest.approx(decay, abs=0.01)
    csys, psys = setup.controller.system, setup.plant.system
    t_q = ModalProjection(csys, psys).T
    d = csys.dim
    z = np.zeros(lin.layout.estimate.stop - lin.layout.estimate.start)
    nxc = 2 * (d + csys.n_elastic)
    z[:nxc] = sla.block_diag(np.eye(d), t_q, np.eye(d), t_q) @ lin.plant.x0
    z[d:d + csys.n_elastic] += t_q @ lin.plant.q_static \
        - setup.controller.design_point.q_static  # type: ignore[attr-defined]
    energy = lin.starting_with(z).response(3000).elastic_energy
    assert _decay_time(energy, setup.period) == pytest.approx(decay_estimated, abs=0.01)
    # linearize_sensed_loop(start="plant") starts from this estimate (exactly: the same
    # arithmetic).
    np.testing.assert_array_equal(linearize_sensed_loop(setup, "exact", start="plant").x0,
                                  lin.starting_with(z).x0)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 0.01))
def test_delay_ticks_is_the_age_of_the_sensors_reading(delay: float) -> None:
    """For any delay, the sensors sampled every 1 ms tick give at tick 20 the sample
    delay_ticks(delay) ticks old (exactly, a whole number of ticks)."""
    system = shipped("paper_flexible")
    bank = SensorBank(system, SensorSet(encoders=EncoderSpec(delay=delay, rate=1e3),
                                        force_torque=None))
    state, zero = system.nominal_state, np.zeros(system.dim + system.n_elastic)
    for k in range(21):
        bank.record(k * 1e-3, state, np.zeros(system.n_actuated), zero)
    assert bank.read(20e-3).joint_time == pytest.approx((20 - delay_ticks(delay, 1e-3)) * 1e-3,
                                                        abs=1e-12)


@pytest.mark.parametrize(("count", "radius"), [
    (3, 0.9999230), (4, 0.9999231), (5, 0.9999231), (6, 0.9999231), (7, 0.9999232),
    (8, 0.9999232)])
def test_controller_coordinates_on_the_midpoint_step(count: int, radius: float) -> None:
    """The same on the simulator's midpoint step, 1 ms late: stable at every count, its
    largest pole the plant's 4.99 kHz mode, which that step samples at 479.7 Hz (to
    1e-6, the measured figure's 7 digits)."""
    lin = linearize_sensed_loop(_setup(count=count), "midpoint")
    assert lin.spectral_radius == pytest.approx(radius, abs=1e-6)
    assert lin.spectral_radius < 1.0


def test_sensed_linear_loop_input_errors() -> None:
    """The oracle set, a reference that is not a hold, sensors not sampled every tick, an
    unknown plant step and a controller of another class are refused, each naming the
    field; so is a response of no tick."""
    data = _data()
    oracle = copy.deepcopy(data)
    oracle["plant"]["sensors"] = {"set": "oracle"}
    with pytest.raises(coopctl.ConfigError, match=r"plant\.sensors\.set"):
        linearize_sensed_loop(build_closed_loop(parse_config(oracle), CONFIGS))
    periodic = {**copy.deepcopy(data), "reference": {"type": "periodic", "frequency": 0.5,
                                                     "amplitude": [0.001, 0, 0]}}
    with pytest.raises(coopctl.ConfigError, match=r"reference\.type"):
        linearize_sensed_loop(build_closed_loop(parse_config(periodic), CONFIGS))
    slow = copy.deepcopy(data)
    slow["plant"]["sensors"]["encoders"]["rate"] = 500.0
    slow["plant"]["sensors"]["force_torque"]["rate"] = 500.0
    with pytest.raises(coopctl.ConfigError, match=r"plant\.sensors\.encoders\.rate"):
        linearize_sensed_loop(build_closed_loop(parse_config(slow), CONFIGS))
    with pytest.raises(coopctl.ConfigError, match="plant_step"):
        linearize_sensed_loop(_setup(), "euler")
    rigid = build_closed_loop(parse_config(config_dict("paper_rigid")), CONFIGS)
    with pytest.raises(coopctl.ModelError, match="flexible class"):
        linearize_sensed_loop(rigid)
    with pytest.raises(coopctl.ConfigError, match="ticks"):
        linearize_sensed_loop(_setup()).response(0)
