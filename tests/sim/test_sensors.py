"""The simulated cell's sensors (issue 16): coopctl.sim.sensors.SensorBank.

The wrist force/torque readings are checked against the direct dynamic model and,
independently, against the rigid object's Newton-Euler equations; the encoders
against the state; the strain gauges against the plant's modal strain ``S q_e``;
sampling, delay, noise, bias, quantisation, masks and seeding against their
definitions.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import coopctl
from coopctl.control.readings import Readings, wrench_to_sensor, wrench_to_world
from coopctl.sim.sensors import (
    ORACLE,
    EncoderSpec,
    ForceTorqueSpec,
    JointTorqueSpec,
    SensorBank,
    SensorSet,
    StrainGaugeSpec,
    cell_sensors,
    oracle_sensors,
)
from coopctl.sim.signals import Sensing
from tests.conftest import random_state, shipped

#: Perfect channels: no noise, bias or quantisation, no delay, 1 kHz.
PERFECT_ENC = EncoderSpec(resolution=0.0, noise=0.0, bias=0.0, delay=0.0, rate=1e3)
PERFECT_FT = ForceTorqueSpec(force_noise=0.0, torque_noise=0.0, force_resolution=0.0,
                             torque_resolution=0.0, bias=0.0, delay=0.0, rate=1e3)
PERFECT = SensorSet(encoders=PERFECT_ENC, force_torque=PERFECT_FT)


def _zero_wrench(system: coopctl.CooperativeSystem) -> np.ndarray:
    return np.zeros(system.dim + system.n_elastic)


def _bank_at(system: coopctl.CooperativeSystem, sensors: SensorSet, state: coopctl.SystemState,
             tau: np.ndarray, f_ext: np.ndarray | None = None, seed: int = 0) -> SensorBank:
    bank = SensorBank(system, sensors, seed)
    bank.record(0.0, state, tau, _zero_wrench(system) if f_ext is None else f_ext)
    return bank


def _moving(name: str, seed: int = 3) -> tuple[coopctl.CooperativeSystem, coopctl.SystemState,
                                              np.ndarray]:
    """A shipped system, a random moving state and random torques [N m]."""
    system = shipped(name)
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    tau = 20.0 * rng.normal(size=system.n_actuated)
    return system, state, tau


def _world(system: coopctl.CooperativeSystem, state: coopctl.SystemState,
           readings: Readings) -> list[np.ndarray]:
    """The wrist readings turned back to world axes with the arms' grasp frames."""
    out = []
    for k, g in enumerate(system.grasps):
        rot = system.arms[g.arm].grasp_placement(state.arm_q[g.arm]).rotation
        out.append(wrench_to_world(readings.wrist_wrenches[k], rot))
    return out


# --------------------------------------------------------------- the true values
@pytest.mark.parametrize("name", ["paper_rigid", "paper_flexible"])
def test_perfect_wrist_readings_are_the_direct_dynamics_grasp_wrenches(name: str) -> None:
    """Rotated back to world axes, a perfect F/T reads ``L_i f_i`` of direct_dynamics;
    the encoders read the state's joints exactly."""
    system, state, tau = _moving(name)
    readings = _bank_at(system, PERFECT, state, tau).read(0.0)
    ref = system.direct_dynamics(state, tau).grasp_wrenches
    for k, world in enumerate(_world(system, state, readings)):
        expected = system.selections[k] @ ref[k]
        # Same arithmetic in another workspace, then a rotation there and back: measured
        # 2.9e-16 (paper_rigid) and 2.5e-16 (paper_flexible) relative; 1e-12 leaves
        # round-off room only.
        assert np.abs(world - expected).max() <= 1e-12 * np.abs(expected).max()
    for got, q in zip(readings.joint_positions, state.arm_q, strict=True):
        assert got is not None
        np.testing.assert_array_equal(got, q)
    assert readings.joint_time == 0.0 and readings.wrench_time == 0.0
    assert not readings.is_oracle


