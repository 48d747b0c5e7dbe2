"""Flexible class (paper_flexible: plant 22 free-free modes, controller 4 Craig-Bampton
coordinates): joint PD hold, elastic LQR on the torque increments, spillover and
mismatch."""

from __future__ import annotations

import copy
from functools import cache
from typing import Any

import numpy as np
import pytest

import coopctl
from coopctl.config.loop_builder import build_closed_loop, linearize_loop, run_closed_loop
from coopctl.config.parsing import parse_config
from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.linear_loop import close_linear_loop
from coopctl.sim.loop import close_loop
from coopctl.sim.metrics import settling_time
from coopctl.sim.result import ClosedLoopResult
from tests.conftest import CONFIGS, config_dict

# Eigen-solves, Riccati and closed-loop figures asserted to round-off-based bounds:
# .ci/run runs these again under another BLAS kernel.
pytestmark = pytest.mark.numeric


def _config(lqr: bool, duration: float, mass: float = 1.0, stiffness: float = 1.0
            ) -> coopctl.SystemConfig:
    data: dict[str, Any] = copy.deepcopy(config_dict("paper_flexible"))
    if not lqr:
        del data["controller"]["lqr"]
    data["plant"]["mismatch"] = {"mass_scale": mass, "stiffness_scale": stiffness}
    # The state-feedback law on the plant's own state: a comparison study (the oracle),
    # with the joint PD it was measured with (kd 100; the cell's sensors take kd 20).
    data["plant"]["sensors"] = {"set": "oracle"}
    data["controller"]["gains"]["joint_kd"] = 100.0
    data["run"] = {"duration": duration}
    return parse_config(data)


@cache
def _run(lqr: bool, duration: float, mass: float = 1.0, stiffness: float = 1.0
         ) -> ClosedLoopResult:
    return run_closed_loop(_config(lqr, duration, mass, stiffness), base_dir=CONFIGS)


def _time_to_one_percent(res: ClosedLoopResult) -> float | None:
    """From when on the vibration energy stays at most 1 % of its start."""
    return settling_time(np.asarray(res.t), np.asarray(res.elastic_energy), 0.01)


@pytest.mark.slow
def test_lqr_damps_ten_times_faster_than_the_joint_pd_alone() -> None:
    """From the first free-free mode excited (5 mm peak, the strip straight at rest on
    its table), the plant's vibration energy falls to 1% and stays there (to the end of
    a 1.5 s run) from t_L < 1.4 s with the LQR (0.453 s measured on the default and the
    Prescott OpenBLAS kernels, first below 1% at 0.365 s, at most 0.24% after 1 s; the
    bound is 3x that, the run long enough to see it; 0.338 s in the vertical plane);
    the same controller without the LQR (joint PD hold) is still above 1% at 10 t_L or
    when the cell falls (measured: its 48.5 Hz mode grows until the arms leave their
    workspace at 3.80 s, the energy never below 25% of the start; when it falls is not
    asserted).  Every tick is finite and the LQR status is reported."""
    with_lqr = _run(True, 1.5)
    t_lqr = _time_to_one_percent(with_lqr)
    assert t_lqr is not None and t_lqr < 1.4
    assert set(with_lqr.status) == {"lqr"}
    without = _run(False, round(10 * t_lqr, 3))
    e = np.asarray(without.elastic_energy)
    assert set(without.status) == {"pd"}
    assert e.min() > 0.01 * e[0], "the joint PD alone reached 1% within 10 t_L"
    if not without.complete:
        assert without.stop_reason is not None and without.stop_reason.startswith("diverged")
    assert np.all(np.isfinite(np.asarray(with_lqr.tau)))


@pytest.mark.slow
def test_mismatch_stays_stable_and_the_lqr_damps_ten_times_faster() -> None:
    """+5% object mass, -5% stiffness in the plant, a 3 s run with the LQR: bounded (pose
    within 11 mm, 27 mm and 0.081 rad, every torque below 1500 N m, no divergence) and
    settling (the vibration energy at 3 s below 1% of its start).  Measured on the table
    (gravity normal to the plane), the same to 8 digits on the default and the Prescott
    OpenBLAS kernels, over the 12 s run this test ran before: pose peak 3.36 mm, 8.71 mm,
    0.0268 rad at 0.1-0.6 s, 0.08 mm at 10 s; energy 1.2e-6 of its start at 10 s; torque
    peak 441 N m; each bound at least 3x its figure.  The energy reaches 1% at t_L
    (0.422 s measured; asserted below 1.3 s, 3x).  The joint PD alone under the same
    mismatch (measured: it diverges, the arms leaving their workspace, at 3.80 s with the
    energy never below 24% of its start) is the linear loop's
    ``test_spillover_and_mismatch_are_stable`` below, not a nonlinear run here (suite
    time); the nominal nonlinear comparison is the test above."""
    res = _run(True, 3.0, 1.05, 0.95)
    assert res.complete
    err = np.abs(np.asarray(res.pose_error))
    peak = err.max(axis=0)
    assert peak[0] < 0.011 and peak[1] < 0.027 and peak[2] < 0.081
    assert np.abs(np.asarray(res.tau)).max() < 1500.0
    e = np.asarray(res.elastic_energy)
    assert e[-1] < 0.01 * e[0]
    t_lqr = _time_to_one_percent(res)
    assert t_lqr is not None and t_lqr < 1.3


