"""The simulated plant: order of accuracy, stability, energy, mismatch, sensing, failures."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import coopctl
from coopctl.config.mismatch import apply_mismatch
from coopctl.config.parsing import parse_config
from coopctl.config.plant_builder import plant_from_config, plant_from_plant_config
from coopctl.config.schema import MismatchConfig
from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.plant import Plant, run
from coopctl.sim.signals import Push, Sensing
from tests.conftest import CONFIGS, config_dict, shipped, system_from


def _excited(system: coopctl.CooperativeSystem, deflection: float = 0.005
             ) -> tuple[np.ndarray, coopctl.SystemState]:
    """Holding torques and the static state with mode 1 excited (peak node 5 mm)."""
    tau_g, st0 = static_equilibrium(system, system.nominal_pose)
    q = st0.q_e.copy()
    pd = system.obj.node_translation_shapes[:, :, 0]  # type: ignore[attr-defined]
    q[0] += deflection / np.linalg.norm(pd, axis=1).max()
    return tau_g, system.state_at(system.nominal_pose, None, q, None)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_articulated", "paper_flexible"])
def test_second_order_convergence(name: str) -> None:
    """From the static equilibrium, a smooth torque (sampled at each step's midpoint, so
    every step size sees the same continuous input; a hold at the step start is itself
    first order): the state at t = 0.5 s against an 8x smaller step than the finest
    (its own error 1/64 of the finest's: it shifts the fine pair's order by about 0.03).
    The error falls as dt^2 (implicit midpoint).  Measured orders (4 -> 2 ms, 2 -> 1 ms):
    2.307, 2.103 (paper_articulated) and 2.0021, 2.0166 (paper_flexible); against a 16x
    smaller reference they were 2.227, 2.066 and 1.9996, 2.0028, the same to 8 digits
    on the default and the Prescott OpenBLAS kernels.  Asserted within 0.7 of 2 on the
    coarse pair (2.3x the 0.31 seen; the 4 ms step is not yet asymptotic) and within
    0.2 on the fine pair (1.9x the 0.103 seen): a first-order scheme fails both.
    Starting at rest keeps the unresolvable 8 kHz modes of the strip quiet."""
    system = shipped(name)
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    amp = np.linspace(1.0, -1.0, system.n_actuated) * 5.0

    def final(dt: float) -> np.ndarray:
        plant = Plant(system, state)
        run(plant, lambda t, st: tau_g + amp * np.sin(np.pi * (t + dt / 2) / 0.5) ** 2
            * np.sin(6 * np.pi * (t + dt / 2)), 0.5, dt)
        st = plant.state
        return np.concatenate([st.pose, st.twist, st.q_e, st.qd_e])

    steps = (4e-3, 2e-3, 1e-3)
    ref = final(steps[-1] / 8)
    errs = [float(np.linalg.norm(final(dt) - ref)) for dt in steps]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print(f"\n{name}: errors {errs}, orders {orders}")
    assert np.all(np.abs(orders - 2.0) < np.array([0.7, 0.2])), orders


@pytest.mark.slow
def test_stable_at_1ms_with_all_22_modes() -> None:
    """paper_flexible, 22 modes up to 8.6 kHz (omega dt = 54), dt = 1 ms, mode 1 excited,
    10 s: bounded (the peak nodal deflection about the static one, 5 mm at the start,
    stays under 15 mm: measured, on the default and the Prescott OpenBLAS kernels, the
    start's 5 mm is the peak, so 3x it; energy balance to 1e-6 of the energy, measured
    6.8e-10) and no NaN.  Holding
    torques alone cannot keep this cell in place (arm 2 is passive and the nominal
    equilibrium is unstable, see the next test), so arm 1
    holds with its holding torque plus a joint PD about the equilibrium
    (400 N m/rad, 40 N m s/rad)."""
    system = shipped("paper_flexible")
    tau, state = _excited(system)
    _, eq = static_equilibrium(system, system.nominal_pose)
    q_ref = state.arm_q[0].copy()
    plant = Plant(system, state)
    traj = run(plant, lambda t, st: tau - 400.0 * (st.arm_q[0] - q_ref) - 40.0 * st.arm_qd[0],
               10.0, 1e-3)
    arr = traj.arrays()
    assert traj.complete and np.all(np.isfinite(arr["q_e"]))
    pd = system.obj.node_translation_shapes  # type: ignore[attr-defined]
    dev = np.linalg.norm(np.einsum("kaj,tj->tka", pd, arr["q_e"] - eq.q_e), axis=2).max(axis=1)
    peak = dev.max()
    print(f"\npeak nodal deflection about the static one: start {dev[0] * 1e3:.3f} mm, "
          f"max {peak * 1e3:.3f} mm, last second {dev[-1000:].max() * 1e3:.3f} mm")
    assert peak < 0.015
    balance = arr["energy"] - arr["energy"][0] - arr["work"] + arr["dissipated"]
    assert np.abs(balance).max() < 1e-6 * np.abs(arr["energy"]).max()


@pytest.mark.slow
def test_unheld_cell_falls_and_the_run_stops_cleanly() -> None:
    """With the holding torque alone, paper_flexible in the benchmark's first, vertical
    plane (gravity [0, -9.81, 0]; on its table the holding torque is zero and nothing
    pulls the cell away) falls away from its unstable equilibrium and drives arm 1 into
    its stretched singularity: the run stops with an error naming the time and the arm,
    and keeps its data.  The time it falls is a figure, not a bound to pin (measured
    4.611 s on the default and the Prescott OpenBLAS kernels): asserted only after
    1.5 s (a third of it: not at once) and within 15 s (three times it; the run stops
    when it falls)."""
    data = config_dict("paper_flexible")
    data["gravity"] = [0.0, -9.81, 0.0]
    system = system_from(data)
    tau, state = _excited(system)
    plant = Plant(system, state)
    with pytest.raises(coopctl.SimulationDivergedError,
                       match=r"at t = \d+\.\d+ s.*'arm1'.*singular") as info:
        run(plant, lambda t, st: tau, 15.0, 1e-3)
    traj = info.value.trajectory
    assert isinstance(traj, coopctl.Trajectory) and not traj.complete
    assert 1.5 < traj.t[-1] < 15.0


@pytest.mark.slow
def test_energy_drift_without_damping_and_gravity() -> None:
    """Damping and gravity off, zero torque, 10 s at 1 ms: total energy drift < 1e-3."""
    cfg = config_dict("paper_flexible")
    cfg["gravity"] = [0.0, 0.0, 0.0]
    cfg["object"]["damping"] = {"ratio": 0.0}
    system = system_from(cfg)
    _, state = _excited(system)
    plant = Plant(system, state)
    traj = run(plant, lambda t, st: np.zeros(3), 10.0, 1e-3)
    e = np.asarray(traj.energy)
    drift = np.abs(e - e[0]).max() / e[0]
    print(f"\nenergy drift over 10 s: {drift:.3e}")
    assert drift < 1e-3


@pytest.mark.slow
def test_actuator_work_balances_energy_and_dissipation() -> None:
    """paper_articulated, random smooth torques around the holding torque, 2 s:
    work = Delta E + dissipated, to 1e-3 relative (of the work)."""
    system = shipped("paper_articulated")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    rng = np.random.default_rng(3)
    amp, freq, phase = 5 * rng.normal(size=(3, 6)), rng.uniform(0.5, 3, (3, 6)), \
        rng.uniform(0, 2 * np.pi, (3, 6))

    def torque(t: float, st: coopctl.SystemState) -> np.ndarray:
        return tau_g + (amp * np.sin(2 * np.pi * freq * t + phase)).sum(axis=0)

    plant = Plant(system, state)
    traj = run(plant, torque, 2.0, 1e-3)
    de = traj.energy[-1] - traj.energy[0]
    work, diss = traj.work[-1], traj.dissipated[-1]
    assert diss > 0
    assert abs(work - (de + diss)) <= 1e-3 * abs(work)


def test_mismatch_changes_the_frequencies() -> None:
    """+5% mass and -5% stiffness: every locked (clamped) frequency scales by exactly
    sqrt(0.95 / 1.05) (1e-9), and the free closed-chain ones move by more than 1%."""
    cfg = parse_config(config_dict("paper_flexible"))
    nominal = coopctl.build_system(cfg, CONFIGS)
    plant_sys = coopctl.build_system(
        apply_mismatch(cfg, MismatchConfig(mass_scale=1.05, stiffness_scale=0.95)), CONFIGS)
    f0, f1 = nominal.natural_frequencies(locked=True), plant_sys.natural_frequencies(locked=True)
    np.testing.assert_allclose(f1 / f0, np.sqrt(0.95 / 1.05), rtol=1e-9)
    g0, g1 = nominal.natural_frequencies()[:3], plant_sys.natural_frequencies()[:3]
    print(f"\nfree closed-chain frequencies: model {g0}, plant {g1}")
    assert np.all(np.abs(g1 / g0 - 1) > 0.01)


def test_more_modes_in_the_plant() -> None:
    cfg = parse_config(config_dict("paper_flexible"))
    plant_sys = coopctl.build_system(apply_mismatch(cfg, MismatchConfig(modes=40)), CONFIGS)
    assert plant_sys.n_elastic == 40


def _noisy(seed: int) -> tuple[np.ndarray, np.ndarray]:
    system = shipped("paper_articulated")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    plant = Plant(system, state, torque_noise=0.5, seed=seed,
                  sensing=Sensing(delay=0.003, pose_noise=1e-4, twist_noise=1e-3,
                                  q_e_noise=1e-5, qd_e_noise=1e-4))
    seen = []

    def torque(t: float, st: coopctl.SystemState) -> np.ndarray:
        m = plant.measure()
        seen.append(np.concatenate([[m.t], m.pose, m.twist, m.q_e, m.qd_e]))
        return tau_g

    traj = run(plant, torque, 0.05, 1e-3)
    return traj.arrays()["q_e"], np.array(seen)


def test_seeded_noise_reproduces_bit_for_bit() -> None:
    a, ma = _noisy(11)
    b, mb = _noisy(11)
    c, _ = _noisy(12)
    assert np.array_equal(a, b) and np.array_equal(ma, mb)
    assert not np.array_equal(a, c)


def test_measurement_delay() -> None:
    """The controller sees the state of t - delay (whole steps)."""
    system = shipped("paper_rigid")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    plant = Plant(system, state, sensing=Sensing(delay=0.005))
    states = {}
    for _ in range(12):
        plant.step(tau_g + 5.0, 1e-3)
        states[round(plant.t, 9)] = plant.state.twist.copy()
    m = plant.measure()
    assert m.t == pytest.approx(plant.t - 0.005, abs=1e-12)
    np.testing.assert_array_equal(m.twist, states[round(m.t, 9)])


def test_loops_stay_closed() -> None:
    """After 1 s of motion, every arm's grasp frame sits on the object's grasp frame
    to 1e-12 m and rad: the arms follow the object by IK, nothing drifts."""
    system = shipped("paper_flexible")
    tau, state = _excited(system)
    plant = Plant(system, state)
    run(plant, lambda t, st: tau + np.array([3.0, -2.0, 1.0]) * np.sin(5 * t), 1.0, 1e-3)
    st = plant.state
    for k, g in enumerate(system.grasps):
        arm = system.arms[g.arm]
        placed = arm.grasp_placement(st.arm_q[g.arm])
        _, _, r = system.obj.grasp_map(st.rotation, np.zeros(6), st.q_e, st.qd_e, g.position,
                                       g.node)
        rot = system.obj_grasp_rotation(st.rotation, st.q_e, g)
        assert np.abs(placed.translation - (st.position + r))[:2].max() < 1e-12
        assert abs(pin.log3(rot.T @ placed.rotation)[2]) < 1e-12
        _ = k


def test_push_does_work() -> None:
    """A 20 N push along x for 50 ms: the state departs from the unpushed run and the
    energy balance (with the push's work) still holds to 1e-6 J."""
    system = shipped("paper_rigid")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    pushed = Plant(system, state, pushes=[Push(np.array([20.0, 0.0, 0.0]), 0.01, 0.05)])
    calm = Plant(system, state)
    tp = run(pushed, lambda t, st: tau_g, 0.1, 1e-3)
    tc = run(calm, lambda t, st: tau_g, 0.1, 1e-3)
    assert np.abs(np.asarray(tp.pose)[-1] - np.asarray(tc.pose)[-1]).max() > 1e-4
    bal = tp.energy[-1] - tp.energy[0] - tp.work[-1] + tp.dissipated[-1]
    assert abs(bal) < 1e-6


def test_divergence_stops_with_partial_data() -> None:
    """Energy beyond its bound: the error says when and what, and the data so far is
    kept, marked incomplete."""
    system = shipped("paper_articulated")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    plant = Plant(system, state, torque_noise=5.0, energy_bound=1e-14, seed=1)
    with pytest.raises(coopctl.SimulationDivergedError,
                       match=r"energy grew .* J beyond the work put in at t = .* s") as info:
        run(plant, lambda t, st: tau_g, 1.0, 1e-3)
    traj = info.value.trajectory
    assert isinstance(traj, coopctl.Trajectory)
    assert not traj.complete and traj.failure is not None and len(traj.t) >= 1
    assert info.value.t > 0


def test_nan_torque_stops_the_run() -> None:
    system = shipped("paper_rigid")
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    plant = Plant(system, state)
    with pytest.raises(coopctl.SimulationDivergedError, match=r"torque is NaN .* at t = 0.003"):
        run(plant, lambda t, st: tau_g if t < 0.0025 else tau_g * np.nan, 0.01, 1e-3)


def test_plant_from_config() -> None:
    """paper_flexible's plant section: static deflection plus mode 1 at 5 mm peak."""
    plant = plant_from_config(CONFIGS / "paper_flexible.yaml")
    system = plant.system
    _, eq = static_equilibrium(system, system.nominal_pose)
    dq = plant.state.q_e - eq.q_e
    pd = system.obj.node_translation_shapes[:, :, 0]  # type: ignore[attr-defined]
    assert np.linalg.norm(pd * dq[0], axis=1).max() == pytest.approx(0.005, rel=1e-12)
    np.testing.assert_allclose(dq[1:], 0.0, atol=1e-15)


def _excitation(system: coopctl.CooperativeSystem, cfg: dict[str, Any]
                ) -> tuple[coopctl.SystemState, coopctl.SystemState, np.ndarray, float]:
    """The plant's initial state for ``cfg``'s excitation, the static equilibrium, the
    elastic deviation from it and its peak nodal displacement [m]."""
    plant = plant_from_plant_config(system, parse_config(cfg).plant)
    _, eq = static_equilibrium(system, system.nominal_pose)
    dq = plant.state.q_e - eq.q_e
    pd = system.obj.node_translation_shapes  # type: ignore[attr-defined]
    return plant.state, eq, dq, float(np.linalg.norm(np.einsum("kij,j->ki", pd, dq),
                                                     axis=1).max())


def test_locked_mode_excitation_keeps_the_arms_at_equilibrium() -> None:
    """``excite: {shape: locked}``: the held strip's first mode (every joint locked) is
    added to the static deflection with 5 mm peak elastic nodal displacement (1e-12);
    the grasps do not move (``W_L^T dnu = 0``; exact here, as the planar grasp pose is
    linear in the shape's displacement when it does not turn R_p), so the arms start
    at their equilibrium joints (1e-9 rad; measured 0), where the object-mode
    excitation moves them by 0.06 rad; a locked mode index beyond those the chain has
    is refused."""
    system = shipped("paper_flexible")
    cfg = copy.deepcopy(config_dict("paper_flexible"))
    cfg["plant"]["initial"]["excite"] = {"mode": 1, "deflection": 0.005, "shape": "locked"}
    st, eq, dq, peak = _excitation(system, cfg)
    assert peak == pytest.approx(0.005, rel=1e-12)
    for q, q0 in zip(st.arm_q, eq.arm_q, strict=True):
        np.testing.assert_allclose(q, q0, atol=1e-9)
    assert np.abs(dq).max() > 1e-4   # something was excited
    cfg["plant"]["initial"]["excite"]["mode"] = 500
    with pytest.raises(coopctl.ConfigError, match=r"plant\.initial\.excite\.mode: locked mode"):
        plant_from_plant_config(system, parse_config(cfg).plant)


@pytest.mark.parametrize("shape", ["object", "locked"])
def test_mode_excitation_of_a_spatial_object(shape: str) -> None:
    """ur5_pair_beam (spatial, the nominal pose a 4x4 matrix): the excited mode adds
    1 mm peak elastic nodal displacement to the static deflection (1e-12 relative);
    the object's own mode leaves the pose at the nominal one, the locked mode moves it
    with its rigid part (rotation kept orthonormal to 1e-12)."""
    cfg = copy.deepcopy(config_dict("ur5_pair_beam"))
    cfg["plant"] = {"initial": {"equilibrium": True,
                                "excite": {"mode": 1, "deflection": 1e-3, "shape": shape}}}
    system = system_from(cfg)
    st, _, _, peak = _excitation(system, cfg)
    assert peak == pytest.approx(1e-3, rel=1e-12)
    np.testing.assert_allclose(st.rotation @ st.rotation.T, np.eye(3), atol=1e-12)
    moved = np.abs(coopctl.pose_error(system.nominal_pose, st.pose)).max()
    if shape == "object":
        assert moved == 0.0
    else:
        assert moved > 0.0


def test_bad_plant_config() -> None:
    cfg = copy.deepcopy(config_dict("paper_flexible"))
    cfg["plant"]["initial"]["excite"]["mode"] = 30
    with pytest.raises(coopctl.ConfigError, match=r"plant\.initial\.excite\.mode: mode 30"):
        plant_from_plant_config(system_from(cfg), parse_config(cfg).plant)
    cfg = copy.deepcopy(config_dict("paper_flexible"))
    cfg["plant"]["dt"] = -1.0
    with pytest.raises(coopctl.ConfigError, match=r"plant\.dt"):
        system_from(cfg)


def test_step_without_rotational_inertia_is_a_singular_system_error() -> None:
    """Massless arms holding a point mass: the step's Cholesky factorisation of M_sys
    used to leak numpy's LinAlgError."""
    cfg = config_dict("paper_rigid")
    for row in cfg["arms"][0]["mdh"][:3]:   # the table is shared by both arms
        row.update(XX=0.0, YY=0.0, ZZ=0.0, M=0.0)
    cfg["object"]["inertia"] = 0.0
    system = system_from(cfg)
    plant = Plant(system, system.nominal_state)
    with pytest.raises(coopctl.SingularSystemError,
                       match=r"M_sys \(3 x 3\) is not positive definite.*object\.inertia"):
        plant.step(np.zeros(system.n_actuated), 1e-3)


def test_static_equilibrium_of_a_non_finite_model() -> None:
    """A NaN centre of mass (set in code: the config refuses it) made the least-squares
    solve leak LinAlgError ("SVD did not converge")."""
    system = shipped("paper_rigid")
    obj = system.obj
    assert isinstance(obj, coopctl.RigidObject)
    bad = dataclasses.replace(system, obj=dataclasses.replace(
        obj, com=np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(coopctl.ModelError,
                       match=r"W_s, b_sys hold NaN or infinite values.*object's mass, com"):
        static_equilibrium(bad, bad.nominal_pose)


@pytest.mark.parametrize(("duration", "dt", "key"), [
    (0.01, 0.0, "dt: the step must be finite and > 0"),
    (0.01, -1e-3, "dt: the step must be finite and > 0"),
    (0.01, float("nan"), "dt: the step must be finite and > 0"),
    (-1.0, 1e-3, "duration: must be finite and >= 0"),
    (float("inf"), 1e-3, "duration: must be finite and >= 0"),
])
def test_run_refuses_a_bad_step_or_duration(duration: float, dt: float, key: str) -> None:
    """``coopctl.run(..., dt=0)`` raised ZeroDivisionError and ``duration=-1`` returned
    one sample: both are ConfigErrors naming the argument, before any step (the plant
    is left at t = 0)."""
    system = shipped("paper_rigid")
    plant = Plant(system, system.nominal_state)
    tau = np.zeros(system.n_actuated)
    with pytest.raises(coopctl.ConfigError, match=key):
        coopctl.run(plant, lambda t, st: tau, duration, dt)
    assert plant.t == 0.0


def test_plant_dt_sub_steps_the_control_period() -> None:
    """``plant.dt`` is the plant's step inside a control period (it was read only by
    ``validate``): 0.5 ms at 1 kHz gives 2 steps per tick, the torque held over both;
    the run keeps one row a tick and reaches the same state as the 1 ms step to the
    scheme's second order (the 20 ms hold differs by under 1e-6 m, rad).  A step that
    does not divide the period is refused naming plant.dt."""
    from coopctl.config.loop_builder import build_closed_loop
    from coopctl.sim.loop import close_loop

    base = parse_config(config_dict("paper_rigid"))
    finals = []
    for dt, substeps in ((1e-3, 1), (5e-4, 2)):
        cfg = base.model_copy(update={"plant": base.plant.model_copy(update={"dt": dt})})
        setup = build_closed_loop(cfg, CONFIGS)
        assert setup.substeps == substeps
        res = close_loop(setup.plant, setup.controller, setup.reference, 0.02, setup.period,
                         substeps=setup.substeps)
        assert res.complete and len(res.t) == 20
        assert setup.plant.t == pytest.approx(0.02, abs=1e-12)
        finals.append(setup.plant.state.pose)
    np.testing.assert_allclose(finals[1], finals[0], atol=1e-6)
    assert not np.array_equal(finals[1], finals[0])   # it did step twice as often
    bad = base.model_copy(update={"plant": base.plant.model_copy(update={"dt": 3e-4})})
    with pytest.raises(coopctl.ConfigError, match=r"plant\.dt: 0\.0003 s does not divide "
                       r"the control period 0\.001 s"):
        build_closed_loop(bad, CONFIGS)