def test_rigid_wrist_wrenches_balance_newton_euler() -> None:
    """Independent check: on paper_rigid's rigid bar (2 kg, I_zz 0.06 kg m^2 about its centre,
    the centre at R_p's origin) the world wrenches from the F/T readings, moved to the origin,
    plus gravity and a push, equal m a and I alpha, the acceleration from the closed chain."""
    system, state, tau = _moving("paper_rigid", seed=11)
    push = np.array([7.0, -3.0, 1.5])
    readings = _bank_at(system, PERFECT, state, tau, push).read(0.0)
    tm = system.terms(state)
    acc = np.linalg.solve(tm.M_sys, tm.W_s @ tau - tm.b_sys + push)
    mass, inertia, g = 2.0, 0.06, np.array([0.0, -9.81])
    force = mass * g + push[:2]
    moment = push[2]
    for k, world in enumerate(_world(system, state, readings)):
        arm = system.arms[system.grasps[k].arm]
        r = np.asarray(arm.grasp_placement(state.arm_q[system.grasps[k].arm]).translation
                       - state.position)
        force = force + world[:2]
        moment += world[2] + r[0] * world[1] - r[1] * world[0]
    scale = max(np.abs(mass * acc[:2]).max(), np.abs(force).max(), mass * 9.81)
    # Measured 1.5e-15 (force, relative to m g) and 1.5e-14 N m (moment, against 1 N m):
    # round-off of one solve.  Leaving the push out of the bank's wrenches is 6.8 N off.
    assert np.abs(mass * acc[:2] - force).max() <= 1e-9 * scale
    assert abs(inertia * acc[2] - moment) <= 1e-9 * max(abs(moment), abs(inertia * acc[2]), 1.0)
    assert np.linalg.norm(state.twist) > 0.1   # a moving state: velocity terms matter


def test_wrench_frames_round_trip() -> None:
    """wrench_to_world undoes wrench_to_sensor, planar (about z) and spatial."""
    rng = np.random.default_rng(0)
    w3, w6 = rng.normal(size=3), rng.normal(size=6)
    rz = np.array([[math.cos(0.7), -math.sin(0.7), 0.0], [math.sin(0.7), math.cos(0.7), 0.0],
                   [0.0, 0.0, 1.0]])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    # A rotation and its transpose: round-off, 1e-15 measured.
    np.testing.assert_allclose(wrench_to_world(wrench_to_sensor(w3, rz), rz), w3, atol=1e-14)
    np.testing.assert_allclose(wrench_to_world(wrench_to_sensor(w6, q), q), w6, atol=1e-14)
    # Planar: the force turns by -0.7 rad, the moment stays.
    f = wrench_to_sensor(np.array([1.0, 0.0, 2.0]), rz)
    np.testing.assert_allclose(f, [math.cos(0.7), -math.sin(0.7), 2.0], atol=1e-15)