def _plant_closed_loop(mass: float, stiffness: float) -> tuple[np.ndarray, float, float]:
    """Discrete closed loop, linearised (:mod:`coopctl.sim.linear_loop`): the 22-mode plant
    (mismatched) with the controller's joint PD and LQR as they run, the measurement
    projected on the controller's 4 coordinates.
    Returns its eigenvalues, and the damping ratio of the plant's lowest
    strip-bending mode (near 48 Hz) with the joint PD alone and with the LQR."""
    dt = 1e-3
    setup = build_closed_loop(_config(True, 0.1, mass, stiffness), CONFIGS)
    loop = setup.controller
    assert isinstance(loop, coopctl.FlexibleController) and loop.lqr is not None
    model = linearize_loop(setup)

    def zeta(ev: np.ndarray) -> float:
        s = np.log(ev.astype(complex)) / dt
        k = np.argmin(np.abs(np.abs(s.imag) / (2 * np.pi) - 48.5 * np.sqrt(stiffness / mass)))
        return float(-s[k].real / abs(s[k]))

    lam = close_linear_loop(model, loop.lqr).poles
    return lam, zeta(close_linear_loop(model, None).poles), zeta(lam)


@pytest.mark.parametrize(("mass", "stiffness"), [(1.0, 1.0), (1.05, 0.95), (0.95, 1.05)])
def test_spillover_and_mismatch_are_stable(mass: float, stiffness: float) -> None:
    """The linearised closed loop of the full 22-mode plant (the modes the controller
    lacks included, +-5% mismatch) has every eigenvalue inside the unit circle, with
    margin (|z| < 1 - 1e-5: time constants below 100 s; measured 1 - |z| >= 4.27e-4);
    the LQR turns the strip's 48 Hz mode, which the joint PD alone leaves slightly
    unstable (damping ratio < -0.0014), into a damped one (> 0.0035).  The joint PD
    alone, reading the joints from the projected state, leaves that mode slightly
    unstable (measured on the table, the same to 8 digits on the default and the
    Prescott OpenBLAS kernels: -0.0045 -> 0.0140 nominal, -0.0047 -> 0.0166 and
    -0.0042 -> 0.0117 mismatched, so 0.0035 is 3x below the smallest and -0.0014 3x
    above the PD-alone's largest; in the vertical plane -0.0024 -> 0.019)."""
    lam, zeta_pd, zeta_lqr = _plant_closed_loop(mass, stiffness)
    assert np.abs(lam).max() < 1.0 - 1e-5
    assert zeta_pd < -0.0014
    assert zeta_lqr > 0.0035


@pytest.mark.xfail(strict=True, reason="the pose moves 3.4 mm, 8.6 mm, 0.027 rad in 1 s "
                   "(on the table; 6.9 mm / 0.026 rad in the vertical plane): the 5 mm "
                   "excitation of the strip, held by the passive arm 2, shakes the object "
                   "frame; issue 5, must-show 2 asks 2 mm / 0.01 rad, which no LQR design "
                   "that also damps the strip holds (a 3 x 3 x 2 x 2 weight grid of the "
                   "linear loop, nominal and +-5 % plants: y at least 8.3 mm; only pose "
                   "weights of 1e7, with 32 s time constants, come within 2 mm)")
def test_pose_stays_within_the_issue_bound() -> None:
    res = _run(True, 1.5)
    err = np.abs(np.asarray(res.pose_error))[np.asarray(res.t) <= 1.0 + 1e-9].max(axis=0)
    assert err[0] < 2e-3 and err[1] < 2e-3 and err[2] < 0.01


def test_pose_stays_within_two_centimetres_while_the_energy_decays() -> None:
    """What the design achieves now, over the first 1 s (the vibration energy settles
    below 1 % at 0.45 s): the pose stays within 1.1 cm, 2.6 cm and 0.082 rad of the
    hold (measured on the table 3.43 mm, 8.60 mm, 0.0270 rad, the same to 8 digits on
    the default and the Prescott OpenBLAS kernels; the bounds are 3x the figures; in
    the vertical plane 6.9 mm, 6.5 mm, 0.0256 rad)."""
    res = _run(True, 1.5)
    err = np.abs(np.asarray(res.pose_error))[np.asarray(res.t) <= 1.0 + 1e-9].max(axis=0)
    assert err[0] < 0.011 and err[1] < 0.026 and err[2] < 0.082