# ------------------------------------------------------------ delay and sampling
def _sequence(system: coopctl.CooperativeSystem, n: int, dt: float = 1e-3
              ) -> list[coopctl.SystemState]:
    """n distinct states, the object sliding 1 mm per step along x."""
    base = np.asarray(system.nominal_pose, dtype=float)
    return [system.state_at(base + np.array([1e-3 * k, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
            for k in range(n)]


def test_delay_and_rate_pick_the_grid_sample() -> None:
    """Encoders 2 ms late at 500 Hz, F/T 3 ms at 250 Hz, joint torques at 1 kHz without delay:
    a reading at t is the sample at the latest grid point <= t - delay (t = 0 before it)."""
    system = shipped("paper_rigid")
    states = _sequence(system, 30)
    sensors = SensorSet(
        encoders=EncoderSpec(resolution=0.0, delay=2e-3, rate=500.0),
        force_torque=ForceTorqueSpec(force_noise=0.0, torque_noise=0.0, force_resolution=0.0,
                                     torque_resolution=0.0, delay=3e-3, rate=250.0),
        joint_torque=JointTorqueSpec(noise=0.0, resolution=0.0, delay=0.0, rate=1e3))
    bank = SensorBank(system, sensors)
    perfect = SensorBank(system, PERFECT)
    taus = [np.full(system.n_actuated, float(k)) for k in range(len(states))]
    truths = []
    for k, (s, tau) in enumerate(zip(states, taus, strict=True)):
        t = 1e-3 * k
        bank.record(t, s, tau, _zero_wrench(system))
        perfect.record(t, s, tau, _zero_wrench(system))
        truths.append(perfect.read(t).wrist_wrenches)
        r = bank.read(t)
        ke = max(0, math.floor(round((t - 2e-3) * 500.0, 9))) * 2    # the step of the sample
        kw = max(0, math.floor(round((t - 3e-3) * 250.0, 9))) * 4
        assert r.joint_time == pytest.approx(1e-3 * ke, abs=1e-15)
        assert r.wrench_time == pytest.approx(1e-3 * kw, abs=1e-15)
        for got, q in zip(r.joint_positions, states[ke].arm_q, strict=True):
            np.testing.assert_array_equal(got, q)
        for got, want in zip(r.wrist_wrenches, truths[kw], strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.concatenate(r.joint_torques), taus[k])
    # At t = 29 ms: encoders at 26 ms (<= 27 ms), F/T at 24 ms (<= 26 ms).
    assert (r.joint_time, r.wrench_time) == (pytest.approx(0.026), pytest.approx(0.024))


def test_default_cell_sensors_are_the_data_sheet_figures() -> None:
    """cell_sensors: 20-bit encoders on every joint, an ATI Delta SI-330-30 at every grasp,
    no joint torque sensors, 1 ms late at 1 kHz (figures of the module docstring)."""
    system = shipped("paper_flexible")
    cs = cell_sensors(system)
    assert cs.kind == "cell" and cs.joint_torque is None
    assert cs.encoders == EncoderSpec(2 * math.pi / 2**20, 0.0, 0.0, 1e-3, 1e3)
    assert cs.force_torque == ForceTorqueSpec(0.044, 0.00264, 1 / 16, 0.00375, 0.0, 1e-3, 1e3)
    assert cs.encoder_mask == ((True,) * 3, (True,) * 3)   # arm 2's passive joints too
    assert cs.ft_grasps == (True, True)
    assert cs == SensorSet(encoder_mask=cs.encoder_mask, ft_grasps=cs.ft_grasps)


# ------------------------------------------------------- noise, bias, quantisation
def _constant_run(sensors: SensorSet, n: int, seed: int = 5
                  ) -> tuple[coopctl.CooperativeSystem, coopctl.SystemState, list]:
    """n readings at 1 kHz of one moving state of paper_rigid, recorded every 1 ms."""
    system, state, tau = _moving("paper_rigid")
    bank = SensorBank(system, sensors, seed)
    out = []
    for k in range(n):
        bank.record(1e-3 * k, state, tau, _zero_wrench(system))
        out.append(bank.read(1e-3 * k))
    return system, state, out


def test_noise_statistics() -> None:
    """White noise of the configured standard deviation on every channel: over 2000
    samples each component's standard deviation is within 10 % and its mean within
    5 standard errors of the truth."""
    sensors = SensorSet(
        encoders=EncoderSpec(resolution=0.0, noise=1e-4, delay=0.0),
        force_torque=ForceTorqueSpec(force_noise=0.5, torque_noise=0.02, force_resolution=0.0,
                                     torque_resolution=0.0, delay=0.0),
        joint_torque=JointTorqueSpec(noise=0.3, resolution=0.0, delay=0.0))
    n = 2000
    system, state, out = _constant_run(sensors, n)
    truth = _bank_at(system, PERFECT, state, _moving("paper_rigid")[2]).read(0.0)
    q = np.array([np.concatenate(r.joint_positions) for r in out]) - np.concatenate(state.arm_q)
    w = np.array([np.concatenate(r.wrist_wrenches) for r in out]) - np.concatenate(
        truth.wrist_wrenches)
    tq = np.array([np.concatenate(r.joint_torques) for r in out]) - _moving("paper_rigid")[2]
    for err, std in ((q, np.full(6, 1e-4)), (w, np.tile([0.5, 0.5, 0.02], 2)),
                     (tq, np.full(6, 0.3))):
        # The standard deviation's estimate has a relative standard error 1/sqrt(2n) =
        # 1.6 %: 10 % is six of them (measured: at most 3.4 % off, means within 2.0
        # standard errors).
        np.testing.assert_allclose(err.std(axis=0), std, rtol=0.10)
        assert np.all(np.abs(err.mean(axis=0)) <= 5 * std / math.sqrt(n))
    # Independent samples: the lag-one correlation is about 1/sqrt(n) = 0.022 (measured
    # -0.002).
    assert abs(np.corrcoef(q[1:, 0], q[:-1, 0])[0, 1]) < 0.1


def test_bias_is_added_exactly() -> None:
    """A bias is an exact offset: encoders per joint, the F/T per component (planar)."""
    system, state, tau = _moving("paper_rigid")
    biased = SensorSet(
        encoders=EncoderSpec(resolution=0.0, bias=0.01, delay=0.0),
        force_torque=ForceTorqueSpec(force_noise=0.0, torque_noise=0.0, force_resolution=0.0,
                                     torque_resolution=0.0, bias=(1.0, -2.0, 0.5), delay=0.0))
    r = _bank_at(system, biased, state, tau).read(0.0)
    ref = _bank_at(system, PERFECT, state, tau).read(0.0)
    for got, q in zip(r.joint_positions, state.arm_q, strict=True):
        np.testing.assert_array_equal(got, q + 0.01)
    for got, want in zip(r.wrist_wrenches, ref.wrist_wrenches, strict=True):
        np.testing.assert_array_equal(got, want + np.array([1.0, -2.0, 0.5]))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_readings_are_multiples_of_the_resolution(seed: int) -> None:
    """Default cell sensors: every reading is a whole number of counts, and without noise
    within half a count of the truth."""
    system = shipped("paper_rigid")
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    tau = 20.0 * rng.normal(size=system.n_actuated)
    cs = cell_sensors(system)
    r = _bank_at(system, cs, state, tau, seed=seed).read(0.0)
    res_w = np.array([1 / 16, 1 / 16, 0.00375])
    q = np.concatenate(r.joint_positions) / cs.encoders.resolution
    w = np.concatenate(r.wrist_wrenches) / np.tile(res_w, 2)
    # Counts up to 4e5 (joints) and 1e3 (F/T): the division's round-off is below 1e-10 of
    # a count, so 1e-6 tells a whole count from a fraction.
    assert np.abs(q - np.round(q)).max() < 1e-6 and np.abs(w - np.round(w)).max() < 1e-6
    quiet = SensorSet(encoder_mask=cs.encoder_mask,
                      force_torque=ForceTorqueSpec(force_noise=0.0, torque_noise=0.0))
    rq = _bank_at(system, quiet, state, tau).read(0.0)
    truth = _bank_at(system, PERFECT, state, tau).read(0.0)
    err_q = np.concatenate(rq.joint_positions) - np.concatenate(state.arm_q)
    err_w = np.concatenate(rq.wrist_wrenches) - np.concatenate(truth.wrist_wrenches)
    assert np.all(np.abs(err_q) <= 0.5 * cs.encoders.resolution * (1 + 1e-9))
    assert np.all(np.abs(err_w) <= 0.5 * np.tile(res_w, 2) * (1 + 1e-9))


# --------------------------------------------------------------- masks and seeds
def test_switched_off_channels() -> None:
    """Joints off read NaN, an arm with every joint off None; a grasp without an F/T None;
    no F/T at all: None everywhere and a NaN time; a passive arm has no joint torques."""
    system, state, tau = _moving("paper_flexible")
    sensors = SensorSet(encoder_mask=((True, False, True), (False, False, False)),
                        ft_grasps=(False, True), joint_torque=JointTorqueSpec())
    r = _bank_at(system, sensors, state, tau).read(0.0)
    q1 = r.joint_positions[0]
    assert q1 is not None and np.isnan(q1[1]) and np.all(np.isfinite(q1[[0, 2]]))
    assert r.joint_positions[1] is None
    assert r.wrist_wrenches[0] is None and r.wrist_wrenches[1] is not None
    assert r.joint_torques[0] is not None and r.joint_torques[0].shape == (3,)
    assert r.joint_torques[1] is None                      # arm 2 is passive
    none = SensorSet(encoder_mask=((False,) * 3, (False,) * 3), force_torque=None)
    r0 = _bank_at(system, none, state, tau).read(0.0)
    assert r0.joint_positions == (None, None) and r0.wrist_wrenches == (None, None)
    assert math.isnan(r0.joint_time) and math.isnan(r0.wrench_time)
    assert r0.joint_torques == (None, None)


def test_equal_seeds_give_identical_readings_whenever_read() -> None:
    """The noise of a sample depends on the seed and the sample, not on when it is read:
    reading every step or only every fifth gives the same values; another seed others."""
    sensors = cell_sensors(shipped("paper_rigid"))
    _, _, every = _constant_run(sensors, 20, seed=9)
    _, _, again = _constant_run(sensors, 20, seed=9)
    _, _, other = _constant_run(sensors, 20, seed=10)
    for a, b in zip(every, again, strict=True):
        for x, y in zip(a.joint_positions + a.wrist_wrenches,
                        b.joint_positions + b.wrist_wrenches, strict=True):
            np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for a, b in zip(every, other, strict=True)
               for x, y in zip(a.wrist_wrenches, b.wrist_wrenches, strict=True))
    system, state, tau = _moving("paper_rigid")
    sparse = SensorBank(system, sensors, 9)
    for k in range(20):
        sparse.record(1e-3 * k, state, tau, _zero_wrench(system))
        if k % 5 == 4:
            r = sparse.read(1e-3 * k)
            for x, y in zip(r.wrist_wrenches, every[k].wrist_wrenches, strict=True):
                np.testing.assert_array_equal(x, y)
            # A sample read twice reads the same.
            np.testing.assert_array_equal(sparse.read(1e-3 * k).wrist_wrenches[0],
                                          r.wrist_wrenches[0])


# ------------------------------------------------------------------------ oracle
def test_oracle_gives_the_delayed_state() -> None:
    """ORACLE gives the recorded state itself; with a 2 ms delay the state 2 ms old, and
    perfect encoders as late; with pose noise a noisy state, the same for equal seeds."""
    system = shipped("paper_rigid")
    states = _sequence(system, 6)
    tau = np.zeros(system.n_actuated)
    banks = [SensorBank(system, ORACLE), SensorBank(system, oracle_sensors(Sensing(delay=2e-3))),
             SensorBank(system, oracle_sensors(Sensing(pose_noise=1e-3)), 4),
             SensorBank(system, oracle_sensors(Sensing(pose_noise=1e-3)), 4)]
    for k, s in enumerate(states):
        for b in banks:
            b.record(1e-3 * k, s, tau, _zero_wrench(system))
    now, late, noisy, noisy2 = (b.read(5e-3) for b in banks)
    assert now.oracle is states[5] and now.is_oracle
    assert late.oracle is states[3] and late.joint_time == pytest.approx(3e-3)
    np.testing.assert_array_equal(late.joint_positions[0], states[3].arm_q[0])
    assert noisy.oracle is not None and noisy2.oracle is not None
    err = np.asarray(noisy.oracle.placement.minus(states[5].placement))
    assert 0 < np.abs(err).max() < 5e-3                      # 1 mm noise: a 5 sigma bound
    np.testing.assert_array_equal(noisy.oracle.pose, noisy2.oracle.pose)
    # Its joints close the chain on the noisy pose.
    for k, g in enumerate(system.grasps):
        pl = system.arms[g.arm].grasp_placement(noisy.oracle.arm_q[g.arm])
        assert np.linalg.norm(pl.translation - noisy.oracle.position
                              - noisy.oracle.rotation @ g.position) < 1e-9, k


# ------------------------------------------------------------------ bad settings
@pytest.mark.parametrize(("make", "field"), [
    (lambda: EncoderSpec(noise=-1.0), "plant.sensors.encoders.noise"),
    (lambda: EncoderSpec(resolution=math.nan), "plant.sensors.encoders.resolution"),
    (lambda: EncoderSpec(rate=0.0), "plant.sensors.encoders.rate"),
    (lambda: EncoderSpec(delay=-1e-3), "plant.sensors.encoders.delay"),
    (lambda: ForceTorqueSpec(bias=(1.0, 2.0)), "plant.sensors.force_torque.bias"),
    (lambda: ForceTorqueSpec(bias=math.inf), "plant.sensors.force_torque.bias"),
    (lambda: ForceTorqueSpec(torque_noise=-0.1), "plant.sensors.force_torque.torque_noise"),
    (lambda: JointTorqueSpec(rate=-1.0), "plant.sensors.joint_torque.rate"),
    (lambda: StrainGaugeSpec(()), "plant.sensors.strain_gauges.nodes"),
    (lambda: StrainGaugeSpec((3, 3)), "plant.sensors.strain_gauges.nodes"),
    (lambda: StrainGaugeSpec((3,), noise=-1e-6), "plant.sensors.strain_gauges.noise"),
    (lambda: StrainGaugeSpec((3,), rate=0.0), "plant.sensors.strain_gauges.rate"),
    (lambda: SensorBank(shipped("paper_rigid"), SensorSet(strain_gauges=StrainGaugeSpec((1,)))),
     "plant.sensors.strain_gauges.nodes"),
    (lambda: SensorBank(shipped("paper_flexible"),
                        SensorSet(strain_gauges=StrainGaugeSpec((41,)))),
     "plant.sensors.strain_gauges.nodes"),
    (lambda: SensorSet(kind="oracle", strain_gauges=StrainGaugeSpec((1,))),
     "plant.sensors.strain_gauges"),
    (lambda: SensorSet(kind="perfect"), "plant.sensors.set"),  # type: ignore[arg-type]
    (lambda: SensorSet(oracle=Sensing(delay=2e-3)), "plant.sensing"),
    (lambda: SensorBank(shipped("paper_rigid"), SensorSet(encoder_mask=((True,) * 3,))),
     "plant.sensors.encoders.off"),
    (lambda: SensorBank(shipped("paper_rigid"), SensorSet(ft_grasps=(True,))),
     "plant.sensors.force_torque.grasps"),
    (lambda: SensorBank(shipped("paper_rigid"),
                        SensorSet(force_torque=ForceTorqueSpec(bias=(0.0,) * 6))),
     "plant.sensors.force_torque.bias"),
])
def test_bad_settings_name_their_field(make: Callable[[], object], field: str) -> None:
    """Every bad figure or mask is a ConfigError naming its config field."""
    with pytest.raises(coopctl.ConfigError) as info:
        make()
    assert info.value.field == field


def test_record_checks_its_inputs() -> None:
    """record refuses a wrong shape or a time going back; read needs a record first."""
    system, state, tau = _moving("paper_rigid")
    bank = SensorBank(system, cell_sensors(system))
    with pytest.raises(coopctl.ConfigError, match="nothing recorded"):
        bank.read(0.0)
    with pytest.raises(coopctl.ConfigError) as info:
        bank.record(0.0, state, tau[:-1], _zero_wrench(system))
    assert info.value.field == "tau"
    bank.record(1e-3, state, tau, _zero_wrench(system))
    with pytest.raises(coopctl.ConfigError) as info:
        bank.record(0.0, state, tau, _zero_wrench(system))
    assert info.value.field == "t"


# ------------------------------------------------------------------ strain gauges
GAUGES = (5, 20, 35)


def _vibrating(n: int) -> tuple[coopctl.CooperativeSystem, list[coopctl.SystemState]]:
    """paper_flexible's plant (22 modes) at n states whose deflection grows step by step."""
    system = shipped("paper_flexible")
    rng = np.random.default_rng(11)
    omega = system.obj.basis.omega  # type: ignore[attr-defined]
    shape = 1e-3 * omega[0] / omega * rng.normal(size=system.n_elastic)
    pose = np.asarray(system.nominal_pose, dtype=float)
    return system, [system.state_at(pose, None, (1.0 + 0.1 * k) * shape) for k in range(n)]


def _plant_strain(system: coopctl.CooperativeSystem, state: coopctl.SystemState) -> np.ndarray:
    """The gauges' true strain: the top-fibre strain of the plant's nodal displacements
    ``phi q_e`` (all 22 modes) at their nodes."""
    from coopctl.model.objects.strain import nodal_strains

    obj = system.obj
    return nodal_strains(obj.fe, obj.basis.phi @ state.q_e, GAUGES)[0]  # type: ignore[attr-defined]


def test_strain_gauges_read_the_plant_strain_late_noisy_and_quantised() -> None:
    """Gauges 2 ms late at 500 Hz with a bias, noise and a coarse count: a reading at t is
    the sample at the latest grid point <= t - 2 ms, its value ``round((eps + bias + n) /
    res) res`` with ``eps`` the plant's strain at that sample and ``n`` the noise of
    generator ``(seed, 5, k + 1)`` (the module's seeding: channel 5, grid sample k).
    Exact equality: the strain rows and the nodal strains differ by round-off (about 1e-19),
    far inside the 1e-6 count, which rounds both to the same multiple."""
    system, states = _vibrating(20)
    spec = StrainGaugeSpec(GAUGES, noise=2e-6, bias=5e-6, resolution=1e-6, delay=2e-3,
                           rate=500.0)
    bank = SensorBank(system, SensorSet(force_torque=None, strain_gauges=spec), seed=7)
    for k, state in enumerate(states):
        t = 1e-3 * k
        bank.record(t, state, np.zeros(system.n_actuated), _zero_wrench(system))
        r = bank.read(t)
        kg = max(0, math.floor(round((t - 2e-3) * 500.0, 9)))   # grid sample, 2 ms a step
        assert r.strain_time == pytest.approx(2e-3 * kg, abs=1e-15)
        noise = np.random.default_rng([7, 5, kg + 1]).standard_normal(3) * 2e-6
        want = np.round((_plant_strain(system, states[2 * kg]) + 5e-6 + noise) / 1e-6) * 1e-6
        assert r.strains is not None
        np.testing.assert_array_equal(r.strains, want)
    # The gauges see the bending, counts of 1e-6 well resolved: measured up to 1.09e-3
    # (1090 microstrain) at the last state.
    assert 1e-4 < np.abs(_plant_strain(system, states[-1])).max() < 3e-3


def test_strain_gauge_noise_statistics_and_defaults() -> None:
    """Default gauges (1 microstrain, 24-bit count, 1 ms, 1 kHz) on one held state: over
    2000 samples the readings' standard deviation is within 10 % of 1e-6 (its
    estimate's standard error is 1.6 %; measured within 1.8 %) and their mean within 5
    standard errors of the strain (measured 1.25; the count, 6e-9, is 0.6 % of the noise).  Without
    gauges the readings have none."""
    system, states = _vibrating(1)
    spec = StrainGaugeSpec(GAUGES)
    assert (spec.noise, spec.bias, spec.delay, spec.rate) == (1e-6, 0.0, 1e-3, 1e3)
    assert spec.resolution == pytest.approx(2 * 50e-3 / 2**24, rel=1e-15)
    bank = SensorBank(system, SensorSet(force_torque=None, strain_gauges=spec), seed=3)
    n = 2000
    out = []
    for k in range(n):
        bank.record(1e-3 * k, states[0], np.zeros(system.n_actuated), _zero_wrench(system))
        out.append(bank.read(1e-3 * k).strains)
    err = np.array(out) - _plant_strain(system, states[0])
    np.testing.assert_allclose(err.std(axis=0), 1e-6, rtol=0.10)
    assert np.all(np.abs(err.mean(axis=0)) <= 5e-6 / math.sqrt(n))
    plain = _bank_at(system, cell_sensors(system), states[0], np.zeros(system.n_actuated))
    r = plain.read(0.0)
    assert r.strains is None and math.isnan(r.strain_time)