def test_flexible_controller_input() -> None:
    """An internal-wrench demand or an LQR on a non-flexible class is refused."""
    data = config_dict("paper_flexible")
    data["controller"]["internal_demand"] = [1.0]
    with pytest.raises(coopctl.ConfigError, match="controller.internal_demand"):
        run_closed_loop(parse_config(data), base_dir=CONFIGS)
    rigid = config_dict("paper_rigid")
    rigid["controller"]["lqr"] = {}
    with pytest.raises(coopctl.ConfigError, match="controller.lqr"):
        run_closed_loop(parse_config(rigid), base_dir=CONFIGS)


@pytest.mark.parametrize("with_lqr", [True, False])
def test_lqr_is_redesigned_as_the_reference_moves(with_lqr: bool) -> None:
    """Gain scheduling by re-design: a 0.05 m move with ``redesign_distance`` 0.02 m makes
    two new designs beyond the first (static equilibrium, and the LQR when there is
    one), the last within 0.02 m of the final reference.  The design times are
    recorded (their size is a benchmark's business, not a test's)."""
    data = config_dict("paper_flexible")
    if not with_lqr:
        del data["controller"]["lqr"]
    data["reference"] = {"type": "minimum_jerk", "goal": [0.05, 0.0, 0.0], "duration": 0.5}
    data["run"] = {"duration": 0.6}
    data["plant"]["initial"] = {"equilibrium": True}
    data["plant"]["sensors"] = {"set": "oracle"}
    setup = build_closed_loop(parse_config(data), CONFIGS)
    res = close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                     setup.period)
    loop = setup.controller
    assert isinstance(loop, coopctl.FlexibleController)
    assert len(loop.design_times) == 3
    assert all(t > 0 for t in loop.design_times)
    final = setup.reference.at(res.t[-1]).pose
    assert np.abs(final - loop.design_point.pose).max() <= 0.02
    assert np.all(np.isfinite(np.asarray(res.tau)))


def test_feedforward_holds_the_static_equilibrium_with_spare_actuators() -> None:
    """ur5_pair_beam (a = 12 > d = 6, a < d + N = 14): at the static equilibrium the
    feedforward (object acceleration imposed, elastic accelerations least squares in
    the spare freedom) is the holding torque, to 1e-8 relative (the equilibrium is
    solved to 1e-10), and the direct dynamics then give zero accelerations."""
    data = config_dict("ur5_pair_beam_lift")
    data.setdefault("plant", {})["sensors"] = {"set": "oracle"}   # the model alone is tested
    setup = build_closed_loop(parse_config(data), CONFIGS)
    assert isinstance(setup.controller, coopctl.FlexibleController)
    system = setup.controller.system
    tau0, eq = static_equilibrium(system, system.nominal_pose)
    tau = system.inverse_dynamics(eq, np.zeros(6))
    np.testing.assert_allclose(tau, tau0, rtol=0, atol=1e-8 * np.abs(tau0).max())
    res = system.direct_dynamics(eq, tau)
    assert np.abs(res.elastic_acceleration).max() < 1e-6


def test_controller_basis_errors_name_the_controller_field() -> None:
    data = config_dict("paper_flexible")
    data["controller"]["modes"]["count"] = 1000
    with pytest.raises(coopctl.ConfigError, match=r"^controller\.modes"):
        build_closed_loop(parse_config(data), CONFIGS)


def test_joint_map_is_the_first_order_inverse_kinematics() -> None:
    """The flexible loop reads the actuated joints through ``G dx`` (no inverse
    kinematics in a tick).  Against the joints re-solved by IK at the perturbed state,
    the error is second order: it falls 100x (measured 100x; asserted 50-200x) when the
    deviation shrinks 10x, and is 5.4e-5 of the first-order term at |dx| = 1e-5
    (measured 5.43e-5 with the default and the Prescott OpenBLAS kernels, once the
    modes' signs were fixed; asserted below 2e-4)."""
    from coopctl.control.flexible_design import joint_map
    from coopctl.control.linearization import perturbed_state

    setup = build_closed_loop(_config(True, 0.01), base_dir=CONFIGS)
    loop = setup.controller
    assert isinstance(loop, coopctl.FlexibleController) and not loop.reads_joints
    system, eq = loop.system, loop.design_point.equilibrium
    g_q, g_v = joint_map(system, eq, loop.actuated)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=g_q.shape[1])
    direction /= np.linalg.norm(direction)
    q0, v0 = loop.actuated(eq.arm_q), loop.actuated(eq.arm_qd)
    errors, relative = [], []
    for eps in (1e-4, 1e-5):
        st = perturbed_state(system, eq, eps * direction)
        first = np.concatenate([g_q @ (eps * direction), g_v @ (eps * direction)])
        exact = np.concatenate([loop.actuated(st.arm_q) - q0, loop.actuated(st.arm_qd) - v0])
        errors.append(np.linalg.norm(exact - first))
        relative.append(errors[-1] / np.linalg.norm(first))
    assert 50 < errors[0] / errors[1] < 200
    assert relative[1] < 2e-4
